"""``evoseed bench large``: time per generation of the ``shared`` and ``reduce`` noise modes for wide
feed-forward policies (docs/results.md)."""

from __future__ import annotations

from pathlib import Path

from evoseed.bench.train import read_log, run_quietly
from evoseed.config import load_config
from evoseed.evaluation.plan import values_sent_per_generation


WIDE_CONFIG = """[ADAPT]
environment = ErDpole
maxmsteps = 1000
sampleSize = {pairs}
sameenvcond = 1
noise_mode = {mode}
[POLICY]
ntrials = 1
nttrials = 0
maxsteps = {maxsteps}
nhiddens = {hiddens}
bias = 1
architecture = 0
afunction = 2
out_type = 2
"""


def bench_large(sizes=(541, 10**4, 10**5, 10**6), ranks: int = 2, pairs: int = 50, generations: int = 8,
                maxsteps: int = 10) -> dict:
    """Time per generation of the ``shared`` and ``reduce`` noise modes for wide feed-forward policies.

    A 3-H-1 feed-forward network with bias has 5H + 1 parameters; episodes are capped at
    ``maxsteps`` steps so that the evaluation (also O(parameters) a step) does not hide the cost of
    the noise. The first generation (compilation, warm-up) is left out of the means.
    """
    import sys
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for nparams in sizes:
            hiddens = max(1, round((nparams - 1) / 5))
            for mode in ("shared", "reduce"):
                config = Path(tmp) / f"wide{hiddens}{mode}.ini"
                config.write_text(WIDE_CONFIG.format(pairs=pairs, mode=mode, maxsteps=maxsteps, hiddens=hiddens))
                outdir = Path(tmp) / f"out{hiddens}{mode}"
                command = [sys.executable, "-m", "evoseed", "train", "-f", str(config), "-d", str(outdir), "-q",
                           "-w", str(ranks), "--max-generations", str(generations + 1)]
                run_quietly(command)
                log = read_log(outdir / "S1.csv")
                keep = slice(1, None)
                n = 5 * hiddens + 1
                sent = 8 * values_sent_per_generation(load_config(config), n, ranks) + (8 * n if mode == "reduce" else 0)
                rows.append({"nparams": n, "mode": mode, "ranks": ranks,
                             "generation_ms": 1e3 * float(log["seconds"][keep].mean()),
                             **{f"{k}_ms": 1e3 * float(log[f"{k}_s"][keep].mean())
                                for k in ("evaluate", "wait", "comm", "noise", "update")},
                             "bytes_sent_per_generation_per_rank": float(sent)})
    return {"ranks": ranks, "pairs": pairs, "maxsteps": maxsteps, "generations": generations, "runs": rows}


def print_large(result: dict, out) -> None:
    out(f"wide feed-forward policies, {result['ranks']} ranks, {result['pairs']} pairs, episodes <= "
        f"{result['maxsteps']} steps, mean of {result['generations']} generations")
    out("   nparams   mode    gen ms |  eval   wait   comm  noise update | bytes sent/gen/rank")
    for r in result["runs"]:
        out(f"{r['nparams']:10d} {r['mode']:>6} {r['generation_ms']:9.1f} | {r['evaluate_ms']:6.1f} {r['wait_ms']:6.1f} "
            f"{r['comm_ms']:6.1f} {r['noise_ms']:6.1f} {r['update_ms']:6.1f} | {r['bytes_sent_per_generation_per_rank']:12.0f}")
