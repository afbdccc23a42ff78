"""Tests of evoseed.config: evorobotpy's .ini files load unchanged, defaults, one-line errors."""

import dataclasses
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import fields, replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evoseed import config as config_module
from evoseed.config import AdaptConfig, Config, PolicyConfig, load_config, parse_config
from evoseed.errors import ConfigError, EvoseedError

ERDPOLE = Path(__file__).parents[1] / "configs" / "ErDpole.ini"
SRC = "configs/x.ini"
FAST = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

ADAPT_MIN = "[ADAPT]\nenvironment = ErDpole\n"


def ini_name(f: dataclasses.Field) -> str:
    """The key's spelling in an .ini file."""
    return f.metadata["ini"] or f.name


def int_keys() -> list[tuple[str, str]]:
    """(section, ini key) of every integer key."""
    return [(cls.SECTION, ini_name(f)) for cls in (AdaptConfig, PolicyConfig)
            for f in fields(cls) if f.type is int]


def with_key(section: str, key: str, value: str) -> str:
    """A minimal valid config text plus `key = value` in `section`."""
    if section == "ADAPT":
        return f"{ADAPT_MIN}{key} = {value}\n"
    return f"{ADAPT_MIN}[POLICY]\n{key} = {value}\n"


def config_error(text: str, source: str = SRC) -> str:
    """The message of the ConfigError that parsing `text` raises; checks it is one line and
    names the file."""
    with pytest.raises(ConfigError) as info:
        parse_config(text, source)
    return check_message(info.value, source)


def check_message(err: ConfigError, source: str) -> str:
    """`str(err)`, after checking it is one line that starts with the file name."""
    message = str(err)
    assert "\n" not in message and len(message.splitlines()) == 1, message
    assert message.startswith(f"{source}: "), message
    return message


# --------------------------------------------------------------------------------------------
# The bundled evorobotpy config


def test_erdpole_loads_with_evorobotpy_values():
    cfg = load_config(ERDPOLE)
    a, p = cfg.adapt, cfg.policy
    assert (a.maxmsteps, a.environment, a.stepsize, a.noise_std, a.sample_size) == (
        10000, "ErDpole", 0.01, 0.02, 250)
    assert (a.wdecay, a.sameenvcond, a.saveeach) == (0, 1, 1)
    assert (p.ntrials, p.nttrials, p.maxsteps, p.nhiddens, p.nlayers, p.bias) == (
        10, 500, 1000, 10, 1, 1)
    assert (p.out_type, p.architecture, p.afunction, p.winit) == (2, 3, 3, 0)
    assert (p.action_noise, p.normalize, p.clip) == (0, 0, 0)
    assert isinstance(a.maxmsteps, float) and isinstance(a.sample_size, int)
    assert a.maxsteps_total == 10_000_000_000
    assert cfg.path == str(ERDPOLE)


def test_erdpole_unset_keys_take_defaults():
    a = load_config(str(ERDPOLE)).adapt
    assert (a.evalcenter, a.saveeachg, a.fromgeneration, a.nrobots, a.heterogeneous) == (
        1, 0, 0, 1, 0)
    assert a.algo == "Salimans"


# --------------------------------------------------------------------------------------------
# Defaults, case, types


def test_defaults_for_absent_keys():
    cfg = parse_config(ADAPT_MIN)
    assert cfg.adapt == AdaptConfig(environment="ErDpole")
    assert cfg.policy == PolicyConfig()
    a, p = cfg.adapt, cfg.policy
    assert (a.maxmsteps, a.stepsize, a.noise_std, a.sample_size, a.wdecay, a.sameenvcond) == (
        1.0, 0.01, 0.02, 20, 0, 0)
    assert (a.evalcenter, a.saveeach, a.saveeachg, a.fromgeneration) == (1, 60, 0, 0)
    assert (a.nrobots, a.heterogeneous, a.algo) == (1, 0, "Salimans")
    assert (a.checkpointeach, a.noise_mode, a.checksumeach) == (10, "auto", 10)
    assert (p.ntrials, p.nttrials, p.maxsteps, p.nhiddens, p.nhiddens2, p.nlayers) == (
        1, 0, 1000, 50, 0, 1)
    assert (p.bias, p.out_type, p.nbins, p.afunction, p.architecture, p.winit) == (
        0, 2, 1, 2, 0, 0)
    assert (p.action_noise, p.action_noise_range, p.normalize, p.clip, p.wrange) == (
        0, 0.01, 0, 0, 1.0)
    assert a.maxsteps_total == 1_000_000
    assert cfg.path == "<string>"


