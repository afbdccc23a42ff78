"""Bad input to every ``evoseed`` command: one line on stderr naming the problem, a non-zero exit
status (2), never a Python traceback, and nothing started.

Most cases run ``evoseed.cli.main([...])`` in this process (fast) and read stderr with ``capsys``;
a few run ``python -m evoseed`` to prove it end to end (exit status, no traceback).

The one exception to "one line": argparse's own usage errors (a value an option's type refuses, a
missing required option, an unknown choice) print argparse's standard two lines, ``usage: ...``
and ``evoseed COMMAND: error: argument OPTION: ...``, and exit with status 2 (``SystemExit(2)`` in
process). That is accepted here; the second line still names the option. (On a narrow terminal
the usage line wraps; these tests set ``COLUMNS`` wide so that it is exactly two lines.)

Decisions tested here, not only refusals: an integer genotype array of the right length is
accepted (as float64, same result as the float file); seeds beyond 2**64 are accepted.
"""

import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from evoseed.cli import main
from evoseed.config import AdaptConfig, PolicyConfig, load_config
from evoseed.errors import EvoseedError
from evoseed.io.checkpoint import load_checkpoint

from conftest import CONFIG, REFERENCE_DIR

GENOTYPE = REFERENCE_DIR / "bestgS1.npy"  # 541 parameters: configs/ErDpole.ini's LSTM 3-10-1
NPARAMS = 541

# In-process hypothesis tests: function-scoped fixtures (capsys, tmp_path) are shared by the
# examples of one test, which is what we want (each example clears capsys, makes its own files).
PROPERTY = settings(max_examples=30, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

SMALL_INI = """[ADAPT]
environment = ErDpole
maxmsteps = 0.01
sampleSize = 3
sameenvcond = 1
[POLICY]
ntrials = 1
nttrials = 2
maxsteps = 50
nhiddens = 3
bias = 1
architecture = 3
afunction = 3
"""

# What str.splitlines() breaks on. Drawn .ini values and short names leave these out (a line break
# would make another .ini line); test_odd_path_names_stay_one_line puts them in on purpose.
LINE_BREAKS = "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"
ONE_LINE_TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters=LINE_BREAKS + "\x00"),
                        max_size=20)


# -- helpers ------------------------------------------------------------------------------------


@pytest.fixture(autouse=True)
def _wide_terminal_and_no_launch(monkeypatch):
    """argparse's usage on one line; and no test here may start a process through the code under
    test (no mpiexec -n 100000, no benchmark): a refused input must be refused before that."""
    monkeypatch.setenv("COLUMNS", "10000")
    monkeypatch.delenv("SLURM_NTASKS", raising=False)

    real = {"Popen": subprocess.Popen, "run": subprocess.run}

    def guarded(name):
        def start(*args, **kwargs):
            command = args[0] if args else kwargs.get("args")
            words = [str(w) for w in command] if isinstance(command, (list, tuple)) else str(command).split()
            # what evoseed itself would start: mpiexec, or Python (a rank, a benchmark run). Helpers
            # of the libraries it uses may run (matplotlib's fc-list on its first font-cache build).
            if not words or any("mpiexec" in w or "python" in Path(w).name or w == sys.executable for w in words[:1]):
                raise AssertionError(f"a process was started: {command}")
            return real[name](*args, **kwargs)
        return start

    monkeypatch.setattr(subprocess, "Popen", guarded("Popen"))
    monkeypatch.setattr(subprocess, "run", guarded("run"))


def cli(capsys, *argv):
    """``evoseed ARGV`` in process: (exit status, stdout, stderr, argparse_usage_error)."""
    capsys.readouterr()
    try:
        code = main([str(a) for a in argv])
        usage = False
    except SystemExit as exit_:
        code, usage = exit_.code, True
    out, err = capsys.readouterr()
    return code, out, err, usage


def assert_refused(result, *names, usage_ok=False):
    """One line on stderr naming every one of ``names``, exit status 2, no traceback (or, if
    ``usage_ok``, argparse's two-line usage error whose error line names them)."""
    code, _, err, usage = result
    assert "Traceback" not in err
    lines = err.splitlines()  # breaks on \r, \x1c, \u2028, ... too: those must be escaped
    if usage:
        assert usage_ok, f"unexpected argparse error: {err!r}"
        assert code == 2 and len(lines) == 2, err
        assert lines[0].startswith("usage: evoseed") and ": error: " in lines[1], err
        line = lines[1]
    else:
        assert code == 2, (code, err)
        assert len(lines) == 1 and lines[0].startswith("evoseed: error: "), err
        line = lines[0]
    for name in names:
        assert str(name) in line, (name, line)
    return line


def small_config(folder, text=SMALL_INI, name="small.ini") -> Path:
    path = Path(folder) / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def module_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli_inputs")


@pytest.fixture(scope="module")
def finished_run(module_dir):
    """A folder an (in-process) evoseed train wrote: 2 generations of the small config, seed 1."""
    config = small_config(module_dir)
    out = module_dir / "run"
    assert main(["train", "-f", str(config), "-d", str(out), "-q", "--max-generations", "2"]) == 0
    assert (out / "checkpointS1.npz").is_file() and (out / "evoseed-run.json").is_file()
    return out


def copy_run(run: Path, where) -> Path:
    target = Path(where) / "run"
    shutil.copytree(run, target)
    return target


# -- numeric options: negative, zero, non-integer, not a number --------------------------------

NOT_AN_INT = st.one_of(
    st.floats().map(repr),  # "1.5", "2.0", "1e+300", "nan", "inf": int() refuses every one
    ONE_LINE_TEXT.filter(lambda t: not _parses(int, t)),
)
NOT_A_FLOAT = ONE_LINE_TEXT.filter(lambda t: not _parses(float, t))


