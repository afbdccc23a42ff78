"""evoseed: the OpenAI evolution strategy (Salimans et al. 2017) run in parallel over MPI with
shared random seeds, compatible with evorobotpy's configs and files."""

__version__ = "0.1.0"

from evoseed import _numba_setup

_numba_setup.configure()  # numba's cache folder and CPU features, in numba.config (no environment variable)


def __getattr__(name):
    # Imported on first use, so that `import evoseed` stays light (no numba compilation).
    if name in ("OpenAIES", "ESState"):
        from evoseed import es

        return getattr(es, name)
    raise AttributeError(f"module 'evoseed' has no attribute {name!r}")


__all__ = ["OpenAIES", "ESState", "__version__"]


def __dir__():
    return sorted(__all__)  # the API, which __getattr__ imports on first use
