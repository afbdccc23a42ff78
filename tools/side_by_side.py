"""evoseed es against evorobotpy2's own es.py, one run after the other on the same experiment, budget and seed.

evorobotpy2 (github snolfi/evorobotpy2, GPL-3) is built outside this repository (docs/results.md gives the steps);
this script copies one of its experiment folders twice into a scratch folder, sets the budget in each copy's ini,
runs ``python ../bin/es.py -f INI -s SEED -w N`` (evorobotpy2's python) in one and ``evoseed es -f INI -s SEED -w N``
in the other, in the order given, and prints a line a run: wall seconds, steps, steps per second (from the
statS file's last row), the best generalisation (bestgfit), and for each worker count the ratio of the two wall
times (evorobotpy2's / evoseed's).

    python tools/side_by_side.py --evorobotpy2 /work/ext/evorobotpy2 --python2 /work/ext/venv2/bin/python \\
        --experiment xdpole --maxmsteps 100 --workers 1,2
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def set_budget(ini: Path, maxmsteps: int) -> None:
    """The ini's ``[ALGO] maxmsteps`` replaced, the rest of the file unchanged (evorobotpy2 reads it with getint)."""
    text = ini.read_text()
    lines = text.split("\n")
    section = None
    for i, line in enumerate(lines):
        header = re.fullmatch(r"\s*\[(\w+)\]\s*", line)
        if header:
            section = header.group(1)
        elif section == "ALGO" and re.match(r"\s*maxmsteps\s*=", line, re.IGNORECASE):
            lines[i] = f"maxmsteps = {maxmsteps}"
            break
    else:
        raise SystemExit(f"{ini}: no [ALGO] maxmsteps line")
    ini.write_text("\n".join(lines))


def run_one(label: str, command: list[str], folder: Path, seed: int, env: dict) -> dict:
    started = time.perf_counter()
    done = subprocess.run(command, cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wall = time.perf_counter() - started
    (folder / f"{label}.log").write_text(done.stdout)
    # evorobotpy2's es.py -w N > 1 exits with 255 after a run that went well (its launching process ends with
    # sys.exit(-1)): its statS file tells success
    if done.returncode != 0 and not (done.returncode == 255 and (folder / f"statS{seed}.npy").is_file()):
        tail = done.stdout.strip().splitlines()[-3:]
        raise SystemExit(f"{label}: exit {done.returncode} in {folder}: {' | '.join(tail)}")
    stat = np.load(folder / f"statS{seed}.npy").reshape(-1, 6)
    steps = int(stat[-1, 0])
    return {"run": label, "wall_s": round(wall, 2), "steps": steps, "steps_per_s": round(steps / wall),
            "generations": len(stat), "bestgfit": round(float(stat[-1, 2]), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--evorobotpy2", required=True, type=Path, help="evorobotpy2's built checkout")
    parser.add_argument("--python2", required=True, help="the python that runs evorobotpy2 (its venv)")
    parser.add_argument("--experiment", required=True, help="its experiment folder, e.g. xdpole or xhopper")
    parser.add_argument("--ini", default=None, help="the ini in that folder (default: the folder's only one)")
    parser.add_argument("--maxmsteps", type=int, required=True, help="the budget, millions of steps (an integer)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    parser.add_argument("--order", default="evorobotpy2,evoseed", help="which runs first at each worker count")
    parser.add_argument("--scratch", type=Path, default=Path("/tmp/side_by_side"))
    args = parser.parse_args()

    source = args.evorobotpy2 / args.experiment
    ini_name = args.ini or next(p.name for p in source.glob("*.ini"))
    env2 = dict(os.environ, PATH=f"{Path(args.python2).parent}:{os.environ.get('PATH', '')}")
    rows = []
    for workers in (int(w) for w in args.workers.split(",")):
        walls = {}
        for who in args.order.split(","):
            folder = args.scratch / f"{args.experiment}_{who}_w{workers}"
            shutil.rmtree(folder, ignore_errors=True)
            shutil.copytree(source, folder)
            set_budget(folder / ini_name, args.maxmsteps)
            if who == "evorobotpy2":
                command = [args.python2, str(args.evorobotpy2 / "bin" / "es.py"), "-f", ini_name, "-s", str(args.seed),
                           "-w", str(workers)]
                row = run_one(f"evorobotpy2 -w {workers}", command, folder, args.seed, env2)
            else:
                command = [sys.executable, "-m", "evoseed", "es", "-f", ini_name, "-s", str(args.seed), "-w",
                           str(workers), "-q"]
                row = run_one(f"evoseed -w {workers}", command, folder, args.seed, dict(os.environ))
            walls[who] = row["wall_s"]
            rows.append(row)
            print(json.dumps(row), flush=True)
        if len(walls) == 2:
            print(json.dumps({"workers": workers, "evorobotpy2_over_evoseed": round(walls["evorobotpy2"] /
                                                                                    walls["evoseed"], 2)}), flush=True)


if __name__ == "__main__":
    main()