def _parses(kind, text) -> bool:
    try:
        kind(text)
        return True
    except ValueError:
        return False


def bad_value(kind: str):
    """Values the option of ``kind`` must refuse."""
    if kind == "positive":
        return st.one_of(st.integers(max_value=0).map(str), NOT_AN_INT)
    if kind == "nonnegative":
        return st.one_of(st.integers(max_value=-1).map(str), NOT_AN_INT)
    if kind == "budget":  # millions of steps: a finite number making at least one step
        return st.one_of(st.floats(max_value=0).map(repr), st.floats(0, 4.9e-7).map(repr),
                         st.sampled_from(["nan", "inf", "-inf", "1e303"]), NOT_A_FLOAT)
    if kind == "ranks":
        return st.one_of(st.lists(st.integers(-10**6, 0), min_size=1, max_size=3).map(lambda r: ",".join(map(str, r))),
                         st.lists(st.integers(1, 8), max_size=2).map(lambda r: ",".join(map(str, r + [0]))),
                         NOT_AN_INT.filter(lambda t: "," not in t), st.just(""))
    raise ValueError(kind)


TEST_OPTIONS = [("--episodes", "positive"), ("--seed", "nonnegative")]
TRAIN_OPTIONS = [("--seed", "nonnegative"), ("--replications", "positive"), ("--workers", "positive"),
                 ("--max-generations", "positive"), ("--maxmsteps", "budget")]
RENDER_OPTIONS = [("--episodes", "positive"), ("--seed", "nonnegative"), ("--fps", "positive"),
                  ("--every", "positive"), ("--max-frames", "positive")]
BENCH_OPTIONS = [("--repeat", "positive"), ("--maxmsteps", "budget"), ("--ranks", "ranks")]


@st.composite
def option_and_bad_value(draw, options):
    option, kind = draw(st.sampled_from(options))
    return option, draw(bad_value(kind))


@PROPERTY
@given(bad=option_and_bad_value(TEST_OPTIONS))
def test_test_refuses_bad_numbers(capsys, bad):
    option, value = bad
    assert_refused(cli(capsys, "test", "-f", CONFIG, "-t", GENOTYPE, f"{option}={value}"), option, usage_ok=True)


@PROPERTY
@given(bad=option_and_bad_value(TRAIN_OPTIONS))
def test_train_refuses_bad_numbers_before_starting(capsys, tmp_path, bad):
    option, value = bad
    config = small_config(tmp_path)
    out = tmp_path / "out"
    assert_refused(cli(capsys, "train", "-f", config, "-d", out, "--max-generations=1", f"{option}={value}"),
                   option, usage_ok=True)
    assert not out.exists()  # nothing started, not even the output folder


@PROPERTY
@given(bad=option_and_bad_value(TRAIN_OPTIONS))
def test_train_resume_refuses_bad_numbers(capsys, tmp_path, finished_run, bad):
    option, value = bad
    run = Path(tempfile.mkdtemp(dir=tmp_path))
    run = copy_run(finished_run, run)
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    assert_refused(cli(capsys, "train", "--resume", run, f"{option}={value}"), option, usage_ok=True)
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before


@PROPERTY
@given(bad=option_and_bad_value(RENDER_OPTIONS))
def test_render_refuses_bad_numbers(capsys, tmp_path, bad):
    option, value = bad
    assert_refused(cli(capsys, "render", "-f", CONFIG, "-t", GENOTYPE, "--out", tmp_path / "x.gif",
                       f"{option}={value}"), option, usage_ok=True)
    assert not (tmp_path / "x.gif").exists()


@PROPERTY
@given(bad=option_and_bad_value(BENCH_OPTIONS), what=st.sampled_from(["train", "large", "rollout"]))
def test_bench_refuses_bad_numbers_before_any_benchmark(capsys, bad, what):
    """Checked up front (before this change ``--ranks 0`` or ``--maxmsteps -1`` ran the warm-up
    training, then died with a CalledProcessError traceback); the autouse fixture fails the test
    if a benchmark process is started."""
    option, value = bad
    assert_refused(cli(capsys, "bench", what, f"{option}={value}"), option, usage_ok=True)


@pytest.mark.parametrize("argv,names", [
    (["-w", "-1"], ["-w/--workers", "-1"]),
    (["-w", "0"], ["-w/--workers"]),
    (["-w", "1.5"], ["-w/--workers", "1.5"]),
    (["-s", "-3"], ["-s/--seed", "-3"]),
    (["-n", "0"], ["-n/--replications"]),
    (["-n", "two"], ["-n/--replications", "two"]),
    (["--max-generations", "-2"], ["--max-generations"]),
    (["--maxmsteps", "-1"], ["--maxmsteps", "maxmsteps"]),
    (["--maxmsteps", "0"], ["--maxmsteps"]),
    (["--maxmsteps", "1e-9"], ["--maxmsteps"]),
    (["--maxmsteps", "nan"], ["--maxmsteps"]),
    (["--maxmsteps", "lots"], ["--maxmsteps", "lots"]),
])
def test_train_short_options_and_negative_numbers(capsys, tmp_path, argv, names):
    """The short spellings, with a negative number as a separate argument (argparse takes '-1' as
    a value, not as an option)."""
    config = small_config(tmp_path)
    assert_refused(cli(capsys, "train", "-f", config, "-d", tmp_path / "out", *argv), *names, usage_ok=True)
    assert not (tmp_path / "out").exists()


@PROPERTY
@given(workers=st.integers(8 * (os.cpu_count() or 1) + 1, 10**12))
def test_workers_beyond_the_machine(capsys, tmp_path, workers):
    """-w N beyond 8 per core: refused before the launcher starts (the fixture fails the test if
    it starts), naming -w N."""
    config = small_config(tmp_path)
    line = assert_refused(cli(capsys, "train", "-f", config, "-d", tmp_path / "out", "-w", workers), f"-w {workers}")
    assert "cores" in line and "mpiexec -f HOSTFILE" in line


