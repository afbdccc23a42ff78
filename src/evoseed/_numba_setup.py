"""numba's settings for evoseed, given to ``numba.config`` (no environment variable is changed).

:func:`configure` runs when ``evoseed`` is imported. numba itself is not imported by it (``import
evoseed`` and ``evoseed.config`` stay light): if numba is not loaded yet, the settings are made right
after it is, before any evoseed module with compiled code applies ``@njit(cache=True)`` (which reads
``config.CACHE_DIR``) and before numba's CPU target is built (which reads ``config.CPU_FEATURES``).
A child process (an MPI rank, a test's subprocess) imports evoseed too, so it makes the same settings.
An explicitly set NUMBA_CACHE_DIR or NUMBA_CPU_FEATURES wins.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import os
import sys
from pathlib import Path

#: Modules with numba-compiled code; their sources key the compilation cache.
COMPILED_SOURCES = ("elementary.py", "envs/physics.py", "envs/dpnv.py", "es/philox.py", "policies/networks.py",
                    "policies/compiled.py", "policies/lanes.py", "rollouts/double_pole.py", "rollouts/dpnv.py",
                    "rollouts/lanes.py", "rollouts/gym.py")


def cache_dir() -> str:
    """A folder named after the compiled sources' hash, under XDG_CACHE_HOME (or ~/.cache)/evoseed.

    numba invalidates a cached function when its own file changes, but not when a function it
    calls from another module does; a folder per source hash makes any change a clean recompile
    (and keeps the cache out of a possibly read-only site-packages).
    """
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for rel in COMPILED_SOURCES:
        digest.update((here / rel).read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return str(base / "evoseed" / f"numba-{digest.hexdigest()[:16]}")


def full_vector_width() -> str | None:
    """The host's CPU features with 512-bit vectors preferred, on an AVX-512 CPU; else None.

    LLVM's tuning for recent Intel cores prefers 256-bit vectors even where 512-bit ones exist; the
    lane kernel runs about 1.16 times faster with them (docs/lanes.md section 3). Only the width of
    the vectors changes, not an operation, so every result is the same double.
    """
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    return features.flatten() + ",-prefer-256-bit" if features.get("avx512f") else None


def _set() -> None:
    """Give a loaded numba evoseed's settings (the CPU features only while its CPU target is unbuilt)."""
    from numba.core import config, registry

    if "NUMBA_CACHE_DIR" not in os.environ:
        config.CACHE_DIR = cache_dir()
    if "NUMBA_CPU_FEATURES" not in os.environ:
        target = registry.cpu_target
        wide = full_vector_width()
        if wide and "_toplevel_target_context" not in target.__dict__:
            config.CPU_FEATURES = wide


class _AfterNumba(importlib.abc.MetaPathFinder):
    """Finds ``numba`` through the other finders and makes the settings once its module has run."""

    def find_spec(self, name, path, target=None):
        if name != "numba":
            return None
        sys.meta_path.remove(self)
        from importlib.util import find_spec

        spec = find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def run_then_set(module):
            exec_module(module)
            _set()

        spec.loader.exec_module = run_then_set
        return spec


def configure() -> None:
    """evoseed's numba settings, now if numba is loaded, else as soon as it is."""
    if "numba" in sys.modules:
        _set()
    elif not any(isinstance(f, _AfterNumba) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterNumba())
