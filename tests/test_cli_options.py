"""Options that cannot apply are refused, not ignored (issue 25, items 4 and 5).

``train --resume DIR`` with an option DIR's manifest already fixes; ``bench WHAT`` with another
benchmark's option; ``bench env`` of a config that is not an environment it can time; the defaults
of an installed package; MuJoCo's log file.
"""

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from evoseed.cli import main

from test_cli_inputs import SMALL_INI  # the small config the CLI tests share


@pytest.fixture(autouse=True)
def _wide_terminal(monkeypatch):
    monkeypatch.setenv("COLUMNS", "10000")  # argparse's usage on one line
    monkeypatch.delenv("SLURM_NTASKS", raising=False)


@pytest.fixture
def no_process(monkeypatch):
    """Fail the test if the code under test starts a process (a launch, a benchmark run)."""
    def refuse(*args, **kwargs):
        raise AssertionError(f"a process was started: {args[0] if args else kwargs}")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    monkeypatch.setattr(subprocess, "run", refuse)


def cli(capsys, *argv):
    """``evoseed ARGV`` in process: (exit status, stdout, stderr lines, argparse usage error)."""
    capsys.readouterr()
    try:
        code, usage = main([str(a) for a in argv]), False
    except SystemExit as exit_:
        code, usage = exit_.code, True
    out, err = capsys.readouterr()
    return code, out, err.splitlines(), usage


def refused_line(result) -> str:
    """The one ``evoseed: error:`` line of a refusal (exit status 2, no traceback, no usage)."""
    code, _, lines, usage = result
    assert code == 2 and not usage and len(lines) == 1, (code, lines)
    assert lines[0].startswith("evoseed: error: "), lines
    return lines[0]


# -- train --resume DIR: the manifest fixes the seeds and the folder ---------------------------