@PROPERTY
@given(tasks=st.integers(1, 16), extra=st.integers(1, 10**6))
def test_workers_beyond_the_slurm_allocation(capsys, tmp_path, monkeypatch, tasks, extra):
    monkeypatch.setenv("SLURM_NTASKS", str(tasks))
    workers = max(2, tasks + extra)
    config = small_config(tmp_path)
    line = assert_refused(cli(capsys, "train", "-f", config, "-d", tmp_path / "out", "-w", workers), f"-w {workers}")
    assert f"the Slurm allocation has {tasks} tasks" in line


def test_workers_refused_under_an_mpi_launcher(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("PMI_SIZE", "2")
    assert_refused(cli(capsys, "train", "-f", small_config(tmp_path), "-d", tmp_path / "out", "-w", 2), "-w")


@pytest.mark.parametrize("argv,names", [
    (["test", "-f", CONFIG], ["-t/--genotype"]),
    (["test", "-t", GENOTYPE], ["-f/--config"]),
    (["render", "-t", GENOTYPE], ["-f/--config"]),
    (["plot"], ["-d/--outdir"]),
    (["bench"], ["what"]),
    (["bench", "everything"], ["what", "everything"]),
    (["bench", "train", "--split", "halves"], ["--split", "halves"]),
    (["plot", "-d", ".", "--log-x", "--linear-x"], ["--linear-x", "--log-x"]),
    (["train", "--frobnicate"], ["--frobnicate"]),
    (["nosuchcommand"], ["nosuchcommand"]),
])
def test_argparse_usage_errors(capsys, argv, names):
    assert_refused(cli(capsys, *argv), *names, usage_ok=True)


def test_no_arguments_lists_the_commands(capsys):
    code, out, err, _ = cli(capsys)
    assert code == 2 and out == ""
    assert err.startswith("usage: evoseed")
    for command in ("test", "train", "plot", "render", "bench"):
        assert re.search(rf"^\s+{command}\s+\S", err, re.MULTILINE), command  # each listed with its help


def test_train_without_config_or_resume(capsys, tmp_path):
    assert_refused(cli(capsys, "train", "-d", tmp_path / "out"), "-f CONFIG", "--resume")
    assert not (tmp_path / "out").exists()


def test_huge_seeds_are_accepted(capsys, tmp_path):
    """Decision: any non-negative integer is a seed (keys go through numpy's SeedSequence)."""
    seed = 2**70 + 3
    code, _, err, _ = cli(capsys, "train", "-f", small_config(tmp_path), "-d", tmp_path / "out", "-q",
                          "--max-generations", 1, "-s", seed)
    assert code == 0, err
    assert (tmp_path / "out" / f"statS{seed}.npy").is_file()


# -- config files -------------------------------------------------------------------------------

ADAPT_KEYS = {f.metadata["ini"] or f.name: f for f in fields(AdaptConfig)}
POLICY_KEYS = {f.metadata["ini"] or f.name: f for f in fields(PolicyConfig)}
KNOWN_KEYS = {k.lower() for k in ADAPT_KEYS} | {k.lower() for k in POLICY_KEYS}
INT_SPELLING = re.compile(r"[+-]?[0-9]+")  # what the config accepts for an integer key
FLOAT_SPELLING = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def base_sections():
    sections = {}
    for line in SMALL_INI.splitlines():
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
        else:
            key, value = (s.strip() for s in line.split("=", 1))
            current[key] = value
    return sections


def ini_text(sections) -> str:
    return "".join(f"[{name}]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items()) for name, keys in sections.items())


def _section_of(key):
    return "ADAPT" if key in ADAPT_KEYS else "POLICY"


@st.composite
def broken_config(draw):
    """(ini text, words the error must contain): one defect in an otherwise good config."""
    s = base_sections()
    defect = draw(st.sampled_from(["no_adapt", "no_environment", "unknown_section", "unknown_key",
                                   "wrong_type", "non_positive_size", "negative_count", "lstm_without_hiddens",
                                   "unsupported_value"]))
    if defect == "no_adapt":
        del s["ADAPT"]
        return ini_text(s), ["missing section [ADAPT]"]
    if defect == "no_environment":
        del s["ADAPT"]["environment"]
        return ini_text(s), ["environment"]
    if defect == "unknown_section":
        name = draw(st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,10}", fullmatch=True).filter(
            lambda n: n not in ("ADAPT", "POLICY")))
        s[name] = {"x": "1"}
        return ini_text(s), [f"[{name}]"]
    if defect == "unknown_key":
        key = draw(st.from_regex(r"[a-zA-Z][a-zA-Z0-9_]{0,15}", fullmatch=True).filter(
            lambda k: k.lower() not in KNOWN_KEYS))
        section = draw(st.sampled_from(["ADAPT", "POLICY"]))
        s[section][key] = draw(st.sampled_from(["1", "0.5", "yes"]))
        return ini_text(s), ["unknown key", key.lower()]  # configparser lowercases keys
    if defect == "wrong_type":
        key = draw(st.sampled_from(sorted(ADAPT_KEYS.keys() | POLICY_KEYS.keys())))
        f = ADAPT_KEYS.get(key) or POLICY_KEYS[key]
        if f.type is int:
            value = draw(st.one_of(st.floats().map(repr), ONE_LINE_TEXT).filter(
                lambda v: not INT_SPELLING.fullmatch(v.strip())))
        elif f.type is float:
            value = draw(ONE_LINE_TEXT.filter(lambda v: not FLOAT_SPELLING.fullmatch(v.strip())))
        else:  # a string key: a value nobody knows
            value = draw(ONE_LINE_TEXT.filter(lambda v: v.strip() not in ("auto", "shared", "reduce", "episodes",
                                                                           "pairs", "Salimans", "ErDpole")))
            if key == "environment":
                value = "NoSuchWorld" + value.strip()
        s[_section_of(key)][key] = value
        return ini_text(s), [key]
    if defect == "non_positive_size":
        key = draw(st.sampled_from(["sampleSize", "ntrials", "maxsteps", "maxmsteps", "checkpointeach",
                                    "checksumeach", "stepsize", "noiseStdDev"]))
        if ADAPT_KEYS.get(key, POLICY_KEYS.get(key)).type is int:
            value = str(draw(st.integers(max_value=0)))
        else:
            value = repr(draw(st.one_of(st.floats(max_value=0, allow_nan=False, allow_infinity=False),
                                        st.floats(0, 4.9e-7) if key == "maxmsteps" else st.just(0.0))))
        s[_section_of(key)][key] = value
        return ini_text(s), [key]
    if defect == "negative_count":
        key = draw(st.sampled_from(["nttrials", "saveeach", "nhiddens"]))
        s[_section_of(key)][key] = str(draw(st.integers(max_value=-1)))
        return ini_text(s), [key]
    if defect == "lstm_without_hiddens":
        s["POLICY"]["architecture"] = draw(st.sampled_from(["1", "3"]))
        s["POLICY"]["nhiddens"] = str(draw(st.integers(max_value=0)))
        return ini_text(s), ["nhiddens"]
    key, allowed = draw(st.sampled_from([("architecture", {0, 1, 2, 3}), ("out_type", {1, 2, 3, 4}),
                                         ("afunction", {1, 2, 3}), ("bias", {0, 1}), ("sameenvcond", {0, 1})]))
    s[_section_of(key)][key] = str(draw(st.integers(-10**9, 10**9).filter(lambda v: v not in allowed)))
    return ini_text(s), [key]


