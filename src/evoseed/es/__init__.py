"""The OpenAI evolution strategy (Salimans et al. 2017, arXiv:1703.03864) as evorobotpy runs it.

``openai_es`` (ask/tell on an explicit state), ``noise`` (keyed shared-seed perturbations),
``shaping`` (centred ranks), ``adam`` (the optimiser), ``reference`` (one readable generation).
"""

from .openai_es import ESState, OpenAIES

__all__ = ["ESState", "OpenAIES"]
