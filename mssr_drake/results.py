"""Result files, written atomically (a temporary file beside the target, then a rename).

An interrupted run never leaves a half-written summary.json, CSV or PNG.
"""

import contextlib
import io
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from mssr_drake.errors import MssrError

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yields a temporary path beside ``path``; renames it onto ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are for everyone to read
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Writes ``text`` (UTF-8) as :func:`write_bytes_atomic` writes bytes."""
    return write_bytes_atomic(path, text.encode())


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None  # JSON has no NaN
    return value


def write_json(path: str | Path, data) -> Path:
    """Writes ``data`` as indented JSON; non-finite floats become null."""
    text = json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n"
    return write_bytes_atomic(path, text.encode())


def write_csv(path: str | Path, columns: dict) -> Path:
    """Writes equal-length 1-D columns with a header row of their names."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    buffer = io.StringIO()
    buffer.write(",".join(names) + "\n")
    np.savetxt(buffer, data, delimiter=",", fmt="%.9g")
    return write_bytes_atomic(path, buffer.getvalue().encode())


#: The resolution figures are saved at [dpi].
FIGURE_DPI = 130


def save_figure(fig, path: str | Path, *, dpi: int = FIGURE_DPI) -> Path:
    """Saves a matplotlib figure as PNG atomically and closes it."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return write_bytes_atomic(path, buffer.getvalue())


# ---------------------------------------------------------------------------
# A command's result folder, through its run


#: The mark of a result folder whose run has not ended (a killed run leaves it; the run's
#: last step removes it): the command line, when it began, and the entries that were there
#: before and are not the run's (a user's own files, kept).
INCOMPLETE = ".mssr-incomplete"
#: What a finished run wrote: the folder's entries that are the run's (JSON), so that
#: ``--overwrite`` removes those and nothing of the user's.
MANIFEST = ".mssr-manifest"
#: The replaced run's entries, set aside by ``--overwrite`` until the new run has written
#: something: a run refused before that puts them back, the folder exactly as it was.
PREVIOUS = ".mssr-previous"
_OURS = (INCOMPLETE, MANIFEST, PREVIOUS)


class ResultFolderError(MssrError, ValueError):
    """A result folder that cannot be used as asked (``--out``, ``--resume``)."""


def _entries(path: Path) -> set[str]:
    return {p.name for p in path.iterdir()} if path.is_dir() else set()


def _read_listing(path: Path, key: str) -> list[str] | None:
    """The names under ``key`` in one of the folder's JSON marks; None if unreadable."""
    try:
        with open(path, encoding="utf-8") as f:
            names = json.loads(f.read(1 << 20)).get(key)
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return None
    return names


