"""Run pythonfmu's / pythonfmu3's `finalizePythonInterpreter` as an exit handler.

Both libraries (pythonfmu 0.7.0, pythonfmu3 0.3.4: the same PySlaveInstance.cpp design)
keep their Python state in a static shared_ptr, which the C runtime destroys at process
exit, and then reset that shared_ptr again from an ELF destructor
(finalizePythonInterpreter): a write to freed memory (valgrind shows it), seen as
intermittent "corrupted double-linked list" aborts at exit, in Python hosts and native
hosts alike. Registering finalizePythonInterpreter as an exit handler once an instance
exists makes it run before that static's destructor (exit handlers run last in, first
out), so both later steps find an empty pointer. The library stays mapped until exit
(its C++ unique symbols make glibc keep it loaded), so the call is safe.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import sys
from pathlib import Path

_REGISTERED: set[str] = set()


def reset_state_at_exit(resources, platform_folder: str, model_identifier: str) -> None:
    """Register the exit handler for the library binaries/<platform_folder>/<id>.so of the
    FMU whose resources folder is `resources` (once per library; nothing in the build)."""
    if not resources or not sys.platform.startswith("linux"):
        return
    library = Path(resources).parent / "binaries" / platform_folder / f"{model_identifier}.so"
    if str(library) in _REGISTERED or not library.is_file():
        return   # registered already, or not running from an FMU (the build)
    reset = ctypes.CDLL(str(library)).finalizePythonInterpreter
    # libc exports no atexit() (it is linked statically into programs); __cxa_atexit
    # with no DSO handle is the same registration. The argument is ignored.
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    if libc.__cxa_atexit(ctypes.cast(reset, ctypes.c_void_p), None, None) != 0:
        raise OSError("__cxa_atexit refused the registration")
    _REGISTERED.add(str(library))