@PROPERTY
@given(case=broken_config(), command=st.sampled_from(["test", "train", "render"]))
def test_broken_config_names_the_key(capsys, tmp_path, case, command):
    text, words = case
    config = small_config(tmp_path, text, name="broken.ini")
    out = tmp_path / "out"
    argv = {"test": ["test", "-f", config, "-t", GENOTYPE, "--episodes", 1],
            "train": ["train", "-f", config, "-d", out, "--max-generations", 1],
            "render": ["render", "-f", config, "-t", GENOTYPE, "--out", tmp_path / "x.gif"]}[command]
    assert_refused(cli(capsys, *argv), config, *words)
    assert not out.exists() and not (tmp_path / "x.gif").exists()


@PROPERTY
@given(data=st.one_of(st.text(st.characters(blacklist_categories=("Cs",)), max_size=300).map(str.encode),
                      st.binary(max_size=300)))
def test_arbitrary_config_file_is_refused_in_one_line(capsys, tmp_path, data):
    path = tmp_path / "any.ini"
    path.write_bytes(data)
    try:
        load_config(path)
        assume(False)  # a valid config (hypothesis never finds one, but it is not a refusal case)
    except EvoseedError:
        pass
    assert_refused(cli(capsys, "train", "-f", path, "-d", tmp_path / "out"), path)
    assert_refused(cli(capsys, "test", "-f", path, "-t", GENOTYPE), path)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("make", ["missing", "folder"])
def test_config_that_is_no_file(capsys, tmp_path, make):
    path = tmp_path / "c.ini"
    if make == "folder":
        path.mkdir()
    for argv in (["train", "-f", path, "-d", tmp_path / "out"], ["test", "-f", path, "-t", GENOTYPE],
                 ["render", "-f", path, "-t", GENOTYPE, "--out", tmp_path / "x.gif"],
                 ["bench", "train", "-f", path]):
        assert_refused(cli(capsys, *argv), path)


# -- genotype files -----------------------------------------------------------------------------


def npy_with_header(header: str, tail: bytes) -> bytes:
    h = header.encode("latin-1")
    h += b" " * ((64 - (10 + len(h) + 1) % 64) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(h).to_bytes(2, "little") + h + tail


NPY_HEADERS = st.builds(
    lambda descr, order, shape: "{'descr': %s, 'fortran_order': %s, 'shape': %s, }" % (descr, order, shape),
    st.sampled_from(["'<f8'", "'>f8'", "'<i4'", "'|O'", "'|V0'", "'<U0'", "'<U3'", "'|b1'", "'<c16'", "5", "'xx'",
                     "[('a', '<f8')]", "None"]),
    st.sampled_from(["False", "True", "1"]),
    st.sampled_from(["(541,)", "(1000000000000,)", "(100000, 100000, 100000)", "(-1,)", "()", "(0,)", "(1, 541)",
                     "(541, 1)", "('a',)", "(1.5,)", "541", "(10**12,)"]),
)

NOT_A_GENOTYPE = st.one_of(
    st.binary(max_size=2000),
    st.binary(max_size=200).map(lambda b: b"\x93NUMPY" + b),                 # the magic, then junk
    st.tuples(NPY_HEADERS, st.binary(max_size=64)).map(lambda t: npy_with_header(*t)),  # crafted headers
    st.text(max_size=200).map(str.encode),
)


HUGE_F8 = npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }", bytes(80))
HUGE_V0 = npy_with_header("{'descr': '|V0', 'fortran_order': False, 'shape': (1000000000000,), }", b"")


@settings(max_examples=50, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=NOT_A_GENOTYPE, command=st.sampled_from(["test", "render"]))
@example(data=HUGE_F8, command="test")  # was: MemoryError traceback (np.load asked for 7.3 TiB)
@example(data=HUGE_V0, command="test")  # was: np.load hung
@example(data=HUGE_F8[:-40], command="render")
def test_any_bytes_as_genotype_are_refused_in_one_line(capsys, tmp_path, data, command):
    """Random bytes, junk after the .npy magic, headers announcing 10^12 values or a zero-size
    dtype (np.load trusted those: MemoryError, or a hang, before io/files.py checked the header)."""
    path = tmp_path / "g.npy"
    path.write_bytes(data)
    argv = ["test", "-f", CONFIG, "-t", path, "--episodes", 1] if command == "test" else \
        ["render", "-f", CONFIG, "-t", path, "--out", tmp_path / "x.gif"]
    assert_refused(cli(capsys, *argv), path)


