"""Random command lines, configs and genotypes against a folder of earlier results (issue 25): every
one ends with exit status 0 or 2, never a traceback, and changes no file of that folder.

The argument lists are drawn from the words evoseed's commands take (options, values good and bad,
paths to configs, genotypes, folders) and from random text; each example runs ``evoseed.cli.main``
in this process. A fresh ``train`` is bounded by a generation cap appended to its words, and a resume
of the earlier (finished) run by budgets at most its own, so that no drawn example may continue it:
whatever the words, the earlier folder's files stay byte for byte as they were.
"""

import hashlib

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from test_cli_inputs import GENOTYPE, LINE_BREAKS, SMALL_INI, _wide_terminal_and_no_launch, cli  # noqa: F401

FUZZ = settings(max_examples=100, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

KEYS = ["environment", "maxmsteps", "sampleSize", "sameenvcond", "ntrials", "nttrials", "maxsteps", "nhiddens",
        "bias", "architecture", "afunction", "stepsize", "noiseStdDev", "normalize", "algo", "saveeachg"]
TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters=LINE_BREAKS + "\x00"), max_size=12)
NUMBER = st.one_of(st.integers(-10**12, 10**12).map(str), st.floats(allow_nan=True).map(str),
                   st.sampled_from(["0", "1", "2", "-1", "1e300", "nan", "inf", "", "0x10", "1_000", "100000000000"]))


def small_enough(config) -> bool:
    """Whether a drawn config is refused or its generation is small: no example may run for minutes."""
    from evoseed.config import load_config
    from evoseed.errors import EvoseedError

    try:
        c = load_config(config)
    except EvoseedError:
        return True
    episodes = c.adapt.sample_size * c.policy.ntrials
    if episodes >= 10**11:  # far beyond any machine's memory: refused at once
        return True
    return episodes <= 10**4 and c.policy.nttrials <= 100 and c.policy.maxsteps <= 10**4


def folder_state(path):
    """Every file's digest (the lock files aside: they name their last holder, evoseed.io.lock)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(path.iterdir())
            if p.is_file() and not p.name.startswith(".evoseed-lock")}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory):
    """A finished run (its budget spent) and its config: the results no command may touch."""
    from evoseed.cli import main

    root = tmp_path_factory.mktemp("fuzz")
    config = root / "small.ini"
    config.write_text(SMALL_INI)
    assert main(["train", "-f", str(config), "-d", str(root / "earlier"), "-q"]) == 0
    return root, config, root / "earlier"


@st.composite
def config_text(draw):
    """The small config with one to three keys set to drawn values, dropped or added, or random text."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.text(max_size=200))
    lines = SMALL_INI.splitlines()
    if draw(st.integers(0, 4)) == 0:  # sizes no machine holds (a run's arrays: numpy's MemoryError before)
        key = draw(st.sampled_from(["sampleSize", "ntrials"]))
        lines = [f"{key} = {draw(st.integers(10**11, 10**15))}" if line.startswith(f"{key} =") else line
                 for line in lines]
    for _ in range(draw(st.integers(0, 3))):
        key, what = draw(st.sampled_from(KEYS)), draw(st.sampled_from(["set", "drop", "text"]))
        lines = [line for line in lines if not line.startswith(f"{key} =")]
        if what != "drop":
            value = draw(NUMBER) if what == "set" else draw(TEXT)
            section = lines.index("[POLICY]") if key in ("ntrials", "nttrials", "maxsteps", "nhiddens", "bias",
                                                           "architecture", "afunction", "normalize") else 1
            lines.insert(section + 1 if section > 1 else 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"


@st.composite
def genotype_bytes(draw):
    kind = draw(st.sampled_from(["bytes", "short", "long", "nan", "ints", "good"]))
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    n = {"short": 5, "long": 10**4, "nan": 0, "ints": 0, "good": 0}[kind]
    import io

    size = n or len(np.load(GENOTYPE))
    array = np.zeros(size) if kind != "ints" else np.arange(size)
    if kind == "nan":
        array[0] = np.nan
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def words(root, config, earlier, genotype):
    """An option and its value (good or bad, paths of every kind), now and then a flag or a stray word."""
    value = st.one_of(NUMBER, TEXT, st.sampled_from([
        str(config), str(earlier), str(genotype), str(earlier / "statS1.npy"), str(earlier / "bestgS1.npy"),
        str(root / "missing.ini"), str(root), str(root / "out.png")]))
    option = st.sampled_from(["-s", "--maxmsteps", "--max-generations", "--episodes", "--seed", "--out",
                              "--reference", "-t", "-f", "-d"])
    flag = st.sampled_from(["-q", "--json", "--log-x", "--reference", "--"])
    pair = st.tuples(option, value)
    return st.one_of(pair, pair, pair, st.tuples(flag), st.tuples(value)).map(list)


@FUZZ
@given(data=st.data())
def test_random_commands_end_in_0_or_2_without_a_traceback_and_keep_earlier_results(capsys, earlier, data):
    root, good_config, folder = earlier
    before = folder_state(folder)
    config = root / "drawn.ini"
    config.write_text(data.draw(config_text(), "config"))
    assume(small_enough(config))
    genotype = root / "drawn.npy"
    genotype.write_bytes(data.draw(genotype_bytes(), "genotype"))
    command = data.draw(st.sampled_from(["train", "test", "plot", "resume"]), "command")
    chosen = data.draw(st.sampled_from([config, good_config]), "config file")
    fresh = root / f"fresh{data.draw(st.integers(0, 10**9))}"
    maybe = lambda *words: list(words) if data.draw(st.integers(0, 4)) < 4 else []  # noqa: E731 - most of the time
    extra = sum(data.draw(st.lists(words(root, chosen, folder, genotype), max_size=3), "words"), [])
    if command == "resume":  # budgets at most the finished run's: nothing to continue
        budgets = ("--maxmsteps", "--max-generations", "-w")
        argv = ["train", "--resume", str(folder), *[w for w in extra if w not in budgets]]
    elif command == "train":  # one generation of at most one seed; into the earlier folder, its seed
        target = data.draw(st.sampled_from([fresh, folder]))
        argv = ["train", *maybe("-f", str(chosen)), "-d", str(target), *[w for w in extra if w not in ("-w", "-n")],
                "--max-generations", "1", "--maxmsteps", "0.001", *(["-s", "1"] if target == folder else [])]
    elif command == "test":
        argv = ["test", *maybe("-f", str(chosen)), *maybe("-t", str(genotype)),
                *[w for w in extra if w != "--episodes"]]
    else:
        argv = ["plot", "-d", str(data.draw(st.sampled_from([folder, root, fresh]))), *extra,
                "--out", str(root / "curves.png")]
    code, _, err, usage = cli(capsys, *argv)
    assert code in (0, 2), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == 2 and not usage:
        assert len(err.splitlines()) == 1 and err.startswith("evoseed: error: "), (argv, err)
    assert folder_state(folder) == before, argv
