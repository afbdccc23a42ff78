"""The evolution strategies ``[ADAPT] algo`` names, on the shared seed.

OpenAI-ES (Salimans et al. 2017, arXiv:1703.03864): ``openai_es`` (ask/tell on an explicit state),
``noise`` (keyed shared-seed perturbations), ``shaping`` (centred ranks), ``adam`` (the optimiser).
SSS, CMA-ES, xNES and sNES: ``sss``, ``cmaes``, ``xnes``, ``snes`` on the frame of ``population``;
``registry`` builds the one a config names (docs/strategies.md). Their readable one-generation
oracles are in :mod:`evoseed.reference`.
"""

from .openai_es import ESState, OpenAIES

__all__ = ["ESState", "OpenAIES"]
