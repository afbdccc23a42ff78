"""Fault injection, for the tests of failure handling: ``EVOSEED_FAULT=rank:generation:kind``.

``raise`` makes that rank raise an unexpected error at the start of that generation, ``error`` one of
evoseed's own (:class:`~evoseed.errors.EvoseedError`, exit 2); ``diverge`` nudges that rank's centroid
by one ulp, which the cross-rank checksum must catch.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from evoseed.errors import EvoseedError

KINDS = ("raise", "error", "diverge")


@dataclass(frozen=True)
class FaultInjection:
    rank: int
    generation: int
    kind: str

    @classmethod
    def from_environment(cls) -> FaultInjection | None:
        spec = os.environ.get("EVOSEED_FAULT")
        if not spec:
            return None
        parts = spec.split(":")
        if len(parts) != 3 or not all(p.isdigit() for p in parts[:2]) or parts[2] not in KINDS:
            raise EvoseedError(f"EVOSEED_FAULT={spec!r}: expected RANK:GENERATION:KIND, two non-negative "
                               f"integers and one of {', '.join(KINDS)} (e.g. 1:3:raise)")
        return cls(int(parts[0]), int(parts[1]), parts[2])

    def maybe_strike(self, rank: int, state) -> None:
        """Strike if this is the rank and ``state`` is about to run the generation."""
        if rank != self.rank or state.generation + 1 != self.generation:
            return
        if self.kind == "raise":
            raise RuntimeError(f"injected fault (EVOSEED_FAULT) at generation {self.generation}")
        if self.kind == "error":
            raise EvoseedError(f"injected error (EVOSEED_FAULT) at generation {self.generation}")
        state.centroid = state.centroid.copy()
        state.centroid[0] = np.nextafter(state.centroid[0], np.inf)