def _save(path, array):
    with open(path, "wb") as f:
        np.save(f, array, allow_pickle=True)


WRONG_ARRAYS = st.one_of(
    st.integers(0, 3000).filter(lambda n: n != NPARAMS).map(lambda n: ("length", np.zeros(n))),
    st.sampled_from([(1, NPARAMS), (NPARAMS, 1), (2, NPARAMS), (23, 23)]).map(lambda s: ("2-D", np.zeros(s))),
    st.just(("object", np.array([0.0] * NPARAMS, dtype=object))),
    st.just(("bool", np.zeros(NPARAMS, dtype=bool))),
    st.just(("complex", np.zeros(NPARAMS, dtype=complex))),
    st.just(("structured", np.zeros(NPARAMS, dtype=[("w", "<f8")]))),
    st.just(("strings", np.array(["0.0"] * NPARAMS))),
    st.sampled_from([np.nan, np.inf, -np.inf]).map(lambda v: ("non-finite", np.full(NPARAMS, v))),
    st.just(("npz", None)),
    st.just(("folder", None)),
    st.just(("missing", None)),
)


@PROPERTY
@given(case=WRONG_ARRAYS, command=st.sampled_from(["test", "render"]))
def test_wrong_genotype_arrays_are_refused(capsys, tmp_path, case, command):
    kind, array = case
    path = Path(tempfile.mkdtemp(dir=tmp_path)) / "g.npy"
    if kind == "npz":
        with open(path, "wb") as f:
            np.savez(f, genotype=np.zeros(NPARAMS))
    elif kind == "folder":
        path.mkdir()
    elif kind != "missing":
        _save(path, array)
    argv = ["test", "-f", CONFIG, "-t", path, "--episodes", 1] if command == "test" else \
        ["render", "-f", CONFIG, "-t", path, "--out", path.parent / "x.gif"]
    line = assert_refused(cli(capsys, *argv), path)
    if kind in ("length", "2-D"):
        assert f"needs {NPARAMS} parameters" in line
    assert not (path.parent / "x.gif").exists()


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(dtype=st.sampled_from([np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.float32]),
       values=st.lists(st.integers(-3, 3), min_size=NPARAMS, max_size=NPARAMS))
def test_integer_genotype_of_the_right_length_is_accepted(capsys, tmp_path, dtype, values):
    """Decision: an int (or float32) array of the right length is a genotype, read as float64:
    the same result as the float64 file of the same values."""
    values = np.abs(values) if np.issubdtype(dtype, np.unsignedinteger) else np.array(values)
    results = []
    for name, array in (("int.npy", values.astype(dtype)), ("float.npy", values.astype(np.float64))):
        np.save(tmp_path / name, array)
        code, out, err, _ = cli(capsys, "test", "-f", CONFIG, "-t", tmp_path / name, "--episodes", 2, "--json")
        assert code == 0 and err == "", err
        results.append(json.loads(out.strip().splitlines()[-1]))
    assert results[0]["mean"] == results[1]["mean"] and results[0]["steps"] == results[1]["steps"]


# -- output folders that cannot be written ------------------------------------------------------


@pytest.mark.parametrize("target", ["file", "file/sub", "file/sub/deeper"])
@pytest.mark.parametrize("extra", [[], ["-n", "2"], ["-w", "2"]])
def test_output_folder_under_a_regular_file(capsys, tmp_path, target, extra):
    """(A read-only folder does not stop root; a path through a regular file stops everyone.)
    With -w 2 it is refused before mpiexec starts."""
    (tmp_path / "file").write_text("x")
    config = small_config(tmp_path)
    out = tmp_path / target
    assert_refused(cli(capsys, "train", "-f", config, "-d", out, "--max-generations", 1, *extra),
                   out, "output folder")


@pytest.mark.parametrize("blocked", ["small.ini", "evoseed-run.json", "statS1.npy", "checkpointS1.npz"])
def test_output_file_name_taken_by_a_folder(capsys, tmp_path, blocked):
    """A folder where an output file goes: one line naming the file (was an IsADirectoryError
    traceback from os.replace; io/files.py's atomic_output now says it in one line)."""
    config = small_config(tmp_path)
    out = tmp_path / "out"
    (out / blocked).mkdir(parents=True)
    assert_refused(cli(capsys, "train", "-f", config, "-d", out, "-q", "--max-generations", 1), out / blocked,
                   "cannot write")
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")  # no temporary file (the run's lock stays)
                or p.name.startswith(".") and not p.name.startswith(".evoseed-lock")]


@PROPERTY
@given(name=ONE_LINE_TEXT.filter(lambda n: n not in ("", ".", "..") and "/" not in n)
       | st.sampled_from(["a\nb", "two\nlines\n", "cr\rname", "tab\tname", "\u2028sep"]))
def test_odd_path_names_stay_one_line(capsys, tmp_path, name):
    """A path with a line break in its name: the message is still one line (the CLI escapes line
    breaks; before, 'evoseed plot -d $'a\\nb'' printed two lines)."""
    assume("\x00" not in name)  # argv cannot hold NUL
    (tmp_path / "file").write_text("x")
    missing = tmp_path / "missing" / name
    assert_refused(cli(capsys, "plot", "-d", missing))
    assert_refused(cli(capsys, "test", "-f", CONFIG, "-t", missing))
    assert_refused(cli(capsys, "train", "--resume", missing))
    assert_refused(cli(capsys, "train", "-f", small_config(tmp_path), "-d", tmp_path / "file" / name))


