"""Run each of evorobotpy2's experiments for one generation with ``evoseed es``, each in a copy of its folder.

evorobotpy2 (github snolfi/evorobotpy2, GPL-3) is not part of this repository: give its checkout (or an extracted
snapshot). Every ``x*/`` folder is copied to a scratch folder and its ini run with ``evoseed es -f INI -s 1 -w N
--max-generations 1 -q`` there, the custom environments' modules (``bin/env*Custom.py``) copied beside their ini as
a user would; one line a folder: its ini, the exit status, the wall time, and the last line evoseed printed.

    python tools/evorobotpy2_inis.py /work/ext/evorobotpy2 --workers 2
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evorobotpy2", type=Path, help="evorobotpy2's checkout")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scratch", type=Path, default=Path("/tmp/evorobotpy2_inis"))
    parser.add_argument("--only", default=None, help="comma-separated folder names (default: every x*/)")
    args = parser.parse_args()
    folders = sorted(p for p in args.evorobotpy2.glob("x*") if p.is_dir() and list(p.glob("*.ini")))
    if args.only:
        folders = [p for p in folders if p.name in args.only.split(",")]
    failed = 0
    for source in folders:
        folder = args.scratch / source.name
        shutil.rmtree(folder, ignore_errors=True)
        shutil.copytree(source, folder)
        ini = next(folder.glob("*.ini"))
        environment = next((line.split("=", 1)[1].strip() for line in ini.read_text().splitlines()
                            if line.strip().lower().startswith("environment")), "")
        module = args.evorobotpy2 / "bin" / f"{environment}.py"
        if "Custom" in environment and module.is_file():
            shutil.copy(module, folder / module.name)
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "evoseed", "es", "-f", ini.name, "-s", "1", "-w", str(args.workers),
                               "--max-generations", "1", "-q"], cwd=folder, capture_output=True, text=True)
        wall = time.perf_counter() - started
        last = (done.stderr.strip() or done.stdout.strip()).splitlines()[-1:] or [""]
        if done.returncode == 0:
            last = done.stdout.strip().splitlines()[-2:-1] or last
        failed += done.returncode != 0
        print(f"{source.name:24s} {ini.name:28s} exit {done.returncode}  {wall:6.1f} s  {last[0][:150]}", flush=True)
    print(f"{len(folders) - failed} of {len(folders)} ran")


if __name__ == "__main__":
    main()
