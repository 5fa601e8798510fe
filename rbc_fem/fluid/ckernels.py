"""Small C kernels of the lattice solvers, compiled once per machine by cffi (as FFCx compiles
forms) into the user's cache (``RBC_FEM_CACHE``, else ``$XDG_CACHE_HOME/rbc_fem`` or
``~/.cache/rbc_fem``), with ``-O3 -march=native``; the cache key carries the source, the flags,
Python's version and the CPU's signature."""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["compiled", "cache_dir"]

#: -O3 -march=native lets gcc vectorise the row loops with this CPU's instructions (1.5x over -O3
#: for the advection stencil); the cache key carries the CPU's signature, so that a cache shared
#: by different CPUs stays valid
FLAGS = ["-O3", "-march=native"]


def _cpu_signature() -> str:
    """The CPU's model and instruction-set flags (/proc/cpuinfo), else the machine type."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        return "|".join(next((ln for ln in lines if ln.startswith(k)), "") for k in ("model name", "flags"))
    except OSError:
        import platform

        return platform.machine() + platform.processor()


def cache_dir() -> Path:
    root = os.environ.get("RBC_FEM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "rbc_fem")
    return Path(root)


def compiled(prefix: str, source: str, cdef: str):
    """The cffi module of ``source`` (declarations ``cdef``), built into the cache on first use.
    The build goes to a private temporary folder and the library is renamed into place, so that
    concurrent processes never import a half-written file."""
    tag = hashlib.sha1((source + cdef + " ".join(FLAGS) + sys.version + _cpu_signature()).encode()).hexdigest()[:16]
    name = f"{prefix}_{tag}"
    cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    found = sorted(cache.glob(f"{name}.*.so")) + sorted(cache.glob(f"{name}.so"))
    if not found:
        import cffi

        ffi = cffi.FFI()
        ffi.cdef(cdef)
        ffi.set_source(name, source, extra_compile_args=FLAGS)
        with tempfile.TemporaryDirectory(dir=cache) as tmp:
            lib_path = Path(ffi.compile(tmpdir=tmp))
            target = cache / lib_path.name
            os.replace(lib_path, target)
        found = [target]
    spec = importlib.util.spec_from_file_location(name, found[0])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
