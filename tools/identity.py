"""The bit-identity reference set of issue 26 ("unchanged results"): run it, print each run's digests, and
record them or compare them with a record.

    python tools/identity.py --record benchmarks/identity.json   # with the code before a change
    python tools/identity.py --check benchmarks/identity.json    # with the code after it: exit 1 if any differs

The runs: configs/ErDpole.ini to 10^8 steps, seed 1, on 1 and on 2 workers; every strategy (OpenAI-ES and the
four of configs/strategies/) to 3 x 10^6 steps; evorobotpy's normalised PyBullet Hopper (xhopper/hopper.ini,
normalize = 1) for 20 generations; and ``evoseed bench dpnv`` of OpenAI-ES and CMA-ES, 2 runs of 10,000 evaluations each (their
evaluation counts, not their times). A run's digest is the sha256 of its statS, bestgS and centroidS files
(S<seed>.fit and S<seed>.csv hold times). About 3 minutes on 2 cores, warm; ``--only NAME`` runs one.
numpy's linear algebra and vector maths (CMA-ES, xNES, sNES) round differently on different CPUs (AVX2 and
AVX-512 ones, and two AVX2 kinds seen here; docs/dpnv.md), so those runs' records list a digest per machine kind
seen (the code unchanged between them); the others' digests are everyone's.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HOPPER = ROOT / "src" / "evoseed" / "data" / "evorobotpy" / "xhopper" / "hopper.ini"
RUN_FILES = ("statS1.npy", "bestgS1.npy", "centroidS1.npy")


def _trainings() -> dict[str, list[str]]:
    runs = {"ErDpole-1e8-w1": ["-f", "configs/ErDpole.ini", "-w", "1", "--maxmsteps", "100"],
            "ErDpole-1e8-w2": ["-f", "configs/ErDpole.ini", "-w", "2", "--maxmsteps", "100"],
            "Salimans-3e6": ["-f", "configs/ErDpole.ini", "-w", "2", "--maxmsteps", "3"]}
    for config in sorted((ROOT / "configs" / "strategies").glob("*.ini")):
        runs[f"{config.stem.split('-')[-1]}-3e6"] = ["-f", str(config.relative_to(ROOT)), "-w", "2", "--maxmsteps", "3"]
    runs["HopperBullet-normalize-20g"] = ["-f", str(HOPPER), "-w", "2", "--max-generations", "20"]
    return runs


DPNV = {"dpnv-openai-es": ["--algo", "openai-es"], "dpnv-cmaes": ["--algo", "cmaes"]}


def _evoseed(*args: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "evoseed", *args], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"identity: evoseed {' '.join(args)} failed: {proc.stderr.strip()[-300:]}")
    return proc


def digest_training(args: list[str], work: Path) -> str:
    out = work / "run"
    _evoseed("train", *args, "-s", "1", "-d", str(out), "-q")
    h = hashlib.sha256()
    for name in RUN_FILES:
        h.update((out / name).read_bytes())
    return h.hexdigest()


def digest_dpnv(args: list[str]) -> str:
    result = json.loads(_evoseed("bench", "dpnv", *args, "--runs", "2", "--budget", "10000", "--json").stdout.strip().splitlines()[-1])
    kept = {k: v for k, v in result.items() if "second" not in k and "time" not in k}
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--record", metavar="FILE", help="write the digests to FILE")
    what.add_argument("--check", metavar="FILE", help="compare the digests with FILE's; exit 1 if any differs")
    parser.add_argument("--only", metavar="NAME", help="run only this one")
    args = parser.parse_args()
    expected = json.loads(Path(args.check).read_text()) if args.check else {}
    digests, differ = {}, []
    jobs = {**{k: ("train", v) for k, v in _trainings().items()}, **{k: ("dpnv", v) for k, v in DPNV.items()}}
    for name, (kind, job_args) in jobs.items():
        if args.only and name != args.only:
            continue
        with tempfile.TemporaryDirectory() as work:
            digest = digest_training(job_args, Path(work)) if kind == "train" else digest_dpnv(job_args)
        digests[name] = digest
        known = expected.get(name, [])
        known = [known] if isinstance(known, str) else known  # a run's digest, or its digests on each machine kind
        verdict = "" if not args.check else ("  same" if digest in known else "  DIFFERS")
        if verdict.strip() == "DIFFERS":
            differ.append(name)
        print(f"{name:28s} {digest}{verdict}", flush=True)
    if args.record:
        Path(args.record).write_text(json.dumps(digests, indent=2) + "\n")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