@pytest.mark.parametrize("spelling", ["noiseStdDev", "NOISESTDDEV", "noisestddev", "NoiseStdDev"])
def test_keys_are_case_insensitive(spelling):
    cfg = parse_config(f"{ADAPT_MIN}{spelling} = 0.5\nSAMPLESIZE = 7\n[POLICY]\nNHiddens = 3\n")
    assert cfg.adapt.noise_std == 0.5
    assert cfg.adapt.sample_size == 7
    assert cfg.policy.nhiddens == 3


def test_colon_delimiter_comments_and_crlf():
    text = "; comment\r\n[ADAPT]\r\n# another\r\nenvironment: ErDpole\r\nsampleSize : 5\r\n"
    cfg = parse_config(text)
    assert (cfg.adapt.environment, cfg.adapt.sample_size) == ("ErDpole", 5)


def test_missing_policy_section_means_all_defaults():
    assert parse_config(ADAPT_MIN).policy == PolicyConfig()


@pytest.mark.parametrize("text, value", [("10", 10), (" 10 ", 10), ("+3", 3), ("007", 7)])
def test_integer_spellings_accepted(text, value):
    assert parse_config(with_key("POLICY", "nhiddens", text)).policy.nhiddens == value


@pytest.mark.parametrize("text", ["10.5", "1e3", "", "nan", "ten", "1_000", "0x10", "10 10",
                                  "10 ; comment"])
def test_integer_spellings_rejected(text):
    message = config_error(with_key("POLICY", "nhiddens", text))
    assert f"[POLICY] nhiddens = {text.strip()!r}: expected an integer >= 0" in message


@pytest.mark.parametrize("text, value", [("0.01", 0.01), ("1e-2", 0.01), (".5", 0.5),
                                         ("2", 2.0), ("+1.5E+1", 15.0)])
def test_float_spellings_accepted(text, value):
    assert parse_config(with_key("ADAPT", "stepsize", text)).adapt.stepsize == value


@pytest.mark.parametrize("text", ["", "abc", "nan", "inf", "-inf", "1e999", "0.01.2", "1,5"])
def test_float_spellings_rejected(text):
    message = config_error(with_key("ADAPT", "stepsize", text))
    assert f"[ADAPT] stepsize = {text!r}: expected a number > 0" in message


@pytest.mark.parametrize("section, key, value", [
    ("ADAPT", "evalCenter", "0"), ("ADAPT", "fromgeneration", "3")])
def test_keys_implemented_only_at_evorobotpys_default_are_refused_elsewhere(section, key, value):
    """A key evorobotpy reads is never accepted and ignored: off its default it is refused by name."""
    message = config_error(with_key(section, key, value))
    assert f"[{section}] {key} = {value!r}: not supported by evoseed (supported: " in message
    assert "not supported" not in config_error(with_key("ADAPT", "evalCenter", "2"))  # not evorobotpy's either
    assert "[ADAPT] evalCenter = '2': expected 1" in config_error(with_key("ADAPT", "evalCenter", "2"))


@pytest.mark.parametrize("key", ["wdecay", "sameenvcond"])
@pytest.mark.parametrize("value", ["2", "-1", "true", "yes"])
def test_flags_accept_only_0_or_1(key, value):
    assert f"{key} = {value!r}: expected 0 or 1" in config_error(with_key("ADAPT", key, value))
    for good in ("0", "1"):
        assert parse_config(with_key("ADAPT", key, good))


def test_maxmsteps_may_be_fractional():
    cfg = parse_config(with_key("ADAPT", "maxmsteps", "0.0025"))
    assert cfg.adapt.maxmsteps == 0.0025
    assert cfg.adapt.maxsteps_total == 2500


def test_maxmsteps_must_make_at_least_one_step():
    assert "[ADAPT] maxmsteps = '1e-9'" in config_error(with_key("ADAPT", "maxmsteps", "1e-9"))
    assert parse_config(with_key("ADAPT", "maxmsteps", "1e-6")).adapt.maxsteps_total == 1


