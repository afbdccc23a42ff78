"""``evoseed plot``: learning curves and a summary table from evorobotpy's ``statS<seed>.npy`` files.

A stat file holds 6 float64 values per generation (see :mod:`evoseed.io.files`): [steps so far,
best fitness so far, best generalisation so far, mean sample fitness, centroid fitness, best
sample fitness]. Fitness is a mean return over episodes: on the double pole, the number of steps
both poles stayed up (at most ``maxsteps``, 1000).

Seeds of one folder take different step grids (episode lengths vary), so every seed is
interpolated linearly on one common grid of step counts before the mean and the min..max band
are taken. The grid spans only the range that **all** seeds of the folder cover, from the
latest first generation to the earliest last generation, so the mean never jumps where a seed
stops; seeds trained on one budget end within one generation of each other, so little is lost.

The comparison with a reference folder (for example evorobotpy's published runs,
:func:`evoseed.published.published_dir`) reads each seed at step marks 1e6, 3e6, 1e7, 3e7, ...: the
value at a mark is the one of the first generation whose step count is >= the mark (the way
evorobotpy's published table reads them), and a folder has a value at a mark only if all its
seeds reached it.

The figure is drawn on matplotlib's Agg canvas (no display, no pyplot global state) and written
atomically.
"""

from __future__ import annotations

import math
import os
import pickle
import re
from pathlib import Path

import numpy as np

from evoseed.errors import EvoseedError
from evoseed.io.files import OutputError, atomic_output, load_stats
from evoseed.published import run_environment
from evoseed.record import STAT_FIELDS

__all__ = ["plot_runs", "load_run", "step_marks", "value_at_mark", "curve_band", "PlotError"]

# Columns of a statS file.
STEPS, BEST_FITNESS, BEST_GENERALISATION, MEAN_SAMPLE, CENTROID, BEST_SAMPLE = (
    STAT_FIELDS.index(name) for name in ("steps", "best_fitness", "best_generalisation", "mean_sample_fitness",
                                         "centroid_fitness", "best_sample_fitness"))

#: The quantities drawn, one panel each: (column, panel title).
PANELS = (
    (BEST_GENERALISATION, "best generalisation so far"),
    (CENTROID, "centroid fitness"),
    (MEAN_SAMPLE, "mean sample fitness"),
)

GRID_POINTS = 400
_STAT_NAME = re.compile(r"^statS(\d+)\.npy$")


class PlotError(EvoseedError):
    """A folder without stat files, a malformed stat file, or an output file that cannot be written."""


def _load_stat_file(path: Path) -> np.ndarray:
    """One statS file as a (generations, 6) array, checked; a one-line PlotError otherwise."""
    try:
        stats = load_stats(path)
    except EvoseedError as err:
        raise PlotError(str(err)) from None
    except (ValueError, OSError, EOFError, pickle.UnpicklingError) as err:
        detail = str(err).splitlines()[0][:80] if str(err) else type(err).__name__
        raise PlotError(f"{path}: not a statS .npy file ({detail})") from None
    if stats.dtype.kind not in "fiu":
        raise PlotError(f"{path}: not a statS file (holds {stats.dtype} values, expected float64)")
    stats = np.asarray(stats, dtype=np.float64)
    if stats.shape[0] == 0:
        raise PlotError(f"{path}: the stat file holds no generations")
    if not np.all(np.isfinite(stats)):
        raise PlotError(f"{path}: the stat file holds NaN or infinite values")
    if np.any(np.diff(stats[:, STEPS]) < 0):
        raise PlotError(f"{path}: not a statS file (the steps column, value 1 of every 6, decreases)")
    return stats


