"""The strategy ``[ADAPT] algo`` names, built from the config with evorobotpy's keys.

======== ============================================ ==================================================
algo     module                                       keys read (the rest are EfficacyModernES defaults)
======== ============================================ ==================================================
Salimans :mod:`evoseed.es.openai_es` (OpenAI-ES)      sampleSize (pairs), noiseStdDev, stepsize, wdecay
SSS      :mod:`evoseed.es.sss`                        sampleSize (population, even), noiseStdDev
CMAES    :mod:`evoseed.es.cmaes`                      sampleSize (lambda, even)
xNES     :mod:`evoseed.es.xnes`                       sampleSize (lambda, even)
sNES     :mod:`evoseed.es.snes`                       sampleSize (lambda, even)
======== ============================================ ==================================================

EfficacyModernES's CMA-ES, xNES and sNES read neither noiseStdDev nor stepsize (their initial step
sizes are fixed: 0.5, 1 and 1), nor does evoseed. docs/strategies.md has the details.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from .cmaes import CMAES
from .openai_es import OpenAIES
from .snes import SNES
from .sss import SSS
from .xnes import XNES

__all__ = ["make_strategy", "restore_strategy", "describe", "candidates_per_generation", "state_floats", "POPULATION_STRATEGIES",
           "STATE_MATRICES"]

#: the strategies of a population of ``sampleSize`` candidates, by ``algo``
POPULATION_STRATEGIES = {"SSS": SSS, "CMAES": CMAES, "xNES": XNES, "sNES": SNES}
#: the n x n matrices a strategy's state and update keep, by ``algo`` (none: 0)
STATE_MATRICES = {"CMAES": 4, "xNES": 4}


def make_strategy(adapt, x0: ArrayLike, seed: int, saved_noise_mode: str | None = None):
    """The strategy ``adapt.algo`` names (an :class:`evoseed.config.AdaptConfig`), from ``x0``. OpenAI-ES's
    ``noise_mode = auto`` is ``reduce``, or for a resumed run the mode its checkpoint saved (a run keeps
    the mode it started with); the other strategies rebuild what they need on every rank."""
    if adapt.algo == "Salimans":
        noise_mode = (saved_noise_mode or "reduce") if adapt.noise_mode == "auto" else adapt.noise_mode
        return OpenAIES(x0, pairs=adapt.sample_size, noise_std=adapt.noise_std, stepsize=adapt.stepsize,
                        wdecay=bool(adapt.wdecay), seed=seed, noise_mode=noise_mode)
    if adapt.algo == "SSS":
        return SSS(x0, popsize=adapt.sample_size, seed=seed, noise_std=adapt.noise_std)
    return POPULATION_STRATEGIES[adapt.algo](x0, popsize=adapt.sample_size, seed=seed)


def restore_strategy(adapt, x0: ArrayLike, seed: int, meta: dict, arrays: dict):
    """The strategy of a checkpoint's (meta, arrays): built as :func:`make_strategy` builds it, with the
    noise mode it ran with, its state as saved."""
    strategy = make_strategy(adapt, x0, seed, meta.get("noise_mode"))
    strategy.state = type(strategy.state).from_arrays(meta, arrays)
    return strategy


def describe(adapt) -> str:
    """The strategy and its population in a few words, for a run's first line."""
    if adapt.algo == "Salimans":
        return f"{adapt.sample_size} pairs"
    return f"{adapt.algo}, population {adapt.sample_size}"


def candidates_per_generation(adapt) -> int:
    """The genotypes a generation evaluates besides the centroid: OpenAI-ES's sampleSize pairs, or the
    population strategies' sampleSize candidates."""
    return 2 * adapt.sample_size if adapt.algo == "Salimans" else adapt.sample_size


def state_floats(adapt, nparams: int) -> int:
    """The floats a strategy keeps beyond a dozen vectors of ``nparams``: its matrices, and a population
    strategy's candidates (rebuilt whole in its update)."""
    population = 0 if adapt.algo == "Salimans" else adapt.sample_size
    return (STATE_MATRICES.get(adapt.algo, 0) * nparams + population) * nparams
