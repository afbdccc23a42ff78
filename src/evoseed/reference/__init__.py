"""Readable oracles: plain-Python (or plain-numpy) implementations, slow on purpose, that the tests
hold the fast paths to, bit for bit or to a stated tolerance. Nothing in evoseed's own work imports them.

:mod:`.openai_es` (one generation of OpenAI-ES, against :class:`evoseed.es.openai_es.OpenAIES`),
:mod:`.population` (one generation of SSS, sNES, xNES and CMA-ES, against :mod:`evoseed.es`),
:mod:`.dpnv` (the DPNV protocol, against :mod:`evoseed.rollouts.dpnv`). The readable rollouts,
:mod:`evoseed.rollouts.reference`, stay with the rollouts: ``evoseed render`` runs its episodes on them.
"""