def load_run(folder: str | os.PathLike) -> dict[int, np.ndarray]:
    """Every ``statS<seed>.npy`` of ``folder`` as {seed: (generations, 6) array}, seeds in order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PlotError(f"{folder}: no such folder")
    found = {}
    for path in folder.iterdir():
        match = _STAT_NAME.match(path.name)
        if match and path.is_file():
            found[int(match.group(1))] = path
    if not found:
        raise PlotError(f"{folder}: no statS<seed>.npy files in this folder (train with -d {folder} first)")
    return {seed: _load_stat_file(found[seed]) for seed in sorted(found)}


def step_grid(runs: dict[int, np.ndarray], log_x: bool, points: int = GRID_POINTS) -> np.ndarray:
    """Step counts that all seeds cover: from the latest first generation to the earliest last one."""
    lo = max(float(s[0, STEPS]) for s in runs.values())
    hi = min(float(s[-1, STEPS]) for s in runs.values())
    if hi <= lo:
        return np.array([lo]) if hi == lo else np.array([], dtype=np.float64)
    if log_x and lo > 0:
        return np.geomspace(lo, hi, points)
    return np.linspace(lo, hi, points)


def curve_band(runs: dict[int, np.ndarray], column: int, grid: np.ndarray):
    """(mean, min, max) over seeds of ``column`` interpolated linearly at the step counts ``grid``."""
    values_sg = np.array([np.interp(grid, s[:, STEPS], s[:, column]) for s in runs.values()])
    return values_sg.mean(axis=0), values_sg.min(axis=0), values_sg.max(axis=0)


def step_marks(lo: float, hi: float) -> list[float]:
    """The marks 1 and 3 times a power of ten in [lo, hi], at least 1e3."""
    if hi < lo or hi <= 0:
        return []
    marks = []
    for k in range(3, int(math.floor(math.log10(hi))) + 1):
        for m in (10.0**k, 3 * 10.0**k):
            if lo <= m <= hi:
                marks.append(m)
    return marks


def value_at_mark(stats: np.ndarray, mark: float, column: int = BEST_GENERALISATION) -> float | None:
    """``column`` in the first generation with steps >= ``mark`` (None if the run stops before)."""
    index = int(np.searchsorted(stats[:, STEPS], mark, side="left"))
    return None if index >= len(stats) else float(stats[index, column])


def _seed_summary(seed: int, stats: np.ndarray) -> dict:
    last = stats[-1]
    return {
        "seed": seed,
        "generations": int(stats.shape[0]),
        "steps": int(last[STEPS]),
        "best_generalisation": float(last[BEST_GENERALISATION]),
        "best_fitness": float(last[BEST_FITNESS]),
        "centroid_fitness": float(last[CENTROID]),
    }


def _run_summary(folder: Path, runs: dict[int, np.ndarray]) -> dict:
    seeds = [_seed_summary(seed, stats) for seed, stats in runs.items()]
    keys = ("generations", "steps", "best_generalisation", "best_fitness", "centroid_fitness")
    return {
        "dir": str(folder),
        "label": folder.resolve().name or str(folder),
        "seeds": seeds,
        "mean": {k: float(np.mean([s[k] for s in seeds])) for k in keys},
        "first_steps": float(min(s[0, STEPS] for s in runs.values())),
        "common_end_steps": float(min(s[-1, STEPS] for s in runs.values())),
    }


def _mark_values(runs: dict[int, np.ndarray], mark: float) -> dict | None:
    """Mean, min and max best generalisation at ``mark`` over seeds; None unless all seeds reach it."""
    values = [value_at_mark(stats, mark) for stats in runs.values()]
    if any(v is None for v in values):
        return None
    return {"mean": float(np.mean(values)), "min": float(min(values)), "max": float(max(values))}


def _comparison(ours: dict[int, np.ndarray], reference: dict[int, np.ndarray] | None,
                ours_summary: dict, reference_summary: dict | None, others=()) -> list[dict]:
    """Best generalisation at the step marks, per folder: ``others`` (summary, runs) pairs are more
    folders drawn beside ours (``evoseed plot -d A B C``), each a value in the row's ``others``."""
    summaries = [ours_summary] + [summary for summary, _ in others] + ([reference_summary] if reference_summary else [])
    lo = min(s["first_steps"] for s in summaries)
    hi = max(s["common_end_steps"] for s in summaries)
    marks = step_marks(lo, hi)
    end = ours_summary["common_end_steps"]
    if (reference is not None or others) and end not in marks:  # also compare where our shortest seed stops
        marks = sorted(marks + [end])
    rows = []
    for mark in marks:
        row = {"steps": mark, "ours": _mark_values(ours, mark),
               "reference": _mark_values(reference, mark) if reference is not None else None,
               "ours_end": mark == end}
        if others:
            row["others"] = [_mark_values(runs, mark) for _, runs in others]
        if row["ours"] is not None or row["reference"] is not None or any(row.get("others", [])):
            rows.append(row)
    return rows


def _format_steps(steps: float) -> str:
    if steps >= 1e9:
        return f"{steps / 1e9:.3g}G"
    if steps >= 1e6:
        return f"{steps / 1e6:.4g}M"
    if steps >= 1e3:
        return f"{steps / 1e3:.4g}k"
    return f"{steps:.0f}"


