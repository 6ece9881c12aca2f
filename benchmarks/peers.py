"""The benchmarks' peers, imported with one line of explanation when one cannot be.

Open3D's Linux wheel links the system's libusb-1.0 (for its RealSense support), which a
bare machine may lack: then ``import open3d`` fails although the package is installed. The
``libusb-package`` wheel (benchmarks/requirements.txt) carries that library; loading it
first, by its soname, lets Open3D's own load find it without a system package.
"""

import ctypes
import importlib


def _preload_libusb() -> bool:
    try:
        import libusb_package
    except ImportError:
        return False
    path = libusb_package.get_library_path()
    if path is None:
        return False
    ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)   # soname libusb-1.0.so.0, now loaded
    return True


def import_peer(module: str, requirement: str):
    """(the module, None), or (None, why not: one line that says what to do)."""
    try:
        return importlib.import_module(module), None
    except ImportError as e:
        missing_lib = "libusb" in str(e)
        if missing_lib and _preload_libusb():
            try:
                return importlib.import_module(module), None
            except ImportError as again:
                e = again
        if isinstance(e, ModuleNotFoundError) and e.name == module.split(".")[0]:
            return None, (f"{requirement} is not installed: "
                          "pip install -r benchmarks/requirements.txt")
        first = str(e).splitlines()[0]
        hint = (" (the system's libusb-1.0 is missing: pip install libusb-package, "
                "or on Debian apt install libusb-1.0-0)" if missing_lib else "")
        return None, f"{requirement} is installed but cannot be imported: {first}{hint}"