# --------------------------------------------------------------------------------------------
# Supported and unsupported values


@pytest.mark.parametrize("algo", ["pepg", "coevo2", "coevo2r"])
def test_other_evorobotpy_algorithms_not_supported(algo):
    assert config_error(with_key("ADAPT", "algo", algo)) == (
        f"{SRC}: [ADAPT] algo = {algo!r}: not supported by evoseed (supported: Salimans (OpenAI-ES), SSS, CMAES, "
        f"xNES, sNES)")


def test_unknown_algorithm_is_just_wrong():
    message = config_error(with_key("ADAPT", "algo", "salimans"))
    assert "[ADAPT] algo = 'salimans': expected one of Salimans (OpenAI-ES), SSS, CMAES, xNES, sNES" in message


@pytest.mark.parametrize("section, key, value", [
    ("ADAPT", "nrobots", "2"), ("ADAPT", "heterogeneous", "1"),
])
def test_evorobotpy_features_evoseed_lacks_are_not_supported(section, key, value):
    message = config_error(with_key(section, key, value))
    assert f"[{section}] {key} = {value!r}: not supported by evoseed (supported: " in message


def test_nlayers_of_a_feed_forward_network_with_hidden_units_is_refused_with_the_reason():
    """evorobotpy's lib/evonet.cpp builds no connection block then (docs/networks.md section 14)."""
    message = config_error(with_key("POLICY", "nlayers", "2"))  # architecture 0 and nhiddens 50: the defaults
    assert message == (f"{SRC}: [POLICY] nlayers = 2: not supported by evoseed with architecture = 0 and "
                       f"nhiddens = 50 (evorobotpy's lib/evonet.cpp initNetArchitecture builds no connection block "
                       f"for a feed-forward network with nlayers > 1, so its outputs stay 0; supported: 1; evorobotpy2's [EXP] "
                       f"files have them)")
    for text in ("nlayers = 0", "nlayers = -1"):
        assert "expected an integer >= 1" in config_error(f"{ADAPT_MIN}[POLICY]\n{text}\n")


@pytest.mark.parametrize("policy, hidden_units", [("architecture = 1\nnhiddens = 4\nnlayers = 3", 12),
                                                  ("architecture = 2\nnhiddens = 4\nnlayers = 2", 8),
                                                  ("architecture = 3\nnhiddens = 5\nnlayers = 2", 10),
                                                  ("architecture = 0\nnhiddens = 0\nnlayers = 4", 0),
                                                  ("architecture = 0\nnhiddens = 7", 7)])
def test_nlayers_elsewhere_multiplies_the_hidden_units(policy, hidden_units):
    assert parse_config(f"{ADAPT_MIN}[POLICY]\n{policy}\n").policy.hidden_units == hidden_units


@pytest.mark.parametrize("value", ["0", "21", "-3", "1000"])
def test_nbins_outside_1_to_20_is_refused(value):
    message = config_error(with_key("POLICY", "nbins", value))
    assert f"[POLICY] nbins = {value!r}: expected an integer from 1 to 20 (evorobotpy's lib/evonet.cpp turns " \
           f"any other value into 1, no bins)" in message


def test_saveeachg_followed_by_fromgeneration_is_refused():
    """evorobotpy's es.py reads fromgeneration into saveeachg: after it, it would turn saveeachg off."""
    message = config_error(f"{ADAPT_MIN}saveeachg = 5\nfromgeneration = 0\n")
    assert message == (f"{SRC}: [ADAPT] saveeachg = 5: not supported by evoseed when fromgeneration follows it "
                       f"(evorobotpy's bin/es.py reads fromgeneration into saveeachg, which makes it 0); put "
                       f"fromgeneration first or leave it out")
    assert parse_config(f"{ADAPT_MIN}fromgeneration = 0\nsaveeachg = 5\n").adapt.saveeachg == 5
    assert parse_config(f"{ADAPT_MIN}saveeachg = 0\nfromgeneration = 0\n").adapt.saveeachg == 0
    text = parse_config(f"{ADAPT_MIN}saveeachg = 5\n").to_ini()  # its copy: evorobotpy reads saveeachg = 5 too
    assert text.index("fromgeneration = 0") < text.index("saveeachg = 5")
    assert parse_config(text).adapt.saveeachg == 5


