"""The trust policy of a Dask cluster, decided before anything connects (``mssr montecarlo
--dask``).

A Dask scheduler is trusted code: what it sends back is unpickled, so it can run anything
on this machine. :func:`dask_security` holds an address to the policy (plain ``tcp://``
only to this machine, a remote scheduler over ``tls://`` with certificates, or an explicit
``insecure``), :func:`dask_client` connects to it and waits for a worker; each refusal is
one :class:`DaskPolicyError` line. The client's executor is what
:func:`~mssr_drake.analysis.montecarlo.run_study` takes.
"""

from pathlib import Path

from mssr_drake.errors import MssrError


class DaskPolicyError(MssrError, ValueError):
    """A Dask address, security file or cluster that the trust policy refuses, or that does
    not answer as a Dask scheduler with workers."""


def dask_security(address: str, *, security_file: Path | None, insecure: bool):
    """The trust policy for ``--dask``, decided before anything connects.

    A Dask scheduler is trusted code: what it sends back is unpickled, so it can run
    anything on this machine. Plain ``tcp://`` (or ``ws://``) is accepted for a loopback
    address; a remote scheduler needs ``tls://`` (or ``wss://``) with the certificates of a
    security file (YAML: ``tls_ca_file``, ``tls_client_cert``, ``tls_client_key``, paths
    relative to the file), or an explicit ``--dask-insecure``. Returns a
    ``distributed.Security`` or None."""
    import ipaddress
    from urllib.parse import urlsplit

    scheme, _, rest = address.rpartition("://") if "://" in address else ("tcp", "", address)
    try:
        host = urlsplit(f"//{rest}").hostname or ""
    except ValueError:
        raise DaskPolicyError(f"--dask {address}: not an address (e.g. tcp://127.0.0.1:8786)") \
            from None
    if scheme not in ("tcp", "tls", "ws", "wss", "inproc"):
        raise DaskPolicyError(f"--dask {address}: unknown protocol {scheme!r} "
                              "(tcp, tls, ws, wss)")
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    encrypted = scheme in ("tls", "wss")
    if security_file is None:
        if encrypted:
            raise DaskPolicyError(f"--dask {address}: tls needs --dask-security FILE (the CA "
                                  "and this client's certificate and key)")
        if not (loopback or scheme == "inproc" or insecure):
            raise DaskPolicyError(
                f"--dask {address}: a scheduler can run any code on this machine, and plain "
                f"{scheme}:// to {host or 'it'} is neither encrypted nor authenticated; use "
                "tls:// with --dask-security FILE, or --dask-insecure if you trust the network")
        return None
    if not encrypted:
        raise DaskPolicyError(f"--dask {address}: --dask-security is for tls:// or wss:// "
                              "addresses")
    return read_security(security_file)


def read_security(path: Path):
    """The ``distributed.Security`` of a security file (its three certificate files, paths
    relative to it), encryption required."""
    import yaml

    try:
        from distributed import Security
    except ImportError:
        raise DaskPolicyError("--dask needs the distributed package: "
                              "pip install 'mssr-drake[dask]'") from None
    from mssr_drake.inputs import InputError, check_yaml_bounds, read_bytes, read_text

    try:
        text = read_text(path, what="--dask-security", max_bytes=64 * 1024)
        check_yaml_bounds(text, what=f"--dask-security {path}")
        spec = yaml.safe_load(text)
    except InputError as e:
        raise DaskPolicyError(str(e)) from None
    except yaml.YAMLError as e:
        raise DaskPolicyError(f"--dask-security {path}: not YAML: "
                              f"{' '.join(str(e).split())[:120]}") from None
    keys = ("tls_ca_file", "tls_client_cert", "tls_client_key")
    if not isinstance(spec, dict) or set(spec) != set(keys):
        raise DaskPolicyError(f"--dask-security {path}: needs exactly the keys "
                              f"{', '.join(keys)}")
    files = {}
    for key in keys:
        file = (path.parent / str(spec[key])).resolve()
        if not file.exists():
            raise DaskPolicyError(f"--dask-security {path}: {key}: no file {file}")
        try:                               # (a certificate: a regular file, read to the end)
            read_bytes(file, what=f"--dask-security {path}: {key}", max_bytes=1 << 20)
        except InputError as e:
            raise DaskPolicyError(str(e)) from None
        files[key] = str(file)
    return Security(**files, require_encryption=True)


def connect_dask(Client, address, seconds: float = 20.0, security=None):
    """A Dask client, or a one-line DaskPolicyError: refused, not a Dask scheduler (a peer
    that answers but never speaks Dask would hang the handshake: it runs in a daemon thread
    given ``seconds``), a bad address."""
    import threading

    result = {}

    def connect():
        try:
            result["client"] = Client(address, timeout=10, security=security)
        except Exception as e:  # refused, not Dask, a bad address, a time-out
            result["error"] = e

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(seconds)
    if "client" in result:
        return result["client"]
    e = result.get("error")
    if e is None:
        raise DaskPolicyError(f"--dask {address}: no Dask scheduler answered within "
                              f"{seconds:g} s")
    first = " ".join(str(e).split())[:200]
    raise DaskPolicyError(f"--dask {address}: cannot connect: {type(e).__name__}: {first}")


def dask_client(address: str, *, security_file=None, insecure=False):
    """A Dask client of ``address`` with a worker, or a one-line DaskPolicyError; the
    address is held to the trust policy (:func:`dask_security`) before anything
    connects."""
    security = dask_security(address, security_file=security_file, insecure=insecure)
    try:
        from distributed import Client
    except ImportError:
        raise DaskPolicyError("--dask needs the distributed package: "
                              "pip install 'mssr-drake[dask]'") from None
    client = connect_dask(Client, address, security=security)
    try:
        client.wait_for_workers(1, timeout=30)
    except Exception:
        client.close()
        raise DaskPolicyError(f"--dask {address}: the scheduler has no workers (waited 30 s)") \
            from None
    return client
