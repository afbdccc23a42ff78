"""One generation's figures, and every way they are written: evorobotpy's ``statS`` row, the
``S<seed>.csv`` row, the terminal line and the ``S<seed>.fit`` summary line.

The layouts are declared once, here: :data:`STAT_FIELDS` is evorobotpy's statS row (6 float64 a
generation, docs/openai_es.md section 11), :data:`STAT_FIELDS_V2` evorobotpy2's, :data:`LOG_FIELDS`
evoseed's per-generation log (rank 0's view of the times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class GenerationRecord:
    generation: int
    steps: int  # environment steps so far
    best_fitness: float  # so far (samples and centroid)
    best_generalisation: float  # so far
    mean_sample_fitness: float  # this generation's, over the finite values
    centroid_fitness: float
    best_sample_fitness: float
    seconds: float  # the generation's wall time on rank 0
    noise_s: float  # building candidates
    evaluate_s: float
    wait_s: float  # waiting for the slowest rank
    comm_s: float  # moving data
    update_s: float  # the update on this rank: tell, with its noise sum (reduce mode: this rank's pairs)
    idle_share: float  # rank-seconds spent waiting, over the rank-seconds of the work phases
    nan_fitness: int  # candidates with a NaN or infinite fitness
    generation_steps: int  # steps of this generation
    tested: bool  # a generalisation test ran this generation
    weight_size: float = math.nan  # mean |centroid| after the update (evorobotpy2's statS; NaN in older logs)

    def stat_row(self, dialect: str = "evorobotpy") -> list[float]:
        return [float(getattr(self, name)) for name in STAT_LAYOUTS[dialect]]

    def log_row(self) -> list[float]:
        return [float(getattr(self, name)) for name in LOG_FIELDS]

    @classmethod
    def from_log_row(cls, row) -> GenerationRecord:
        """The record of a checkpoint's log row (a row of an older log, without the last fields, takes their
        defaults)."""
        return cls(*(_CONVERT[f.type](v) for f, v in zip(fields(cls), row)))

    def csv_line(self) -> str:
        return ",".join(str(v) if isinstance(v, (int, bool)) else repr(float(v))
                        for v in (getattr(self, name) for name in LOG_FIELDS[:_CSV_COLUMNS]))

    def terminal_line(self, budget_steps: int) -> str:
        """The line printed per generation."""
        bestg = f"{self.best_generalisation:.1f}" if self.tested else "-"
        rate = steps_per_second(self.generation_steps, self.seconds)
        return (f"gen {self.generation:5d} steps {self.steps / 1e6:9.3f}M ({100 * self.steps / budget_steps:5.1f}%) "
                f"sample mean {self.mean_sample_fitness:7.1f} best {self.best_sample_fitness:7.1f} "
                f"centroid {self.centroid_fitness:7.1f} bestg {bestg:>7} | {self.seconds:6.2f} s {rate}")

    def fit_line(self, seed: int, centroid: np.ndarray, runtime: float, dialect: str = "evorobotpy",
                 budget_steps: int = 0) -> str:
        """The ``S<seed>.fit`` summary line: evorobotpy's (bin/salimans.py), or evorobotpy2's (bin/openaies.py
        ``savedata``: the share of the budget done, whole millions of steps, paramsize = mean |centroid|)."""
        if dialect == "evorobotpy2":
            return ("Seed %d (%.1f%%) gen %d msteps %d bestfit %.2f bestgfit %.2f bestsam %.2f avgfit %.2f "
                    "paramsize %.2f \n" % (seed, 100 * self.steps / max(budget_steps, 1), self.generation,
                                           self.steps // 1000000, self.best_fitness, self.best_generalisation,
                                           self.best_sample_fitness, self.mean_sample_fitness,
                                           float(np.average(np.absolute(centroid)))))
        return ("Seed %d gen %d eval %d bestfit %.2f bestgfit %.2f centroid %.2f bestsam %.2f avg %.2f "
                "weightsize %.2f runtime %.2f\n" % (seed, self.generation, self.steps, self.best_fitness,
                                                    self.best_generalisation, self.centroid_fitness,
                                                    self.best_sample_fitness, self.mean_sample_fitness,
                                                    float(np.average(np.absolute(centroid))), runtime))


def steps_per_second(steps: int, seconds: float) -> str:
    """``2.94 Msteps/s``, or ``3.7 ksteps/s`` for the slower environments."""
    rate = steps / max(seconds, 1e-9)
    return f"{rate / 1e6:5.2f} Msteps/s" if rate >= 1e5 else f"{rate / 1e3:5.1f} ksteps/s"


_CONVERT = {"int": int, "float": float, "bool": bool}  # field types, as annotations (strings)

#: evorobotpy's statS row (bin/salimans.py)
STAT_FIELDS = ("steps", "best_fitness", "best_generalisation", "mean_sample_fitness", "centroid_fitness",
               "best_sample_fitness")
#: evorobotpy2's statS row (bin/openaies.py: steps, bestfit, bestgfit, bfit, avgfit, avecenter)
STAT_FIELDS_V2 = ("steps", "best_fitness", "best_generalisation", "best_sample_fitness", "mean_sample_fitness",
                  "weight_size")
#: the statS row of each config dialect
STAT_LAYOUTS = {"evorobotpy": STAT_FIELDS, "evorobotpy2": STAT_FIELDS_V2}
#: every field, in the order of the checkpoint's log array
LOG_FIELDS = tuple(f.name for f in fields(GenerationRecord))
#: the columns of ``S<seed>.csv`` (the log less its last two, bookkeeping, fields)
_CSV_COLUMNS = LOG_FIELDS.index("nan_fitness") + 1
CSV_HEADER = ",".join(LOG_FIELDS[:_CSV_COLUMNS])


class LogArray:
    """The per-generation log (rows of :data:`LOG_FIELDS`) as one float64 array that grows by
    doubling: a record is one row written when it is made, so a checkpoint writes the array as it is
    (converting every record at each checkpoint cost 58 ms at generation 3,920, every 10
    generations, while the other ranks waited)."""

    def __init__(self, rows: np.ndarray | None = None):
        rows = np.zeros((0, len(LOG_FIELDS))) if rows is None else np.asarray(rows, dtype=np.float64)
        self._rows = np.empty((max(64, 2 * len(rows)), len(LOG_FIELDS)))
        self._rows[:len(rows)] = rows
        self._count = len(rows)

    def append(self, record: GenerationRecord) -> None:
        if self._count == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._rows[self._count] = record.log_row()
        self._count += 1

    @property
    def rows(self) -> np.ndarray:
        """(records, fields): a view, valid until the next append."""
        return self._rows[:self._count]


def csv_text(records: list[GenerationRecord]) -> str:
    """The per-generation log ``S<seed>.csv``."""
    return "\n".join([CSV_HEADER] + [r.csv_line() for r in records]) + "\n"


def stats_array(records: list[GenerationRecord], dialect: str = "evorobotpy") -> np.ndarray:
    """The statS file's content: a flat float64 vector, 6 values a generation, in the layout of the config's
    dialect (:data:`STAT_LAYOUTS`)."""
    return np.asarray([r.stat_row(dialect) for r in records], dtype=np.float64).reshape(-1)