@pytest.mark.parametrize("section, key, value", [
    ("POLICY", "out_type", "0"), ("POLICY", "afunction", "5"), ("POLICY", "architecture", "7"),
    ("ADAPT", "nrobots", "0"), ("ADAPT", "noise_mode", "fast"),
])
def test_values_nobody_knows_are_rejected(section, key, value):
    message = config_error(with_key(section, key, value))
    assert f"[{section}] {key} = {value!r}: expected " in message


@pytest.mark.parametrize("section, key, value, field_name, parsed", [
    ("POLICY", "out_type", "1", "out_type", 1), ("POLICY", "out_type", "3", "out_type", 3),
    ("POLICY", "out_type", "4", "out_type", 4), ("POLICY", "architecture", "2", "architecture", 2),
    ("POLICY", "nbins", "3", "nbins", 3), ("POLICY", "nbins", "20", "nbins", 20),
    ("POLICY", "nhiddens2", "5", "nhiddens2", 5), ("ADAPT", "saveeachg", "5", "saveeachg", 5),
    ("POLICY", "architecture", "1", "architecture", 1),
    ("POLICY", "architecture", "0", "architecture", 0),
    ("POLICY", "afunction", "1", "afunction", 1), ("POLICY", "nhiddens", "0", "nhiddens", 0),
    ("POLICY", "action_noise_range", "0.05", "action_noise_range", 0.05),
    ("POLICY", "wrange", "0.5", "wrange", 0.5), ("POLICY", "clip", "1", "clip", 1),
    ("POLICY", "winit", "1", "winit", 1), ("POLICY", "winit", "2", "winit", 2),
    ("POLICY", "action_noise", "1", "action_noise", 1), ("POLICY", "action_noise", "2", "action_noise", 2),
    ("POLICY", "normalize", "1", "normalize", 1),
    ("ADAPT", "noise_mode", "shared", "noise_mode", "shared"),
    ("ADAPT", "noise_mode", "reduce", "noise_mode", "reduce"),
    ("ADAPT", "checkpointeach", "1", "checkpointeach", 1),
    ("ADAPT", "checksumeach", "3", "checksumeach", 3),
])
def test_supported_values_load(section, key, value, field_name, parsed):
    cfg = parse_config(with_key(section, key, value))
    part = cfg.adapt if section == "ADAPT" else cfg.policy
    assert getattr(part, field_name) == parsed


@pytest.mark.parametrize("architecture", ["1", "3"])
def test_recurrent_and_lstm_need_hidden_units(architecture):
    text = f"{ADAPT_MIN}[POLICY]\narchitecture = {architecture}\nnhiddens = 0\n"
    message = config_error(text)
    assert "[POLICY] nhiddens = 0" in message and "architecture" in message
    assert parse_config(text.replace("nhiddens = 0", "nhiddens = 1")).policy.nhiddens == 1


def test_feed_forward_may_have_no_hidden_units():
    assert parse_config(with_key("POLICY", "nhiddens", "0")).policy.nhiddens == 0


@pytest.mark.parametrize("value", ["", "   "])
def test_empty_environment_rejected(value):
    assert "[ADAPT] environment = ''" in config_error(f"[ADAPT]\nenvironment = {value}\n")


# --------------------------------------------------------------------------------------------
# Structural errors


def test_unknown_key_suggests_the_closest():
    message = config_error(with_key("POLICY", "nhidden", "10"))
    assert message.startswith(f"{SRC}: unknown key [POLICY] nhidden: did you mean nhiddens?")
    assert "(known keys: ntrials, nttrials, " in message


def test_unknown_key_without_close_match():
    message = config_error(with_key("ADAPT", "zzzzqqq", "1"))
    assert message.startswith(f"{SRC}: unknown key [ADAPT] zzzzqqq (known keys: environment, ")
    assert "did you mean" not in message


def test_key_in_the_wrong_section():
    message = config_error(with_key("ADAPT", "ntrials", "3"))
    assert "unknown key [ADAPT] ntrials: it belongs in [POLICY]" in message


def test_unknown_section():
    assert config_error(f"{ADAPT_MIN}[EVAL]\nx = 1\n") == (
        f"{SRC}: unknown section [EVAL] (expected [ADAPT] and [POLICY])")