def test_plot_and_render_output_under_a_regular_file(capsys, tmp_path, finished_run):
    (tmp_path / "file").write_text("x")
    assert_refused(cli(capsys, "plot", "-d", finished_run, "--out", tmp_path / "file" / "c.png"), "c.png")
    assert_refused(cli(capsys, "render", "-f", CONFIG, "-t", GENOTYPE, "--out", tmp_path / "file" / "x.gif"),
                   "x.gif")
    (tmp_path / "taken.png").mkdir()
    assert_refused(cli(capsys, "plot", "-d", finished_run, "--out", tmp_path / "taken.png"), "taken.png")


# -- --resume -----------------------------------------------------------------------------------


@pytest.mark.parametrize("what", ["empty", "missing", "file"])
def test_resume_of_a_folder_without_a_run(capsys, tmp_path, what):
    folder = tmp_path / "f"
    if what == "empty":
        folder.mkdir()
    elif what == "file":
        folder.write_text("x")
    line = assert_refused(cli(capsys, "train", "--resume", folder), "--resume", folder)
    assert ("evoseed-run.json" if what == "empty" else "no such folder") in line
    assert folder.exists() == (what != "missing")


CORRUPT_CHECKPOINTS = st.one_of(
    st.binary(max_size=500).filter(lambda b: not b.startswith((b"PK", b"\x93NUMPY"))),  # junk
    st.text(max_size=100).map(str.encode).filter(lambda b: not b.startswith(b"PK")),
    st.just(b""),
    st.just("npz without meta"),
    st.binary(min_size=1, max_size=20).map(lambda b: ("meta", b"\xff" + b)),       # meta not UTF-8
    st.text(max_size=20).filter(lambda t: not _is_json(t)).map(lambda t: ("meta", t.encode())),  # not JSON
    st.integers().filter(lambda v: v != 1).map(lambda v: ("meta", json.dumps({"format_version": v}).encode())),
)


def _is_json(text) -> bool:
    try:
        json.loads(text)
        return True
    except ValueError:
        return False


def _write_checkpoint(path: Path, content):
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content == "npz without meta":
        with open(path, "wb") as f:
            np.savez(f, centroid=np.zeros(3))
    else:
        with open(path, "wb") as f:
            np.savez(f, meta_json=np.frombuffer(content[1], dtype=np.uint8))


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(content=CORRUPT_CHECKPOINTS)
def test_resume_of_a_corrupt_checkpoint(capsys, tmp_path, finished_run, content):
    run = copy_run(finished_run, tempfile.mkdtemp(dir=tmp_path))
    _write_checkpoint(run / "checkpointS1.npz", content)
    assert_refused(cli(capsys, "train", "--resume", run, "-q"), run / "checkpointS1.npz")


def _truncated(original: bytes) -> bytes:
    return original[: len(original) // 2]


def _bit_flipped(original: bytes) -> bytes:
    b = bytearray(original)
    b[len(b) // 2] ^= 0xFF
    return bytes(b)


def _npz_replacing(original: bytes, **changes) -> bytes:
    with np.load(io.BytesIO(original)) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _meta(obj) -> np.ndarray:
    return np.frombuffer(json.dumps(obj).encode(), dtype=np.uint8)



@pytest.mark.parametrize("corrupt", [
    _truncated,                                                    # BadZipFile
    _bit_flipped,                                                  # BadZipFile: Bad CRC-32
    lambda o: b"PK\x03\x04" + bytes(100),                          # BadZipFile
    lambda o: (np.save(buf := io.BytesIO(), np.zeros(3)), buf.getvalue())[1],  # TypeError (a .npy, not .npz)
    lambda o: _npz_replacing(o, meta_json=_meta([1, 2])),         # AttributeError: meta not an object
    lambda o: _npz_replacing(o, meta_json=_meta({"format_version": 1})),  # KeyError 'config_ini'
    lambda o: _npz_replacing(o, centroid=None),                    # KeyError 'centroid'
    lambda o: _npz_replacing(o, m=np.zeros(3)),                    # ValueError from Adam mid-run
], ids=["truncated", "bit-flip", "zip-magic-junk", "npy-not-npz", "meta-list", "meta-no-keys", "no-centroid",
        "wrong-shape-moment"])
def test_resume_of_a_damaged_checkpoint(capsys, tmp_path, finished_run, corrupt):
    run = copy_run(finished_run, tmp_path)
    path = run / "checkpointS1.npz"
    path.write_bytes(corrupt(path.read_bytes()))
    assert_refused(cli(capsys, "train", "--resume", run, "-q", "--max-generations", 4), path)



@pytest.mark.parametrize("manifest", ["[1, 2]", "{}", '{"config": 5}'])
def test_resume_with_a_damaged_manifest(capsys, tmp_path, finished_run, manifest):
    run = copy_run(finished_run, tmp_path)
    (run / "evoseed-run.json").write_text(manifest)
    assert_refused(cli(capsys, "train", "--resume", run, "-q"), "evoseed-run.json")


def test_resume_with_an_unreadable_manifest(capsys, tmp_path, finished_run):
    run = copy_run(finished_run, tmp_path)
    (run / "evoseed-run.json").write_text("{not json")
    assert_refused(cli(capsys, "train", "--resume", run), run / "evoseed-run.json")
    # a manifest naming a config copy that is gone: the checkpoint holds the config, and puts it back
    (run / "evoseed-run.json").write_text(json.dumps({"config": "gone.ini", "seed": 1, "replications": 1}))
    code, out, err, _ = cli(capsys, "train", "--resume", run)
    assert code == 0 and "gone.ini was gone; put back from the run's checkpoint" in out, err
    assert (run / "gone.ini").read_text() == load_checkpoint(run / "checkpointS1.npz")[0]["config_ini"]


# A changed key that alters the run, and a value for it (the small config's own in SMALL_INI).
CHANGES = st.sampled_from([("ADAPT", "sampleSize", "4"), ("ADAPT", "stepsize", "0.02"), ("ADAPT", "noiseStdDev", "0.5"),
                           ("ADAPT", "sameenvcond", "0"), ("ADAPT", "wdecay", "1"), ("POLICY", "nhiddens", "4"),
                           ("POLICY", "ntrials", "2"), ("POLICY", "maxsteps", "60"), ("POLICY", "architecture", "0"),
                           ("POLICY", "bias", "0"), ("POLICY", "afunction", "2")])


def _changed_ini(section, key, value) -> str:
    s = base_sections()
    s[section][key] = value
    return ini_text(s)


@settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck))
@given(change=CHANGES, how=st.sampled_from(["-f", "swapped checkpoint"]))
def test_resume_under_an_incompatible_config_names_the_key(capsys, tmp_path, finished_run, change, how):
    """``--resume DIR -f OTHER`` with a key that alters the run, or DIR's checkpoint swapped for one
    a run of another config wrote: refused, naming the key; nothing in DIR changes."""
    section, key, value = change
    work = Path(tempfile.mkdtemp(dir=tmp_path))
    run = copy_run(finished_run, work)
    other = small_config(work, _changed_ini(section, key, value), name="other.ini")
    if how == "-f":
        argv = ["train", "--resume", run, "-f", other, "-q"]
    else:
        assert main(["train", "-f", str(other), "-d", str(work / "other"), "-q", "--max-generations", "1"]) == 0
        shutil.copy(work / "other" / "checkpointS1.npz", run / "checkpointS1.npz")
        argv = ["train", "--resume", run, "-q", "--max-generations", 4]
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.name != "evoseed-run.json"}  # see below
    line = assert_refused(cli(capsys, *argv), "would change the run", other if how == "-f" else run)
    field = (ADAPT_KEYS.get(key) or POLICY_KEYS[key]).name  # sampleSize is field pairs (see below)
    assert f"[{section}] {key}" in line or f"[{section}] {field}" in line, line
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.name != "evoseed-run.json"} == before