@pytest.fixture
def manifest_run(tmp_path):
    """A folder holding only what the refusals read: a manifest (seed 1, 3 replications) and its config."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "small.ini").write_text(SMALL_INI)
    (run / "evoseed-run.json").write_text(json.dumps({"config": "small.ini", "seed": 1, "replications": 3,
                                                      "maxmsteps": None, "max_generations": 2, "workers": 1}))
    return run


@pytest.mark.parametrize("extra,expected", [
    (["-s", "5"], ["-s: a resumed run keeps its seeds", "seed 1, 3 replications", "-f {run}/small.ini -s 5 -d {run}"]),
    (["--seed=5"], ["-s: ", "-s 5 -d {run}"]),
    (["-n", "3"], ["-n: a resumed run keeps its replications", "seed 1, 3 replications", "-s 4 -n 3 -d {run}"]),
    (["--replications", "1"], ["-n: "]),
    (["--overwrite"], ["--overwrite: a resumed run", "-s 1 -n 3 -d {run} --overwrite"]),
    (["-d", "{other}"], ["-d {other}: a resumed run writes into its own folder {run}", "--resume {other}"]),
    (["-s", "1", "-w", "2"], ["-s: "]),  # refused before -w launches anything
])
def test_resume_refuses_options_the_manifest_fixes(capsys, manifest_run, no_process, extra, expected):
    other = manifest_run.parent / "other"
    fill = {"run": manifest_run, "other": other}
    before = {p.name: p.read_bytes() for p in manifest_run.iterdir()}
    line = refused_line(cli(capsys, "train", "--resume", manifest_run, *[a.format(**fill) for a in extra]))
    for text in expected:
        assert text.format(**fill) in line, (text, line)
    assert {p.name: p.read_bytes() for p in manifest_run.iterdir()} == before
    assert not other.exists()


def test_resume_of_no_run_with_a_refused_option_names_the_folder(capsys, tmp_path, no_process):
    """The folder's own problem comes first: the option would not be the fix."""
    line = refused_line(cli(capsys, "train", "--resume", tmp_path / "none", "-s", 5))
    assert "--resume" in line and "no such folder" in line


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A real run: 2 generations of the small config, seed 1, trained in the current folder (no -d)."""
    import os

    folder = tmp_path_factory.mktemp("finished")
    (folder / "small.ini").write_text(SMALL_INI)
    here = os.getcwd()
    os.chdir(folder)
    try:
        assert main(["train", "-f", "small.ini", "-q", "--max-generations", "2"]) == 0
    finally:
        os.chdir(here)
    return folder


def test_defaults_apply_when_not_resuming(finished):
    """-s, -n and -d have defaults of None for the check; the real ones (1, 1, the current folder) apply."""
    manifest = json.loads((finished / "evoseed-run.json").read_text())
    assert (manifest["seed"], manifest["replications"]) == (1, 1)
    assert (finished / "statS1.npy").is_file() and not (finished / "statS2.npy").exists()


@pytest.mark.parametrize("extra", [[], ["-f", "{run}/small.ini"], ["-d", "{run}"], ["-d", "{run}/."]])
def test_resume_still_takes_its_own_options(capsys, finished, extra):
    code, out, lines, _ = cli(capsys, "train", "--resume", finished, "-q", *[a.format(run=finished) for a in extra])
    assert code == 0 and lines == [], lines
    assert "seed 1: already finished" in out


# -- bench WHAT: each benchmark takes only its own options ------------------------------------


@pytest.mark.parametrize("what,extra,names", [
    ("scale", ["--runs", "5", "--algo", "xnes"], ["--runs 5 --algo xnes"]),
    ("rollout", ["--ranks", "1,2"], ["--ranks 1,2"]),
    ("rollout", ["-f", "x.ini"], ["-f x.ini"]),
    ("train", ["--kernel", "lanes"], ["--kernel lanes"]),
    ("train", ["--costs", "c.npz", "--seed", "3"], ["--costs c.npz --seed 3"]),
    ("large", ["--maxmsteps", "1", "--repeat", "2"], ["--maxmsteps 1 --repeat 2"]),
    ("env", ["--ranks", "2"], ["--ranks 2"]),
    ("dpnv", ["-f", "x.ini", "--measure", "RUN"], ["-f x.ini --measure RUN"]),
])
def test_bench_refuses_another_benchmarks_options(capsys, no_process, what, extra, names):
    """argparse's usage error of ``evoseed bench WHAT`` (its usage line lists what it takes), naming
    the options it does not take; nothing runs (before, they were parsed and ignored)."""
    code, _, lines, usage = cli(capsys, "bench", what, *extra)
    assert code == 2 and usage and len(lines) == 2, lines
    assert lines[0].startswith(f"usage: evoseed bench {what} "), lines
    assert lines[1].startswith(f"evoseed bench {what}: error: unrecognized arguments: "), lines
    for name in names:
        assert name in lines[1]


def documented_bench_commands() -> list[str]:
    """Every ``evoseed bench ...`` command README.md and docs/ show (options and their values)."""
    import re

    root = Path(__file__).resolve().parents[1]
    option = r"\s+--?[a-z][-a-z]*(?:(?:\s+|=)[^\s`#;|()\-][^\s`#;|()]*)?"  # prose wraps lines: \s
    found = set()
    for doc in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        for what, options in re.findall(rf"evoseed bench ([a-z]+)((?:{option})*)", doc.read_text()):
            found.add(f"{what}{' '.join(options.split()) and ' ' + ' '.join(options.split())}")
    return sorted(found)


def test_documented_bench_commands_are_found():
    commands = documented_bench_commands()
    assert {"rollout", "large", "scale", "train --maxmsteps 100 --ranks 1,2 --repeat 3",
            "dpnv --algo openai-es --runs 50 --seed 1001 --json"} <= set(commands), commands


@pytest.mark.parametrize("command", documented_bench_commands())
def test_documented_bench_commands_parse(command):
    from evoseed.cli import build_parser

    args = build_parser().parse_args(["bench", *command.split()])
    assert args.command == "bench" and args.what == command.split()[0]


def test_bench_options_keep_their_defaults():
    from evoseed.cli import build_parser

    parse = build_parser().parse_args
    train = parse(["bench", "train", "--ranks", "1,2"])
    assert (train.config, train.ranks, train.maxmsteps, train.repeat, train.json) == (None, "1,2", 20.0, 1, False)
    dpnv = parse(["bench", "dpnv"])
    assert (dpnv.algo, dpnv.runs, dpnv.budget, dpnv.seed) == ("openai-es", 50, None, 1)
    scale = parse(["bench", "scale", "--json"])
    assert (scale.config, scale.costs, scale.measure, scale.json) == (None, None, None, True)
    assert parse(["bench", "rollout"]).kernel == "scalar,lanes"


# -- bench env and bench train of a config of another kind: one line ---------------------------

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "src" / "evoseed" / "data" / "evorobotpy"


@pytest.mark.parametrize("config", [ROOT / "configs" / "ErDpole.ini", ROOT / "configs" / "strategies" / "ErDpole-CMAES.ini",
                                    BUNDLED / "ErDpole.ini", "DpoleClassic"])
def test_bench_env_refuses_the_compiled_double_pole(capsys, tmp_path, no_process, config):
    """Before: an AttributeError traceback ('DoublePoleTask' object has no attribute 'close')."""
    if config == "DpoleClassic":
        config = tmp_path / "classic.ini"
        config.write_text(SMALL_INI.replace("ErDpole", "DpoleClassic"))
    line = refused_line(cli(capsys, "bench", "env", "-f", config))
    assert f"-f {config}: bench env measures Gymnasium, PyBullet and MuJoCo environments" in line
    assert "compiled double pole" in line and "evoseed bench rollout" in line


@pytest.mark.parametrize("what", ["env", "train"])
@pytest.mark.parametrize("config,expected", [
    (BUNDLED / "xdiscrim" / "ErDiscrim.ini", "not part of evoseed"),
    (BUNDLED / "xpredprey" / "ErPredprey.ini", "nrobots"),
])
def test_bench_of_a_refused_config_is_one_line(capsys, no_process, what, config, expected):
    assert expected in refused_line(cli(capsys, "bench", what, "-f", config))


def test_bench_train_row_of_a_one_generation_run(tmp_path):
    """``bench train -f CONFIG --maxmsteps 0.001``: one generation has no middle and late thirds
    (before: ZeroDivisionError in numpy's average, a traceback)."""
    import numpy as np

    from evoseed.bench.train import _train_row, print_train

    columns = "generation,steps,seconds,idle_share,evaluate_s,wait_s,comm_s,noise_s,update_s"
    (tmp_path / "S1.csv").write_text(f"{columns}\n1,300,0.5,0.25,0.4,0.05,0.01,0.01,0.01\n")
    np.save(tmp_path / "statS1.npy", np.zeros(6))
    cfg = SimpleNamespace(adapt=SimpleNamespace(sample_size=3))
    row = _train_row(tmp_path, 1, 1, 2.0, 2, cfg, SimpleNamespace(nparams=79), 10.0)
    assert row["idle_share_thirds"] == [0.25, None, None] and row["idle_share"] == 0.25
    row.pop("_stats")
    lines = []
    print_train({"config": "c.ini", "maxmsteps": 0.001, "cores": 2, "repeat": 1, "identical_stats": True,
                  "runs": [row]}, lines.append)
    assert "25.0%/  -  /  -  " in lines[-1]
    json.dumps(row)


def test_bench_run_that_fails_is_one_line(monkeypatch):
    """A benchmark's ``evoseed train`` that fails: one line (its own error above), not a CalledProcessError."""
    from evoseed.bench import train
    from evoseed.errors import EvoseedError

    monkeypatch.setattr(subprocess, "run", lambda *a, **k: SimpleNamespace(returncode=2))
    with pytest.raises(EvoseedError, match=r"bench: the run evoseed train -f x.ini failed \(exit status 2\)"):
        train.run_quietly([sys.executable, "-m", "evoseed", "train", "-f", "x.ini"])


# -- the defaults of an installed package -------------------------------------------------------


def default_paths(monkeypatch) -> dict[str, Path]:
    """The file each bench command reads when not told one, caught where it would be read."""
    from evoseed import bench
    from evoseed.bench import env as bench_env
    from evoseed.bench import train as bench_train
    from evoseed.bench.scale import costs as costs_mod
    from evoseed.bench.scale.model import run_scale

    seen = {}

    class Caught(Exception):
        pass

    def catch(name):
        def read(path, *args, **kwargs):
            seen[name] = Path(path)
            raise Caught
        return read

    monkeypatch.setattr(bench_train, "bench_train", catch("bench train"))
    monkeypatch.setattr(bench_env, "bench_env", catch("bench env"))
    monkeypatch.setattr(costs_mod, "load", catch("bench scale"))
    for call in (lambda: bench.run_bench("train"), lambda: bench.run_bench("env"), lambda: run_scale()):
        with pytest.raises(Caught):
            call()
    return seen


def test_default_files_lie_inside_the_installed_package(monkeypatch):
    """Before: configs/ErDpole.ini, configs/Hopper-v5.ini and benchmarks/scale_ErDpole.npz of the
    repository root, which a non-editable install does not have."""
    import tomllib
    from fnmatch import fnmatch

    import evoseed

    package = Path(evoseed.__file__).resolve().parent
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["evoseed"]
    paths = default_paths(monkeypatch)
    assert set(paths) == {"bench train", "bench env", "bench scale"}
    for command, path in paths.items():
        inside = path.resolve().relative_to(package)  # ValueError if not inside
        assert path.is_file(), (command, path)
        assert any(fnmatch(inside.as_posix(), g) for g in globs), (command, inside, globs)  # in the wheel


def test_bundled_hopper_config_is_the_clones():
    from evoseed.bench.bundled import hopper_v5_config

    assert hopper_v5_config().read_bytes() == (ROOT / "configs" / "Hopper-v5.ini").read_bytes()


# -- MuJoCo's log file --------------------------------------------------------------------------

TINY_MUJOCO = """[ADAPT]
environment = {env}
maxmsteps = 1
sampleSize = 1
[POLICY]
ntrials = 1
nttrials = 1
maxsteps = 5
nhiddens = 3
bias = 1
out_type = 2
architecture = 0
afunction = 2
"""  # the network of tests/test_gym.py's trainings: its compiled code is shared


def run_in(folder, *args):
    env = dict(__import__("os").environ, COLUMNS="10000")
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, cwd=folder, env=env,
                          timeout=600)


