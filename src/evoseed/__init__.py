"""evoseed: the OpenAI evolution strategy (Salimans et al. 2017) run in parallel over MPI with
shared random seeds, compatible with evorobotpy's configs and files."""

import hashlib as _hashlib
import os as _os
import sys as _sys
from pathlib import Path as _Path

__version__ = "0.1.0"

#: Modules with numba-compiled code; their sources key the compilation cache.
_COMPILED_SOURCES = ("elementary.py", "envs/physics.py", "envs/dpnv.py", "es/philox.py", "policies/networks.py",
                     "policies/compiled.py", "policies/lanes.py", "rollouts/double_pole.py", "rollouts/dpnv.py",
                     "rollouts/lanes.py", "rollouts/gym.py")


def _point_numba_cache() -> None:
    """Keep numba's on-disk cache in a folder named after the compiled sources' hash.

    numba invalidates a cached function when its own file changes, but not when a function it
    calls from another module does; a folder per source hash makes any change a clean recompile
    (and keeps the cache out of a possibly read-only site-packages). NUMBA_CACHE_DIR wins if set.
    """
    if "NUMBA_CACHE_DIR" in _os.environ:
        return
    here = _Path(__file__).resolve().parent
    digest = _hashlib.sha256()
    for rel in _COMPILED_SOURCES:
        digest.update((here / rel).read_bytes())
    base = _Path(_os.environ.get("XDG_CACHE_HOME") or _Path.home() / ".cache")
    _os.environ["NUMBA_CACHE_DIR"] = str(base / "evoseed" / f"numba-{digest.hexdigest()[:16]}")


def _prefer_full_vector_width() -> None:
    """Let LLVM vectorise with the CPU's widest registers (512 bits on an AVX-512 CPU).

    LLVM's tuning for recent Intel cores prefers 256-bit vectors even where 512-bit ones exist; the
    lane kernel runs about 1.16 times faster with them (docs/lanes.md section 3). Only the width of
    the vectors changes, not an operation, so every result is the same double. NUMBA_CPU_FEATURES
    wins if set; nothing changes if numba has already compiled something in this process.
    """
    if "NUMBA_CPU_FEATURES" in _os.environ:
        return
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features()
    if not features.get("avx512f"):
        return
    wide = features.flatten() + ",-prefer-256-bit"
    numba = _sys.modules.get("numba")
    if numba is None:
        _os.environ["NUMBA_CPU_FEATURES"] = wide
    elif "_toplevel_target_context" not in _sys.modules["numba.core.registry"].cpu_target.__dict__:
        numba.config.CPU_FEATURES = wide


_point_numba_cache()
_prefer_full_vector_width()


def __getattr__(name):
    # Imported on first use, so that `import evoseed` stays light (no numba compilation).
    if name in ("OpenAIES", "ESState"):
        from evoseed import es

        return getattr(es, name)
    raise AttributeError(f"module 'evoseed' has no attribute {name!r}")


__all__ = ["OpenAIES", "ESState", "__version__"]


def __dir__():
    return sorted(__all__)  # the API, which __getattr__ imports on first use
