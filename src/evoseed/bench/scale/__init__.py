"""``evoseed bench scale``: a measured model of how a generation scales past this machine (docs/scaling.md).

:mod:`.costs` measures a real generation on one core, :mod:`.network` states the collectives'
costs, :mod:`.simulate` runs the real scheduler on P virtual ranks, :mod:`.model` assembles the
table, :mod:`.validate` holds the model against runs measured here.
"""