@pytest.mark.parametrize("key,value", [("sampleSize", "4"), ("noiseStdDev", "0.5"), ("evalCenter", "0")])
def test_incompatible_key_is_named_as_the_ini_spells_it(capsys, tmp_path, finished_run, key, value):
    run = copy_run(finished_run, tmp_path)
    other = small_config(tmp_path, _changed_ini("ADAPT", key, value), name="other.ini")
    assert_refused(cli(capsys, "train", "--resume", run, "-f", other), f"[ADAPT] {key}")


def test_refused_resume_leaves_the_manifest_alone(capsys, tmp_path, finished_run):
    work = Path(tempfile.mkdtemp(dir=tmp_path))
    run = copy_run(finished_run, work)
    other = small_config(work, _changed_ini("ADAPT", "sampleSize", "4"), name="other.ini")
    assert main(["train", "-f", str(other), "-d", str(work / "other"), "-q", "--max-generations", "1"]) == 0
    shutil.copy(work / "other" / "checkpointS1.npz", run / "checkpointS1.npz")
    manifest = (run / "evoseed-run.json").read_text()
    assert_refused(cli(capsys, "train", "--resume", run, "-q", "--max-generations", 7), "would change the run")
    assert (run / "evoseed-run.json").read_text() == manifest


# -- plot ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("what", ["empty", "missing", "file", "only-other-files", "statS-is-a-folder"])
def test_plot_of_a_folder_without_stat_files(capsys, tmp_path, what):
    folder = tmp_path / "runs"
    if what == "file":
        folder.write_text("x")
    elif what != "missing":
        folder.mkdir()
    if what == "only-other-files":
        (folder / "stats1.npy").write_text("x")
        np.save(folder / "bestgS1.npy", np.zeros(NPARAMS))
    if what == "statS-is-a-folder":
        (folder / "statS1.npy").mkdir()
    line = assert_refused(cli(capsys, "plot", "-d", folder), folder)
    assert ("statS" in line) if what not in ("missing", "file") else ("no such folder" in line)
    assert not (tmp_path / "curves.png").exists()


NOT_A_STAT_FILE = st.one_of(
    st.binary(max_size=500).map(lambda b: ("bytes", b)),
    st.tuples(NPY_HEADERS, st.binary(max_size=64)).map(lambda t: ("bytes", npy_with_header(*t))),
    st.integers(0, 100).filter(lambda n: n % 6).map(lambda n: ("array", np.arange(float(n)))),   # not 6 a generation
    st.just(("array", np.zeros(0))),                                                             # no generations
    st.just(("array", np.zeros((3, 6)))),                                                        # 2-D
    st.just(("array", np.array([1.0] * 6, dtype=object))),
    st.just(("array", np.array(["1"] * 6))),
    st.sampled_from([np.nan, np.inf]).map(lambda v: ("array", np.array([1, 2, v, 0, 0, 0], dtype=float))),
    st.just(("array", np.array([[2.0, 0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0, 0]]).reshape(-1))),     # steps decrease
    st.just(("npz", None)),
    st.just(("truncated", None)),
)


@PROPERTY
@given(case=NOT_A_STAT_FILE, where=st.sampled_from(["-d", "--reference"]))
def test_plot_of_a_corrupt_stat_file(capsys, tmp_path, finished_run, case, where):
    """Random bytes, an .npz or a truncated file named statS1.npy (were BadZipFile/AttributeError
    tracebacks), headers announcing 10^12 values, bad shapes and values; in the folder plotted or
    in the --reference folder."""
    kind, array = case
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    path = folder / "statS1.npy"
    if kind == "bytes":
        path.write_bytes(array)
    elif kind == "array":
        _save(path, array)
    elif kind == "npz":
        with open(path, "wb") as f:
            np.savez(f, stats=np.zeros(12))
    else:
        np.save(path, np.arange(600.0))
        path.write_bytes(path.read_bytes()[:-100])
    argv = ["plot", "-d", folder] if where == "-d" else \
        ["plot", "-d", finished_run, "--reference", folder, "--out", folder / "c.png"]
    assert_refused(cli(capsys, *argv), path)
    assert not (folder / "curves.png").exists() and not (folder / "c.png").exists()