def _summary_lines(summary: dict) -> list[str]:
    lines = [f"{summary['label']} ({summary['dir']}): {len(summary['seeds'])} seeds",
             f"  {'seed':>5} {'generations':>11} {'steps':>14} {'best gen.':>10} {'best fit.':>10} "
             f"{'centroid':>10}"]
    for s in summary["seeds"]:
        lines.append(f"  {s['seed']:>5} {s['generations']:>11d} {s['steps']:>14d} "
                     f"{s['best_generalisation']:>10.2f} {s['best_fitness']:>10.2f} {s['centroid_fitness']:>10.2f}")
    m = summary["mean"]
    lines.append(f"  {'mean':>5} {m['generations']:>11.1f} {m['steps']:>14.0f} "
                 f"{m['best_generalisation']:>10.2f} {m['best_fitness']:>10.2f} {m['centroid_fitness']:>10.2f}")
    return lines


def _comparison_lines(rows: list[dict], ours_label: str, reference_label: str | None, other_labels=()) -> list[str]:
    def cell(v):
        return f"{v['mean']:8.1f} ({v['min']:6.1f}..{v['max']:6.1f})" if v else f"{'-':>8} {'':17}"

    labels = [ours_label] + list(other_labels) + ([reference_label] if reference_label is not None else [])
    header = f"  {'steps':>8}" + "".join(f"  {label[:26]:>26}" for label in labels)
    lines = ["mean best generalisation (min..max over seeds), first generation with steps >= the mark:", header]
    for row in rows:
        values = [row["ours"]] + list(row.get("others", [])) + ([row["reference"]] if reference_label is not None else [])
        line = f"  {_format_steps(row['steps']):>8}" + "".join(f"  {cell(v):>26}" for v in values)
        if row.get("ours_end"):
            line += "  (end of the shortest seed)"
        lines.append(line)
    return lines


def _choose_log_x(summaries: list[dict]) -> bool:
    """Log steps when the curves span more than 3 decades or the folders' lengths differ by > 10x."""
    first = min(s["first_steps"] for s in summaries)
    ends = [s["common_end_steps"] for s in summaries]
    if first <= 0:
        return False
    return max(ends) / first > 1e3 or max(ends) / min(ends) > 10


def _check_out_file(out_file: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    formats = FigureCanvasAgg(Figure()).get_supported_filetypes()
    suffix = out_file.suffix.lower().lstrip(".")
    if suffix not in formats:
        raise PlotError(f"{out_file}: unknown image type {out_file.suffix or '(none)'!r} "
                        f"(use .png, .pdf or .svg)")
    if not out_file.parent.is_dir():
        raise PlotError(f"{out_file}: the folder {out_file.parent} does not exist")


def _draw(curves: list[tuple[dict, dict[int, np.ndarray], str, float]], log_x: bool, title: str,
          out_file: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 4.8), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(PANELS), sharex=True)
    for ax, (column, panel_title) in zip(axes, PANELS):
        for summary, runs, colour, zorder in curves:
            grid = step_grid(runs, log_x)
            if grid.size == 0:  # the seeds share no step range: draw each seed on its own
                for stats in runs.values():
                    ax.plot(stats[:, STEPS], stats[:, column], color=colour, lw=0.8, alpha=0.6)
                ax.plot([], [], color=colour, label=f"{summary['label']}: {len(runs)} seeds (no common range)")
                continue
            mean, low, high = curve_band(runs, column, grid)
            n = len(runs)
            marker = "o" if grid.size == 1 else None
            ax.plot(grid, mean, color=colour, lw=1.6, marker=marker, zorder=zorder,
                    label=f"{summary['label']}: mean of {n} seed{'s' if n > 1 else ''}")
            if n > 1:
                ax.fill_between(grid, low, high, color=colour, alpha=0.25, lw=0, zorder=zorder - 0.5,
                                label=f"{summary['label']}: min..max")
        ax.set_title(panel_title)
        ax.set_xlabel("environment steps (all evaluations)" + (", log scale" if log_x else ""))
        ax.set_ylabel("fitness (mean return per episode)")
        if log_x:
            ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fmt = out_file.suffix.lower().lstrip(".")
    try:
        with atomic_output(out_file) as tmp:
            fig.savefig(tmp, format=fmt)
    except OutputError as err:
        raise PlotError(str(err)) from None