@pytest.mark.parametrize("header", ["[adapt]", "[Policy]", "[DEFAULT]", "[ALGO]"])
def test_other_sections_are_unknown(header):
    message = config_error(f"{ADAPT_MIN}{header}\n")
    assert f"unknown section {header}" in message


def test_a_file_mixing_the_dialects_is_refused():
    """[EXP] is evorobotpy2's first section, [ADAPT] evorobotpy's: not both in one file."""
    assert config_error(f"{ADAPT_MIN}[EXP]\n") == (
        f"{SRC}: both [ADAPT] (evorobotpy's files) and [EXP] (evorobotpy2's): a file is written in one dialect "
        f"(docs/config_keys.md)")


def test_a_task_section_is_read_as_evorobotpy_reads_it():
    """evorobotpy's es.py and policy.py never read [TASK]; some of its configs carry one (empty or not)."""
    assert parse_config(f"{ADAPT_MIN}[TASK]\n") == parse_config(ADAPT_MIN)
    assert parse_config(f"{ADAPT_MIN}[TASK]\nwhatever = 3\n") == parse_config(ADAPT_MIN)


def test_misspelt_section_name_hint():
    assert "did you mean [POLICY]? section names are case-sensitive" in config_error(
        f"{ADAPT_MIN}[policy]\n")


@pytest.mark.parametrize("text, words", [
    ("", "missing section [ADAPT]"),
    ("[POLICY]\nntrials = 2\n", "missing section [ADAPT]"),
    ("[ADAPT]\nstepsize = 0.1\n", "missing key [ADAPT] environment"),
    ("nhiddens = 10\n[ADAPT]\n", "line 1: 'nhiddens = 10' comes before any section header"),
    (f"{ADAPT_MIN}stepsize = 1\nSTEPSIZE = 2\n", "line 4: duplicate key [ADAPT] stepsize"),
    (f"{ADAPT_MIN}[POLICY]\n[POLICY]\n", "line 4: duplicate section [POLICY]"),
    (f"{ADAPT_MIN}just some words\n", "line 3: 'just some words' is not 'key = value'"),
    (f"{ADAPT_MIN}= 5\n", "line 3: '= 5' is not 'key = value'"),
])
def test_structural_errors(text, words):
    assert words in config_error(text)


def test_errors_are_evoseed_errors():
    with pytest.raises(EvoseedError) as info:
        parse_config("")
    assert info.value.exit_code == 2


def test_missing_file():
    with pytest.raises(ConfigError) as info:
        load_config("configs/missing.ini")
    assert str(info.value) == "configs/missing.ini: no such file"