@PROPERTY
@given(suffix=ONE_LINE_TEXT.filter(lambda s: "/" not in s))
def test_plot_with_a_bad_image_suffix(capsys, tmp_path, finished_run, suffix):
    out = tmp_path / f"curves.{suffix}"
    assume(out.suffix.lower() not in (".png", ".pdf", ".svg"))
    assert_refused(cli(capsys, "plot", "-d", finished_run, "--out", out), ".png")
    assert not out.exists()


# -- render -------------------------------------------------------------------------------------


@PROPERTY
@given(name=ONE_LINE_TEXT.filter(lambda n: n.strip(".") and "/" not in n),
       suffix=st.one_of(st.sampled_from(["", ".png", ".GIFF", ".gif.txt", ".avi", ".mp3", ".", ".gif ", " .mp4"]),
                        ONE_LINE_TEXT.map(lambda s: "." + s.replace("/", ""))))
def test_render_with_a_bad_suffix(capsys, tmp_path, name, suffix):
    out = tmp_path / (name + suffix)
    assume(out.suffix.lower() not in (".gif", ".mp4"))
    assert_refused(cli(capsys, "render", "-f", CONFIG, "-t", GENOTYPE, "--out", out), ".gif", ".mp4")
    assert not out.exists()


# -- bench (argument validation only) -----------------------------------------------------------


def test_bench_with_a_missing_config_or_too_many_ranks(capsys, tmp_path):
    assert_refused(cli(capsys, "bench", "train", "-f", tmp_path / "none.ini"), tmp_path / "none.ini", "no such file")
    assert_refused(cli(capsys, "bench", "train", "--ranks", "1,2,100000"), "--ranks", "100000")
    assert_refused(cli(capsys, "bench", "large", "--ranks", "0"), "--ranks")


# -- a diverging policy -------------------------------------------------------------------------

DIVERGING = """[ADAPT]
environment = ErDpole
maxmsteps = 1
sampleSize = 4
stepsize = 1000
noiseStdDev = 1e30
[POLICY]
ntrials = 2
nttrials = 2
maxsteps = 200
nhiddens = 3
bias = 1
architecture = 0
afunction = 3
out_type = 3
"""


def test_diverging_run_completes_with_finite_statistics(capsys, tmp_path):
    """Linear units, perturbations of 1e30 and a step size of 1000: forces of 1e30 and beyond make
    NaN states; the run must go on (those episodes fail) and write finite statistics."""
    config = small_config(tmp_path, DIVERGING, name="diverging.ini")
    code, _, err, _ = cli(capsys, "train", "-f", config, "-d", tmp_path / "out", "-q", "--max-generations", 8)
    assert code == 0 and "Traceback" not in err and "error" not in err, err
    stats = np.load(tmp_path / "out" / "statS1.npy").reshape(-1, 6)
    assert stats.shape == (8, 6) and np.all(np.isfinite(stats))
    assert np.all(np.diff(stats[:, 0]) > 0)  # steps keep counting
    log = np.genfromtxt(tmp_path / "out" / "S1.csv", delimiter=",", names=True)
    assert len(log) == 8 and np.all(np.isfinite(log["nan_fitness"]))


# -- end to end: exit status and stderr of the real command --------------------------------------


def run_evoseed(*args, cwd=None):
    env = dict(os.environ, COLUMNS="10000")
    env.pop("SLURM_NTASKS", None)
    return subprocess.run([sys.executable, "-m", "evoseed", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=120, cwd=cwd)


# The autouse fixture stubs subprocess.Popen/run for the in-process tests: keep the real ones here.
_REAL_RUN, _REAL_POPEN = subprocess.run, subprocess.Popen


@pytest.fixture
def real_subprocess(monkeypatch):
    monkeypatch.setattr(subprocess, "run", _REAL_RUN)
    monkeypatch.setattr(subprocess, "Popen", _REAL_POPEN)


def test_end_to_end_one_line_and_exit_status(real_subprocess, tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.npy").write_bytes(os.urandom(300))
    config = small_config(tmp_path)
    cases = [
        (["test", "-f", CONFIG, "-t", tmp_path / "junk.npy"], "junk.npy"),
        (["train", "-f", config, "-d", tmp_path / "out", "-w", 100000], "-w 100000"),
        (["train", "-f", config, "-d", tmp_path / "file" / "sub", "-w", 2], "output folder"),
        (["train", "--resume", tmp_path / "empty", "-w", 2], "evoseed-run.json"),  # checked by the ranks
        (["plot", "-d", tmp_path / "empty"], "statS"),
        (["render", "-f", CONFIG, "-t", GENOTYPE, "--out", tmp_path / "a.png"], ".gif"),
        (["bench", "train", "--ranks", "0"], "--ranks"),
    ]
    for argv, name in cases:
        proc = run_evoseed(*argv)
        assert proc.returncode == 2, (argv, proc.stderr)
        assert "Traceback" not in proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("evoseed: error: ") and name in lines[0], (argv, proc.stderr)
    assert not (tmp_path / "out").exists()


def test_end_to_end_argparse_usage_error(real_subprocess, tmp_path):
    proc = run_evoseed("train", "-f", small_config(tmp_path), "-w", "-1")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("usage: evoseed train")
    assert lines[1].startswith("evoseed train: error: argument -w/--workers:")