def test_mujoco_run_writes_no_log_file_in_the_current_folder(tmp_path):
    """Gymnasium's HalfCheetah model gives MuJoCo a deprecation warning each time it compiles it
    (settotalmass); MuJoCo appended it to MUJOCO_LOG.TXT in the current folder (one was committed
    at the repository's root). It still shows on the console."""
    pytest.importorskip("mujoco")
    (tmp_path / "cheetah.ini").write_text(TINY_MUJOCO.format(env="HalfCheetah-v5"))
    proc = run_in(tmp_path, "-m", "evoseed", "train", "-f", "cheetah.ini", "-d", "out", "--max-generations", 1, "-q")
    assert proc.returncode == 0, proc.stderr
    if "settotalmass" not in proc.stdout + proc.stderr:
        pytest.skip("this MuJoCo/Gymnasium compiles HalfCheetah with no warning")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists() and not (tmp_path / "out" / "MUJOCO_LOG.TXT").exists()


def test_mujoco_warning_of_a_bad_state_writes_no_log_file(tmp_path):
    """A warning MuJoCo gives whatever the model: a NaN position (mj_checkPos), in an env evoseed made."""
    pytest.importorskip("mujoco")
    (tmp_path / "hopper.ini").write_text(TINY_MUJOCO.format(env="Hopper-v5"))
    script = ("import mujoco\n"
              "from evoseed.config import load_config\nfrom evoseed.task import Task\n"
              "env = Task(load_config('hopper.ini')).env.unwrapped\n"
              "env.data.qpos[0] = float('nan')\nmujoco.mj_checkPos(env.model, env.data)\n"
              "print('warnings:', env.data.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number)\n")
    proc = run_in(tmp_path, "-c", script)
    assert proc.returncode == 0, proc.stderr
    assert "warnings: 1" in proc.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