def test_directory(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_config(tmp_path)
    assert "is a directory" in check_message(info.value, str(tmp_path))


def test_unreadable_file(tmp_path, monkeypatch):
    path = tmp_path / "x.ini"
    path.write_text(ADAPT_MIN)

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(config_module, "open", refuse, raising=False)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert "permission denied" in check_message(info.value, str(path))


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root reads files whatever their mode")
def test_unreadable_file_for_real(tmp_path):
    path = tmp_path / "x.ini"
    path.write_text(ADAPT_MIN)
    path.chmod(0)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert "permission denied" in check_message(info.value, str(path))


def test_file_not_valid_ini(tmp_path):
    path = tmp_path / "x.ini"
    path.write_bytes(b"\x00\xff\xfe garbage\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert "invalid ini syntax" in check_message(info.value, str(path))


def test_file_with_bom_and_latin1_comment(tmp_path):
    path = tmp_path / "bom.ini"
    path.write_bytes(b"\xef\xbb\xbf" + ADAPT_MIN.encode())
    assert load_config(path).adapt.environment == "ErDpole"
    path.write_bytes(b"; perch\xe8\n" + ADAPT_MIN.encode())  # Latin-1, not UTF-8
    assert load_config(path).adapt.environment == "ErDpole"


def test_message_stays_one_line_with_odd_file_names():
    message = str(pytest.raises(ConfigError, parse_config, "", "a\nb.ini").value)
    assert len(message.splitlines()) == 1 and "a\\nb.ini" in message


def test_multiline_value_is_rejected_on_one_line():
    message = config_error(f"{ADAPT_MIN}[POLICY]\nnhiddens = 10\n  20\n")
    assert "[POLICY] nhiddens = '10\\n20'" in message


# --------------------------------------------------------------------------------------------
# Dataclasses: replace, validation, to_ini


def test_replace_keeps_validating():
    cfg = load_config(ERDPOLE)
    small = replace(cfg, adapt=replace(cfg.adapt, maxmsteps=0.01))
    assert small.adapt.maxsteps_total == 10_000 and small.policy == cfg.policy
    with pytest.raises(ConfigError, match=r"\[ADAPT\] sampleSize = 0"):
        replace(cfg.adapt, sample_size=0)
    with pytest.raises(ConfigError, match=r"\[POLICY\] nhiddens = 0"):
        replace(cfg.policy, nhiddens=0)  # LSTM
    with pytest.raises(ConfigError, match=r"\[ADAPT\] algo = 'pepg': not supported"):
        replace(cfg.adapt, algo="pepg")
    with pytest.raises(ConfigError, match="expected an integer >= 1"):
        replace(cfg.adapt, sample_size=2.5)


def test_numbers_are_coerced_to_the_field_type():
    a = AdaptConfig(environment="ErDpole", maxmsteps=2)
    assert isinstance(a.maxmsteps, float) and a.maxmsteps == 2.0
    assert a == parse_config(f"{ADAPT_MIN}maxmsteps = 2\n").adapt


def test_configs_are_frozen_and_hashable():
    cfg = load_config(ERDPOLE)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.adapt.sample_size = 3  # type: ignore[misc]
    assert hash(cfg) == hash(load_config(ERDPOLE))


def test_to_ini_round_trip_erdpole(tmp_path):
    cfg = load_config(ERDPOLE)
    text = cfg.to_ini()
    assert "noiseStdDev = 0.02" in text and "sampleSize = 250" in text
    assert "maxmsteps = 10000\n" in text  # evorobotpy reads it with getint
    copy = tmp_path / "copy.ini"
    copy.write_text(text)
    assert replace(load_config(copy), path=cfg.path) == cfg
    assert replace(parse_config(text), path=cfg.path) == cfg


def test_to_ini_leaves_out_default_evoseed_keys():
    cfg = parse_config(ADAPT_MIN)
    assert "checkpointeach" not in cfg.to_ini() and "noise_mode" not in cfg.to_ini()
    changed = replace(cfg, adapt=replace(cfg.adapt, checkpointeach=3, noise_mode="reduce"))
    text = changed.to_ini()
    assert "checkpointeach = 3" in text and "noise_mode = reduce" in text
    assert parse_config(text) == changed


positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)
field_values = {
    "environment": st.text(st.characters(codec="utf-8", exclude_categories=["Cs", "Cc", "Zl",
                                                                           "Zp"]),
                           min_size=1, max_size=20).map(str.strip).filter(bool),
    "maxmsteps": positive, "stepsize": positive, "noise_std": positive,
    "pairs": st.integers(1, 10**6), "wdecay": st.sampled_from([0, 1]),
    "sameenvcond": st.sampled_from([0, 1]), "evalcenter": st.just(1),
    "saveeach": st.integers(0, 10**4), "checkpointeach": st.integers(1, 100),
    "noise_mode": st.sampled_from(["auto", "shared", "reduce"]),
    "ntrials": st.integers(1, 100), "maxsteps": st.integers(1, 10**5),
    "nhiddens": st.integers(1, 200), "out_type": st.sampled_from([1, 2, 3, 4]),
    "architecture": st.sampled_from([0, 1, 2, 3]), "afunction": st.sampled_from([1, 2, 3, 4]),
    "nbins": st.integers(1, 20), "nhiddens2": st.integers(0, 100), "saveeachg": st.integers(0, 100),
    "action_noise_range": st.floats(0, 10), "wrange": positive, "normalize": st.sampled_from([0, 1]),
    "action_noise": st.sampled_from([0, 1, 2]),
    "bias": st.sampled_from([0, 1]), "clip": st.sampled_from([0, 1]),
}


def section_strategy(cls):
    """Valid instances of `cls` with random values for the keys in `field_values`."""
    chosen = {f.name: field_values[f.name] for f in fields(cls) if f.name in field_values}
    return st.fixed_dictionaries(chosen).map(lambda kw: cls(**kw))


@FAST
@given(section_strategy(AdaptConfig), section_strategy(PolicyConfig))
def test_to_ini_round_trip_property(adapt, policy):
    cfg = Config(adapt=adapt, policy=policy, path="somewhere/x.ini")
    assert replace(parse_config(cfg.to_ini()), path=cfg.path) == cfg


# --------------------------------------------------------------------------------------------
# Property tests: never any exception but ConfigError


def parse_or_error(text: str, source: str = SRC) -> Config | None:
    """The Config for `text`, or None after checking the ConfigError is one proper line."""
    try:
        return parse_config(text, source)
    except ConfigError as err:
        check_message(err, source)
        return None


known_keys = [ini_name(f) for cls in (AdaptConfig, PolicyConfig) for f in fields(cls)]
ini_line = st.one_of(
    st.sampled_from(["[ADAPT]", "[POLICY]", "[adapt]", "[DEFAULT]", "", "; c", "# c",
                     "environment = ErDpole", "  indented", "[", "]", "="]),
    st.builds(lambda k, sep, v: f"{k}{sep}{v}",
              st.sampled_from(known_keys).map(lambda k: k.upper() if len(k) % 2 else k)
              | st.text(max_size=8),
              st.sampled_from([" = ", "=", ": ", " "]),
              st.integers(-3, 1000).map(str) | st.text(max_size=8)),
    st.text(max_size=30),
)


@FAST
@given(st.text())
def test_any_text_gives_config_or_config_error(text):
    parse_or_error(text)


@FAST
@given(st.lists(ini_line, max_size=25), st.sampled_from(["\n", "\r\n", "\r"]))
def test_ini_like_text_gives_config_or_config_error(lines, newline):
    cfg = parse_or_error(newline.join(lines))
    if cfg is not None:
        assert replace(parse_config(cfg.to_ini()), path=SRC) == cfg


@FAST
@given(st.binary(max_size=200))
def test_any_file_gives_config_or_config_error(data):
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "x.ini")
        with open(path, "wb") as file:
            file.write(data)
        try:
            load_config(path)
        except ConfigError as err:
            check_message(err, path)