class ResultFolder:
    """A command's ``--out`` folder, through one run.

    :meth:`open` (before the run): a new or empty folder is made and marked unfinished; one
    that holds another run's results is refused unless ``overwrite``, which sets the old
    run's files aside (those its manifest names: the user's own stay where they are); one
    that holds anything else is refused either way. :meth:`close` (after it): a completed
    run's folder gets its manifest and loses its mark, and the old run's files go; a run that
    wrote nothing (a mistake, refused) leaves the folder exactly as it was — the old run's
    files back, or no folder if it made one; a stopped run that wrote something keeps its
    mark (its files are not a whole run's).
    """

    def __init__(self, path, *, overwrite: bool = False, command: str = ""):
        self.path = Path(path)
        self.overwrite = overwrite
        self.command = command
        self.created = False
        self.kept: list[str] = []          # the user's entries, not the run's

    # --- before the run

    def open(self, *, option: str = "--out") -> Path:
        out = self.path
        if str(out) in ("", "."):
            raise ResultFolderError(f"{option}: give the result folder a name (not the "
                                    "current folder)")
        if out.exists() and not out.is_dir():
            raise ResultFolderError(f"{option} {out}: exists and is not a folder")
        entries = _entries(out)
        if entries:
            self._replace(out, entries, option)
        self.created = not out.exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ResultFolderError(f"{option} {out}: cannot create the folder: "
                                    f"{e.strerror}") from None
        if not os.access(out, os.W_OK | os.X_OK):
            raise ResultFolderError(f"{option} {out}: the folder is not writable")
        try:
            self._mark()
        except OSError as e:              # (a full disk: nothing of the run, no folder)
            with contextlib.suppress(OSError):
                (out / INCOMPLETE).unlink(missing_ok=True)
            self.close(completed=False)
            raise ResultFolderError(f"{option} {out}: cannot write in the folder: "
                                    f"{e.strerror or e}") from None
        return out

    def resume(self, *, option: str = "--resume") -> Path:
        """The folder of an unfinished run, marked running again (its files stay)."""
        out = self.path
        if not out.is_dir():
            raise ResultFolderError(f"{option} {out}: no such folder")
        kept = _read_listing(out / INCOMPLETE, "kept")
        if kept is None:
            manifest = _read_listing(out / MANIFEST, "files")
            kept = ([] if manifest is None
                    else sorted(_entries(out) - set(manifest) - set(_OURS)))
        self.kept = kept
        self._mark()
        return out

    def _replace(self, out: Path, entries: set[str], option: str) -> None:
        shown = sorted(entries)
        shown = ", ".join(shown[:4]) + (", ..." if len(shown) > 4 else "")
        unfinished = INCOMPLETE in entries
        if not (unfinished or MANIFEST in entries or "summary.json" in entries):
            raise ResultFolderError(f"{option} {out}: holds files that are not an mssr result "
                                    f"({shown}); give an empty or new folder")
        if not self.overwrite:
            what = "an unfinished run" if unfinished else "another run's results"
            raise ResultFolderError(f"{option} {out}: holds {what} ({shown}); give another "
                                    "folder, or --overwrite to replace them")
        if unfinished:                    # the run's: all but what its mark says it kept
            kept = _read_listing(out / INCOMPLETE, "kept")
            if kept is None:
                raise ResultFolderError(
                    f"{option} {out}: its unfinished run's mark ({INCOMPLETE}) is not one "
                    "this mssr reads, so which files are the run's is not known: remove "
                    "them yourself, or give another folder")
            runs = entries - set(kept) - set(_OURS)
        else:
            files = _read_listing(out / MANIFEST, "files")
            if files is None:
                raise ResultFolderError(
                    f"{option} {out}: holds results without a manifest ({MANIFEST}: written "
                    "by an older mssr), so which files are the run's is not known: remove "
                    "them yourself, or give another folder")
            runs = entries & set(files)
        self.kept = sorted(entries - runs - set(_OURS))
        aside = out / PREVIOUS
        if aside.is_dir() and not aside.is_symlink():
            shutil.rmtree(aside)          # (a replaced run's, left by a crash: ours)
        else:
            aside.unlink(missing_ok=True)
        aside.mkdir()
        for name in sorted(runs | (entries & {INCOMPLETE, MANIFEST})):
            os.replace(out / name, aside / name)

    def _mark(self) -> None:
        write_json(self.path / INCOMPLETE, {
            "command": self.command, "began": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "kept": self.kept})

    # --- after it

    def written(self) -> list[str]:
        """The entries the run has written so far."""
        return sorted(_entries(self.path) - set(self.kept) - set(_OURS))

    def close(self, *, completed: bool) -> bool:
        """The run's last step (above); True where the folder is left marked unfinished."""
        out = self.path
        if not out.is_dir():
            return False
        written = self.written()
        aside = out / PREVIOUS
        if completed:
            write_json(out / MANIFEST, {"files": written})
            (out / INCOMPLETE).unlink(missing_ok=True)
        elif not written:                 # refused before writing anything: as it was
            (out / INCOMPLETE).unlink(missing_ok=True)
            (out / MANIFEST).unlink(missing_ok=True)
            if aside.is_dir():
                for entry in aside.iterdir():
                    os.replace(entry, out / entry.name)
            if aside.is_dir():
                aside.rmdir()
            if self.created and not any(out.iterdir()):
                with contextlib.suppress(OSError):
                    out.rmdir()
            return False
        if aside.is_dir() and not aside.is_symlink():
            shutil.rmtree(aside)
        return not completed
