"""What a user hands the package, read within bounds: a file only if it is a regular file of
a bounded size (a FIFO would block for ever, ``/dev/zero`` never end), YAML only if it is
small, shallow and does not expand (an alias bomb of a few hundred bytes names 10⁹ nodes,
which a reader that expands aliases — Drake's — builds), and a message that quotes it by a
line at most.

The bounds are the package's, documented with the keys (docs/commands/README.md):
:data:`MAX_YAML_BYTES`, :data:`MAX_YAML_DEPTH`, :data:`MAX_YAML_NODES`.
"""

import os
import re
import stat
from pathlib import Path

import yaml

from mssr_drake.errors import MssrError

#: The largest YAML text read (a scenario file, a map's YAML, a --set, a recording's
#: scenario): the shipped scenarios are 8 kB; a scenario of 1 MB is not one a person wrote.
MAX_YAML_BYTES = 1 << 20
#: The deepest nesting of mappings and sequences (a scenario's is 4).
MAX_YAML_DEPTH = 64
#: The most nodes a YAML text may stand for once its aliases are expanded (the shipped
#: scenarios file: about 1500).
MAX_YAML_NODES = 200_000


class InputError(MssrError, ValueError):
    """A file or text that is not one to read (its kind, size or shape), named with why."""


def shortened(text, limit: int = 60) -> str:
    """``text`` for a message: at most ``limit`` characters of it, "…" where it goes on."""
    text = str(text)
    return text if len(text) <= limit else text[:limit] + "…"


def quoted(text, limit: int = 60) -> str:
    """``text`` for a message: its first line, at most ``limit`` characters, repr-quoted."""
    text = str(text)
    first = text.split("\n", 1)[0]
    if first == text and len(text) <= limit:
        return repr(text)
    return repr(first[:limit]) + "…"


def regular_file(path, *, what: str, max_bytes: int) -> Path:
    """``path`` if it names a regular file (symbolic links followed) of at most
    ``max_bytes``; raises :class:`InputError` naming ``what`` otherwise."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(f"{what} {path}: cannot read: no such file") from None
    except OSError as e:
        raise InputError(f"{what} {path}: cannot read: {e.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{what} {path}: is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} {path}: not a regular file (a pipe, a device or a socket "
                         "is not read)")
    if st.st_size > max_bytes:
        raise InputError(f"{what} {path}: {st.st_size} bytes is more than the "
                         f"{max_bytes} such a file may have")
    return path


#: A bounded read takes a file in pieces of this size [bytes].
READ_PIECE = 1 << 20


def read_bytes(path, *, what: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (:func:`regular_file`); a file
    that grew past the bound while read is refused too."""
    path = regular_file(path, what=what, max_bytes=max_bytes)
    try:
        with open(path, "rb") as f:
            # (in pieces: f.read(max_bytes + 1) would take the bound's memory at once, 4 GiB
            # for a recording of a few kB)
            parts, size = [], 0
            while size <= max_bytes:
                part = f.read(min(READ_PIECE, max_bytes + 1 - size))
                if not part:
                    break
                parts.append(part)
                size += len(part)
            data = b"".join(parts)
    except OSError as e:
        raise InputError(f"{what} {path}: cannot read: {e.strerror}") from None
    if len(data) > max_bytes:
        raise InputError(f"{what} {path}: more than the {max_bytes} bytes such a file may "
                         "have")
    return data


def read_text(path, *, what: str, max_bytes: int = MAX_YAML_BYTES) -> str:
    """A regular file's text (UTF-8) of at most ``max_bytes``."""
    data = read_bytes(path, what=what, max_bytes=max_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{what} {path}: cannot read: not UTF-8 text (byte {e.start})") from None


def check_yaml_bounds(text: str, *, what: str, max_bytes: int = MAX_YAML_BYTES,
                      max_depth: int = MAX_YAML_DEPTH,
                      max_nodes: int = MAX_YAML_NODES) -> None:
    """Refuses (:class:`InputError`) a YAML text longer than ``max_bytes``, nested deeper
    than ``max_depth`` or standing for more than ``max_nodes`` nodes with its aliases
    expanded — from the parser's events, without building anything (PyYAML's composer
    recurses, and a reader that expands aliases builds all of them). A text that is not
    YAML at all passes: the reader that follows says what is wrong with it."""
    import yaml

    if len(text) > max_bytes or len(text.encode("utf-8", "surrogatepass")) > max_bytes:
        raise InputError(f"{what}: more than the {max_bytes} bytes a YAML text may have")
    sizes = {}               # anchor -> the expanded size of its node
    stack = []               # [anchor, size so far] of the collections open
    total = 0

    def add(n):
        nonlocal total
        total += n
        if total > max_nodes:
            raise InputError(f"{what}: stands for more than {max_nodes} YAML nodes with its "
                             "aliases expanded (an alias bomb?)")
        if stack:
            stack[-1][1] += n
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                stack.append([event.anchor, 0])
                if len(stack) > max_depth:
                    raise InputError(f"{what}: nested more than {max_depth} deep")
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                anchor, size = stack.pop()
                size += 1
                if anchor is not None:
                    sizes[anchor] = size
                total -= size - 1          # (its parts were counted as they came)
                add(size)
            elif isinstance(event, yaml.ScalarEvent):
                if event.anchor is not None:
                    sizes[event.anchor] = 1
                add(1)
            elif isinstance(event, yaml.AliasEvent):
                add(sizes.get(event.anchor, 1))
    except yaml.YAMLError:
        return                             # (not YAML: the reader says so)


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats (``1e-3``, ``5e-2``: Drake's reader and
    map_server's yaml-cpp take them so), merge keys (``<<: *base``), and duplicate keys
    refused rather than silently overwritten (a key merged in is overridden, as YAML says)."""


Yaml12Loader.yaml_implicit_resolvers = {
    k: [(tag, regexp) for tag, regexp in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _mapping_without_duplicates(loader, node, deep=False):
    keys = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue                          # (flattened below, overridden by these keys)
        key = loader.construct_object(key_node, deep=deep)
        if key in keys:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key '{key}'", key_node.start_mark)
        keys.add(key)
    return loader.construct_mapping(node, deep=deep)


Yaml12Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                             _mapping_without_duplicates)