@FAST
@given(st.sampled_from(int_keys()), st.text(st.characters(exclude_characters="\n\r")))
def test_integer_keys_accept_exactly_integers(section_key, value):
    section, key = section_key
    cfg = parse_or_error(with_key(section, key, value))
    if cfg is not None:
        assert re.fullmatch(r"[+-]?[0-9]+", value.strip()), value
        part = cfg.adapt if section == "ADAPT" else cfg.policy
        name = next(f.name for f in fields(type(part)) if ini_name(f) == key)
        assert getattr(part, name) == int(value.strip())


@FAST
@given(st.sampled_from(int_keys()), st.text())
def test_integer_keys_with_line_breaks_never_crash(section_key, value):
    parse_or_error(with_key(*section_key, value))


@FAST
@given(st.sampled_from(int_keys()), st.integers(-10**6, 10**6))
def test_integer_keys_parse_the_int_they_spell(section_key, number):
    section, key = section_key
    cfg = parse_or_error(with_key(section, key, str(number)))
    if cfg is not None:
        part = cfg.adapt if section == "ADAPT" else cfg.policy
        name = next(f.name for f in fields(type(part)) if ini_name(f) == key)
        assert getattr(part, name) == number


SIZES = [("ADAPT", "sampleSize"), ("POLICY", "ntrials"), ("POLICY", "maxsteps")]


@FAST
@given(st.sampled_from(SIZES), st.integers(max_value=0))
def test_non_positive_sizes_rejected(section_key, number):
    section, key = section_key
    message = config_error(with_key(section, key, str(number)))
    assert f"[{section}] {key} = '{number}': expected an integer >= 1" in message


@FAST
@given(st.floats(max_value=0, allow_nan=False, allow_infinity=False))
def test_non_positive_maxmsteps_rejected(number):
    message = config_error(with_key("ADAPT", "maxmsteps", repr(number)))
    assert f"[ADAPT] maxmsteps = {repr(number)!r}: expected a number > 0" in message


# --------------------------------------------------------------------------------------------


def test_config_module_imports_no_numpy():
    code = "import sys, evoseed.config; assert 'numpy' not in sys.modules"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
