"""Wall time of one evoseed train run with 1 and with N workers, in one session, and the speedup.

    python benchmarks/train_speedup.py --maxmsteps 100 --workers 2

Runs the bundled configs/ErDpole.ini (seed 1) with ``-w 1`` then ``-w N`` one after the other, checks
that both wrote bit-identical statS/centroidS/bestgS files, and prints a table (and one JSON line).
"""

from __future__ import annotations

import argparse
import filecmp
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed_run(config: Path, maxmsteps: float, workers: int, seed: int, outdir: Path) -> float:
    command = [sys.executable, "-m", "evoseed", "train", "-f", str(config), "-s", str(seed), "-d", str(outdir),
               "--maxmsteps", str(maxmsteps), "-w", str(workers), "-q"]
    start = time.perf_counter()
    subprocess.run(command, check=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "ErDpole.ini")
    parser.add_argument("--maxmsteps", type=float, default=100.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        serial_dir, parallel_dir = Path(tmp) / "w1", Path(tmp) / f"w{args.workers}"
        # compile/cache the kernel first so neither timing includes numba compilation
        subprocess.run([sys.executable, "-m", "evoseed", "train", "-f", str(args.config), "-d", str(Path(tmp) / "warm"),
                        "--maxmsteps", "0.01", "-q"], check=True)
        t1 = timed_run(args.config, args.maxmsteps, 1, args.seed, serial_dir)
        tn = timed_run(args.config, args.maxmsteps, args.workers, args.seed, parallel_dir)
        names = [f"{k}S{args.seed}.npy" for k in ("stat", "centroid", "bestg", "best")]
        identical = all(filecmp.cmp(serial_dir / n, parallel_dir / n, shallow=False) for n in names)
        fit = (serial_dir / f"S{args.seed}.fit").read_text().split()
    result = {"maxmsteps": args.maxmsteps, "workers": args.workers, "seconds_1": round(t1, 2),
              f"seconds_{args.workers}": round(tn, 2), "speedup": round(t1 / tn, 3),
              "efficiency": round(t1 / tn / args.workers, 3), "identical_files": identical,
              "generations": int(fit[3]), "steps": int(fit[5]), "bestgfit": float(fit[9])}
    print(f"| workers | wall time (s) | speedup |\n| --- | --- | --- |\n| 1 | {t1:.1f} | 1.00 |\n"
          f"| {args.workers} | {tn:.1f} | {t1 / tn:.2f} |")
    print(f"files bit-identical: {identical}; {result['generations']} generations, {result['steps']} steps, "
          f"best generalisation {result['bestgfit']}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