def _check_same_task(outdir: Path, reference_dir: Path, out, option: str = "--reference") -> None:
    """A reference of another task would be overlaid without meaning: refused in one line."""
    ours, theirs = run_environment(outdir), run_environment(reference_dir)
    if ours is not None and theirs is not None and ours != theirs:
        raise EvoseedError(f"{option} {reference_dir}: runs of {theirs}, but {outdir} holds runs of {ours}; "
                           f"give a folder of runs of the same task")
    if ours is None or theirs is None:
        unknown = outdir if ours is None else reference_dir
        out(f"note: the task of {unknown} is unknown (no config there): overlaid without checking it matches")


def plot_runs(outdir: str | os.PathLike, out_file: str | os.PathLike | None = None,
              reference_dir: str | os.PathLike | None = None, show_summary: bool = True,
              log_x: bool | None = None, out=print, other_dirs=()) -> dict:
    """Draw the learning curves of the runs in ``outdir`` and print their summary.

    Three panels against environment steps: best generalisation so far, centroid fitness and
    mean sample fitness, each the mean over seeds with a shaded min..max band (on the step range
    all seeds cover, see the module docstring). ``other_dirs`` are more folders of the same task
    drawn beside it (a comparison of strategies: ``evoseed plot -d A B C``), each in its own colour;
    ``reference_dir`` overlays another folder of
    stat files in another colour, labelled with the folder name. ``log_x`` None picks a log step
    axis when the curves span more than three decades or the two folders' lengths differ by more
    than 10x (evorobotpy's runs reach 1e10 steps, a quick run 1e7..1e8). ``out_file`` defaults to
    ``<outdir>/curves.png`` (.png, .pdf, .svg) and is written atomically.

    Returns {"out_file", "log_x", "ours", "reference", "marks"} (and "others", a summary per folder of
    ``other_dirs``): ``ours``/``reference`` hold the
    folder's ``dir``, ``label``, per-seed rows (``seed``, ``generations``, ``steps``, final
    ``best_generalisation``, ``best_fitness``, last ``centroid_fitness``) and their ``mean``;
    ``marks`` lists {"steps", "ours", "reference"} (and "others", in ``other_dirs``' order) with
    {"mean", "min", "max"} best generalisation at each step mark (None where a folder's seeds do not
    all reach it).
    """
    outdir = Path(outdir)
    ours = load_run(outdir)
    out_file = Path(out_file) if out_file is not None else outdir / "curves.png"
    _check_out_file(out_file)
    others = []
    for other in other_dirs:
        runs = load_run(other)
        _check_same_task(outdir, Path(other), out, option="-d")
        others.append((_run_summary(Path(other), runs), runs))
    reference = load_run(reference_dir) if reference_dir is not None else None
    if reference is not None:
        _check_same_task(outdir, Path(reference_dir), out)

    ours_summary = _run_summary(outdir, ours)
    reference_summary = _run_summary(Path(reference_dir), reference) if reference is not None else None
    summaries = [ours_summary] + [summary for summary, _ in others] + ([reference_summary] if reference_summary else [])
    if log_x is None:
        log_x = _choose_log_x(summaries)
    marks = _comparison(ours, reference, ours_summary, reference_summary, others)

    curves = [(ours_summary, ours, "C0", 3)]
    title = f"{outdir}" + "".join(f", {summary['label']}" for summary, _ in others)
    for k, (summary, runs) in enumerate(others):
        curves.append((summary, runs, f"C{k + 2}", 2.5 - 0.01 * k))
    if reference is not None:
        curves.append((reference_summary, reference, "C1", 2))
        title += f" vs {reference_summary['label']} ({reference_dir})"
    _draw(curves, log_x, title, out_file)

    if show_summary:
        lines = _summary_lines(ours_summary)
        for summary, _ in others:
            lines += _summary_lines(summary)
        if reference_summary:
            lines += _summary_lines(reference_summary)
        if marks:
            lines += _comparison_lines(marks, ours_summary["label"],
                                       reference_summary["label"] if reference_summary else None,
                                       [summary["label"] for summary, _ in others])
        for line in lines:
            out(line)
    out(f"wrote {out_file}")
    result = {"out_file": str(out_file), "log_x": bool(log_x), "ours": ours_summary,
              "reference": reference_summary, "marks": marks}
    if others:
        result["others"] = [summary for summary, _ in others]
    return result
