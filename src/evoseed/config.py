"""Read the experiment .ini files of evorobotpy and evorobotpy2 into frozen, validated dataclasses.

Two dialects, one key table (docs/config_keys.md):

- **evorobotpy** (snolfi/evorobotpy, bin/es.py and bin/policy.py): ``[ADAPT]`` (the strategy and the run)
  and ``[POLICY]`` (the network and its evaluation);
- **evorobotpy2** (snolfi/evorobotpy2, bin/es.py, bin/openaies.py, bin/sss.py, bin/policy.py): ``[EXP]``
  (environment, algo), ``[ALGO]`` (the strategy's keys: which ones depends on ``algo``) and ``[POLICY]``
  (which also holds nrobots and heterogeneous, and spells ntrials/nttrials ``episodes``/``pepisodes``).

A file with ``[EXP]`` is evorobotpy2's, one with ``[ADAPT]`` evorobotpy's. Both read Python's configparser,
so keys are case-insensitive, and both stop on unknown keys. evoseed reads either unchanged, with the
defaults of the dialect the file is written in, and rejects what it does not implement. Every problem is a
`ConfigError` of one line naming the file, the section, the key, the bad value and what is allowed.

Each key is declared once, as one line in `AdaptConfig` or `PolicyConfig`: its field name, type and
evorobotpy's default, its spelling in each dialect when that differs from the field name, evorobotpy2's
default when that differs, and the `_Rule` of allowed values. Parsing, validation (also on
`dataclasses.replace`), error messages and `Config.to_ini` all read those lines. A few keys carry what
differs in the dialects' generation (evalCenter, symseed, normfrom: docs/evorobotpy2.md).
"""

import configparser
import dataclasses
import difflib
import math
import numbers
import operator
import os
import re
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar, Collection

from .errors import ConfigError, EvoseedError
from .policies.codes import ARCH_FEED_FORWARD, ARCHITECTURE_NAMES, MAX_BINS, OUTPUT_NAMES, WINIT_NAMES

__all__ = ["AdaptConfig", "PolicyConfig", "Config", "load_config", "parse_config"]

# Characters that str.splitlines() breaks on: escaped in messages so that each stays one line.
_LINE_BREAKS = frozenset("\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029")


def _oneline(text: str) -> str:
    """`text` with its line breaks escaped (a file name or key may hold one)."""
    if not _LINE_BREAKS.intersection(text):
        return text
    return "".join(c.encode("unicode_escape").decode("ascii") if c in _LINE_BREAKS else c
                   for c in text)


def _clip(text: str, width: int = 60) -> str:
    """`text` cut to about `width` characters, so that a junk line does not flood a message."""
    return text if len(text) <= width else text[:width] + "..."


def _fail(message: str) -> ConfigError:
    """A ConfigError whose message is guaranteed to be one line."""
    return ConfigError(_oneline(message))


# ---------------------------------------------------------------------------------------------
# Rules: what one key accepts, and how to say it in an error message.


@dataclass(frozen=True)
class _Rule:
    """The values one key accepts.

    `ok(value)` tells the good values; `allowed` says them in words for "expected ..." messages.
    `foreign(value)` tells values evorobotpy accepts but evoseed does not implement: those get
    "not supported by evoseed (supported: <supported>)" instead, so users know it is not a typo.
    """

    allowed: str
    ok: Callable[[Any], bool]
    foreign: Callable[[Any], bool] = lambda value: False
    supported: str = ""

    def problem(self, value: Any) -> str | None:
        """None if `value` is fine, else why not (the tail of an error message)."""
        if self.ok(value):
            return None
        if self.foreign(value):
            return f"not supported by evoseed (supported: {self.supported})"
        return f"expected {self.allowed}"


def _at_least(low: int) -> _Rule:
    """An integer >= low."""
    return _Rule(f"an integer >= {low}", lambda v: v >= low)


def _above(low: float) -> _Rule:
    """A finite number > low."""
    return _Rule(f"a number > {low:g}", lambda v: math.isfinite(v) and v > low)


def _not_below(low: float) -> _Rule:
    """A finite number >= low."""
    return _Rule(f"a number >= {low:g}", lambda v: math.isfinite(v) and v >= low)


def _one_of(supported: dict[Any, str],
            evorobotpy: Collection[Any] | Callable[[Any], bool] = ()) -> _Rule:
    """One of the `supported` values ({value: label}); `evorobotpy` tells the values that
    evorobotpy knows but evoseed does not implement."""
    listing = ", ".join(f"{k} ({label})" if label else str(k) for k, label in supported.items())
    foreign = evorobotpy if callable(evorobotpy) else (lambda v: v in evorobotpy)
    allowed = f"one of {listing}" if len(supported) > 1 else listing
    return _Rule(allowed, lambda v: v in supported, foreign, listing)


_FLAG = _Rule("0 or 1", lambda v: v in (0, 1))

_ENVIRONMENT = _Rule(
    "a non-empty one-line environment name, e.g. ErDpole",
    lambda v: bool(v) and v == v.strip() and not _LINE_BREAKS.intersection(v))

# Millions of steps; evorobotpy wants an integer, we take any number that makes at least one step.
_MAXMSTEPS = _Rule(
    "a number > 0 (millions of steps, at least 1e-06)",
    lambda v: (math.isfinite(v) and v > 0 and math.isfinite(v * 1e6) and round(v * 1e6) >= 1))

#: ``[ADAPT] algo`` values evoseed runs (docs/strategies.md), and those evorobotpy also knows
ALGOS = {"Salimans": "OpenAI-ES", "SSS": "", "CMAES": "", "xNES": "", "sNES": ""}
_EVOROBOTPY_ALGOS = ("pepg", "coevo2", "coevo2r")
#: ``[EXP] algo``: evorobotpy2's spelling of evoseed's names where it differs (its es.py knows OpenAI-ES, SSS,
#: coevo and coevo2; evoseed adds its other strategies under their evorobotpy names)
V2_ALGO_NAMES = {"Salimans": "OpenAI-ES"}
_EVOROBOTPY2_ALGOS = ("coevo", "coevo2")
#: the [ALGO] keys evorobotpy2 reads, by algo (evoseed's field names): bin/openaies.py and bin/sss.py; evoseed's
#: other strategies read OpenAI-ES's, with sampleSize their lambda and noiseStdDev their sigma
_V2_ALGO_KEYS = {"Salimans": ("maxmsteps", "stepsize", "noise_std", "sample_size", "wdecay", "symseed", "saveeach"),
                 "SSS": ("maxmsteps", "noise_std", "sample_size", "saveeach")}
_V2_ALGO_FIELDS = frozenset(_V2_ALGO_KEYS["Salimans"])
#: evorobotpy2's bin/sss.py names its population popsize and its mutation's std mutation
_V2_SSS_SPELLING = {"noise_std": "mutation", "sample_size": "popsize"}
#: ``normfrom``: which episodes feed the observation statistics (``normalize = 1``): evorobotpy's 1% of all
#: episodes, or evorobotpy2's generalisation-test episodes, 1% of the samples' episodes a generation (docs/evorobotpy2.md)
NORM_SOURCES = {"all": "1% of every episode, evorobotpy", "test": "the test's episodes, evorobotpy2"}

# lib/evonet.cpp's constructor turns any nbins outside 1..20 into 1 (no bins): refused rather than guessed.
_NBINS = _Rule(f"an integer from 1 to {MAX_BINS} (evorobotpy's lib/evonet.cpp turns any other value into 1, no bins)",
               lambda v: 1 <= v <= MAX_BINS)


def _default_only(default: Any, evorobotpy: Callable[[Any], bool]) -> _Rule:
    """A key evorobotpy reads that evoseed implements only at evorobotpy's default: the other values
    evorobotpy takes (``evorobotpy``) are refused as not supported, rather than accepted and ignored."""
    return _one_of({default: ""}, evorobotpy=evorobotpy)


#: the two dialects (module docstring)
EVOROBOTPY, EVOROBOTPY2 = "evorobotpy", "evorobotpy2"
DIALECTS = (EVOROBOTPY, EVOROBOTPY2)
_SAME = object()  # a key's evorobotpy2 spelling or default is its evorobotpy one


def _key(default: Any = dataclasses.MISSING, rule: _Rule | None = None, *, doc: str, ini: str | None = None,
         v1: bool = True, v2: str | None | object = _SAME, default2: Any = _SAME, rule1: _Rule | None = None,
         evoseed_only: bool = False, resumable: bool = False) -> Any:
    """A config field: evorobotpy's `default`, the `rule` for its values, what it means (`doc`), its spelling in evorobotpy's files
    when it differs from the field name (`ini`), whether evorobotpy reads it (`v1`), its spelling in
    evorobotpy2's files (`v2`: "SECTION name", or "name" in the class's evorobotpy2 section; None when
    evorobotpy2 does not read it), evorobotpy2's default when it differs (`default2`), a stricter rule for
    evorobotpy's files (`rule1`), whether it is evoseed's own key (read in both dialects, unknown to both
    platforms), and whether it may change when a run is resumed (it does not alter the trajectory)."""
    assert rule is not None
    return field(default=default, metadata={"rule": rule, "doc": doc, "ini": ini, "v1": v1, "v2": v2,
                                            "default2": default2,
                                            "rule1": rule1, "evoseed_only": evoseed_only,
                                            "resumable": resumable})


def _ini_name(f: dataclasses.Field) -> str:
    """How key `f` is spelled in an evorobotpy .ini file (and in messages)."""
    return f.metadata["ini"] or f.name


def dialect_default(f: dataclasses.Field, dialect: str) -> Any:
    """Key `f`'s default in files of `dialect`."""
    if dialect == EVOROBOTPY2 and f.metadata["default2"] is not _SAME:
        return f.metadata["default2"]
    return f.default


def _v2_spelling(cls: type, f: dataclasses.Field, algo: str) -> tuple[str, str] | None:
    """(section, key) of field `f` of `cls` in an evorobotpy2 file whose algo is `algo` (evoseed's name), or
    None when evorobotpy2 does not read it there."""
    if f.metadata["evoseed_only"]:
        return cls.SECTION2, f.name
    v2 = f.metadata["v2"]
    if v2 is None:
        return None
    if cls is AdaptConfig and f.name in _V2_ALGO_FIELDS:
        keys = _V2_ALGO_KEYS.get(algo, _V2_ALGO_KEYS["Salimans"])
        if f.name not in keys:
            return None
        if algo == "SSS" and f.name in _V2_SSS_SPELLING:
            return "ALGO", _V2_SSS_SPELLING[f.name]
    if v2 is _SAME:
        return cls.SECTION2, _ini_name(f)
    section, _, name = str(v2).rpartition(" ")
    return section or cls.SECTION2, name


def spelling(cls: type, f: dataclasses.Field, dialect: str, algo: str = "Salimans") -> tuple[str, str] | None:
    """(section, key) of field `f` of section class `cls` in a file of `dialect`, or None when that platform
    does not read it (its value is then the dialect's default)."""
    if dialect == EVOROBOTPY2:
        return _v2_spelling(cls, f, algo)
    if not f.metadata["v1"] and not f.metadata["evoseed_only"]:
        return None
    return cls.SECTION, _ini_name(f)


def _coerce(section: str, f: dataclasses.Field, value: Any) -> Any:
    """`value` as the field's type (int, float or str); a ConfigError if it is not one."""
    try:
        if f.type is int:
            return int(operator.index(value))  # int, bool, numpy integers; not floats
        if f.type is float and isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
        if f.type is str and isinstance(value, str):
            return value
    except TypeError:
        pass
    raise _fail(f"[{section}] {_ini_name(f)} = {value!r}: expected {f.metadata['rule'].allowed}")


def _validate(section_config: Any) -> None:
    """Coerce each field to its type and check it against its rule (run by __post_init__, so
    that `dataclasses.replace` cannot build a bad config either)."""
    section = section_config.SECTION
    for f in fields(section_config):
        value = _coerce(section, f, getattr(section_config, f.name))
        object.__setattr__(section_config, f.name, value)
        problem = f.metadata["rule"].problem(value)
        if problem:
            raise _fail(f"[{section}] {_ini_name(f)} = {value!r}: {problem}")


# ---------------------------------------------------------------------------------------------
# The sections. One line per key: name: type = _key(default, rule, ini spelling).


@dataclass(frozen=True)
class AdaptConfig:
    """The strategy and the run: evorobotpy's [ADAPT]; evorobotpy2's [EXP] and [ALGO], and nrobots and
    heterogeneous of its [POLICY] (defaults are evorobotpy's, from es.py, unless ``default2`` says
    evorobotpy2's, from its es.py and openaies.py)."""

    SECTION: ClassVar[str] = "ADAPT"
    SECTION2: ClassVar[str] = "ALGO"

    environment: str = _key(rule=_ENVIRONMENT, v2="EXP environment",
                            doc="the task (required): docs/config_keys.md")
    maxmsteps: float = _key(1.0, _MAXMSTEPS, resumable=True, doc="budget, millions of steps")
    stepsize: float = _key(0.01, _above(0), doc="Adam learning rate")
    noise_std: float = _key(0.02, _above(0), ini="noiseStdDev", doc="perturbation std (evorobotpy2's SSS: mutation)")
    sample_size: int = _key(20, _at_least(1), ini="sampleSize",
                            doc="OpenAI-ES: antithetic pairs; the others: lambda (evorobotpy2's SSS: popsize)")
    wdecay: int = _key(0, _FLAG, doc="1: weight decay 0.005 centroid")
    sameenvcond: int = _key(0, _FLAG, v2=None, doc="all candidates meet the same episodes")
    symseed: int = _key(0, _FLAG, v1=False, default2=1, doc="a pair's two candidates meet the same episodes")
    evalcenter: int = _key(1, _FLAG, ini="evalCenter", v2=None, default2=0, rule1=_default_only(1, lambda v: v == 0),
                           doc="also evaluate the centroid each generation (evorobotpy2 never does)")
    saveeach: int = _key(60, _at_least(0), resumable=True, doc="minutes between saves")
    # fromgeneration comes first: es.py reads it into saveeachg, so to_ini's copy must not end with it
    fromgeneration: int = _key(0, _default_only(0, lambda v: v > 0), v2=None, doc="evorobotpy's restart (broken there): 0 only")
    saveeachg: int = _key(0, _at_least(0), v2=None, resumable=True, doc="S<seed>G<gen>*.npy every n generations")
    nrobots: int = _key(1, _one_of({1: ""}, evorobotpy=lambda v: v > 1), v2="POLICY nrobots",
                        doc="networks run at once (the multi-robot tasks)")
    heterogeneous: int = _key(0, _one_of({0: ""}, evorobotpy={1}), v2="POLICY heterogeneous",
                              doc="whether those networks have their own parameters")
    algo: str = _key("Salimans", _one_of(ALGOS, evorobotpy=_EVOROBOTPY_ALGOS), v2="EXP algo",
                     doc="the strategy: Salimans (evorobotpy2: OpenAI-ES), SSS, CMAES, xNES, sNES")
    # evoseed's own keys (neither platform knows them):
    checkpointeach: int = _key(10, _at_least(1), evoseed_only=True, resumable=True, doc="generations between checkpoints")
    noise_mode: str = _key("auto", _one_of({"auto": "", "shared": "", "reduce": ""}), evoseed_only=True,
                           doc="shared: each rank builds all noise; reduce: its own, summed")
    checksumeach: int = _key(10, _at_least(1), evoseed_only=True, resumable=True, doc="generations between cross-rank checks")
    split: str = _key("auto", _one_of({"auto": "", "dynamic": ""}), evoseed_only=True, doc="how episodes are shared out")
    normfrom: str = _key("all", _one_of(NORM_SOURCES), evoseed_only=True, default2="test",
                         doc="the episodes normalize learns from: all 1% or the test's")

    def __post_init__(self) -> None:
        _validate(self)
        if self.algo != "Salimans":  # a population of sampleSize candidates, shared out in pairs
            if self.sample_size % 2:
                raise _fail(f"[ADAPT] sampleSize = {self.sample_size}: not supported by evoseed with algo = {self.algo} "
                            f"(its population is sampleSize candidates, evaluated in pairs; supported: an even "
                            f"number >= 2)")
            if self.noise_mode == "reduce":
                raise _fail(f"[ADAPT] noise_mode = 'reduce': not supported by evoseed with algo = {self.algo} "
                            f"(the reduce mode sums OpenAI-ES's weighted noise; supported: auto, shared)")

    @property
    def maxsteps_total(self) -> int:
        """The step budget of the whole run, in steps (maxmsteps is in millions)."""
        return round(self.maxmsteps * 1e6)


@dataclass(frozen=True)
class PolicyConfig:
    """[POLICY]: the network and its evaluation (defaults are evorobotpy's, from policy.py; ``default2``
    evorobotpy2's, from its policy.py)."""

    SECTION: ClassVar[str] = "POLICY"
    SECTION2: ClassVar[str] = "POLICY"

    ntrials: int = _key(1, _at_least(1), v2="episodes", doc="episodes an evaluation")
    nttrials: int = _key(0, _at_least(0), v2="pepisodes", default2=1, doc="episodes a post-evaluation")
    maxsteps: int = _key(1000, _at_least(1), doc="steps an episode")
    nhiddens: int = _key(50, _at_least(0), doc="hidden units a layer")
    nhiddens2: int = _key(0, _at_least(0), doc="the 2nd of nlayers = 2 feed-forward layers")
    nlayers: int = _key(1, _at_least(1), doc="hidden layers: nhiddens x nlayers units (docs/networks.md)")
    bias: int = _key(0, _FLAG, doc="biases on the hidden and output units")
    out_type: int = _key(2, _one_of(OUTPUT_NAMES), doc="output activation: 1 logistic, 2 tanh, 3 linear, 4 binary")
    nbins: int = _key(1, _NBINS, doc="output units an action")
    afunction: int = _key(2, _one_of(OUTPUT_NAMES), doc="hidden activation: 1 logistic, 2 tanh, 3 linear, 4 binary")
    architecture: int = _key(0, _one_of(ARCHITECTURE_NAMES),
                             doc="0 feed-forward, 1 recurrent, 2 fully recurrent, 3 LSTM")
    winit: int = _key(0, _one_of(WINIT_NAMES), doc="initial centroid")
    action_noise: int = _key(0, _one_of({0: "none", 1: "fixed", 2: "evolved"}), doc="noise on the actions")
    action_noise_range: float = _key(0.01, _not_below(0), doc="its std with action_noise = 1")
    normalize: int = _key(0, _FLAG, doc="running observation normalisation")
    clip: int = _key(0, _FLAG, doc="clip observations to [-5, 5]")
    wrange: float = _key(1.0, _above(0), doc="winit = 2: uniform in +-wrange")

    def __post_init__(self) -> None:
        _validate(self)
        if self.architecture in (1, 3) and self.nhiddens < 1:
            raise _fail(f"[POLICY] nhiddens = {self.nhiddens!r}: architecture = "
                        f"{self.architecture} ({ARCHITECTURE_NAMES[self.architecture]}) "
                        f"needs nhiddens >= 1")
        if self.architecture == 3 and self.winit != 0:  # evorobotpy's normc and uniform leave LSTM gates unset
            raise _fail(f"[POLICY] winit = {self.winit}: not supported by evoseed with architecture = 3 (LSTM) "
                        f"(evorobotpy fills only part of the LSTM block that way; supported: 0 (xavier))")
        layers = self.hidden_layers
        if layers and min(layers) < 1:
            raise _fail(f"[POLICY] nhiddens2 = {self.nhiddens2}: with nlayers = 2 the first layer has 2 x nhiddens - "
                        f"nhiddens2 = {layers[0]} units (lib/evonet.cpp); expected nhiddens2 < {2 * self.nhiddens}")

    @property
    def hidden_layers(self) -> tuple[int, ...]:
        """The hidden layers' sizes, input side first, as evorobotpy2's lib/evonet.cpp builds them from the
        nhiddens x nlayers units bin/policy.py passes it (docs/networks.md): none without hidden units; one layer
        of nhiddens x nlayers for architectures 1, 2 and 3 (evonet forces nlayers to 1 there); a feed-forward
        network has nlayers layers of nhiddens, except that nlayers = 2 with nhiddens2 > 0 makes them
        2 x nhiddens - nhiddens2 and nhiddens2."""
        total = self.nhiddens * self.nlayers
        if total == 0:
            return ()
        if self.architecture != ARCH_FEED_FORWARD or self.nlayers == 1:
            return (total,)
        if self.nlayers == 2 and self.nhiddens2 > 0:
            return (total - self.nhiddens2, self.nhiddens2)
        return (self.nhiddens,) * self.nlayers

    @property
    def hidden_units(self) -> int:
        """nhiddens x nlayers, the hidden units evorobotpy's bin/policy.py gives evonet; with nlayers > 1 that
        is one layer (lib/evonet.cpp forces nlayers to 1 for architectures 1, 2 and 3)."""
        return self.nhiddens * self.nlayers


_SECTIONS = (AdaptConfig, PolicyConfig)
#: a section some evorobotpy configs carry and evorobotpy's es.py and policy.py never read
IGNORED_SECTION = "TASK"
#: the sections of each dialect's files, and the one a file of that dialect must have
DIALECT_SECTIONS = {EVOROBOTPY: ("ADAPT", "POLICY"), EVOROBOTPY2: ("EXP", "ALGO", "POLICY")}
_REQUIRED_SECTION = {EVOROBOTPY: "ADAPT", EVOROBOTPY2: "EXP"}

#: ini names of the keys that may change on resume (they do not alter the run)
RESUMABLE_KEYS = tuple(_ini_name(f) for cls in _SECTIONS for f in fields(cls) if f.metadata["resumable"])


@dataclass(frozen=True)
class Config:
    """A whole experiment config: its strategy and run (`adapt`), its network (`policy`), the file it came
    from and the dialect that file is written in (module docstring)."""

    adapt: AdaptConfig
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    path: str = "<string>"
    dialect: str = EVOROBOTPY

    def __post_init__(self) -> None:
        if not isinstance(self.adapt, AdaptConfig) or not isinstance(self.policy, PolicyConfig):
            raise TypeError("Config needs an AdaptConfig and a PolicyConfig")
        if self.dialect not in DIALECTS:
            raise _fail(f"dialect = {self.dialect!r}: expected one of {', '.join(DIALECTS)}")
        _check_dialect(self)

    def key(self, name: str) -> str:
        """How field ``name`` is spelled in this config's file, for messages: ``[ADAPT] environment`` in an
        evorobotpy file, ``[EXP] environment`` in an evorobotpy2 one."""
        for cls in _SECTIONS:
            for f in fields(cls):
                if f.name == name:
                    where = spelling(cls, f, self.dialect, self.adapt.algo) or spelling(cls, f, EVOROBOTPY)
                    return f"[{where[0]}] {where[1]}"
        raise KeyError(name)

    @property
    def evorobotpy2(self) -> bool:
        """Whether the file is evorobotpy2's ([EXP], [ALGO], [POLICY])."""
        return self.dialect == EVOROBOTPY2

    def to_ini(self) -> str:
        """This config as .ini text of its dialect that `parse_config` reads back to an equal Config.

        Keys use the platform's spelling (noiseStdDev, sampleSize; evorobotpy2's episodes, popsize) and every
        key the platform reads is written; evoseed's own keys only when they differ from their defaults, so
        that the copy of a platform-compatible config stays readable by that platform.
        """
        lines = [f"; evoseed config, from {_oneline(self.path)}"]
        sections: dict[str, tuple[list[str], list[str]]] = {name: ([], []) for name in DIALECT_SECTIONS[self.dialect]}
        for section_config in (self.adapt, self.policy):
            for f in fields(section_config):
                where = spelling(type(section_config), f, self.dialect, self.adapt.algo)
                if where is None:
                    continue
                value = getattr(section_config, f.name)
                if f.name == "algo" and self.evorobotpy2:
                    value = V2_ALGO_NAMES.get(value, value)
                line = f"{where[1]} = {_format_value(value)}"
                platform, own = sections[where[0]]
                if not f.metadata["evoseed_only"]:
                    platform.append(line)
                elif value != dialect_default(f, self.dialect):
                    own.append(line)
        for name, (platform, own) in sections.items():
            lines += ["", f"[{name}]", *platform]
            if own:
                lines += [f"; evoseed's own keys ({self.dialect} does not know them)", *own]
        return "\n".join(lines) + "\n"


def _check_dialect(config: Config) -> None:
    """A key the config's platform does not read holds that platform's value (it is then what the platform
    does: evorobotpy2 never evaluates the centroid), and evorobotpy's stricter rules hold in its files."""
    for section_config in (config.adapt, config.policy):
        for f in fields(section_config):
            value = getattr(section_config, f.name)
            where = spelling(type(section_config), f, config.dialect, config.adapt.algo)
            if where is None and value != dialect_default(f, config.dialect):
                raise _fail(f"{config.path}: {_ini_name(f)} = {value!r}: not a key of {config.dialect}'s files "
                            f"(there it is always {dialect_default(f, config.dialect)!r})")
            rule1 = f.metadata["rule1"]
            problem = rule1.problem(value) if rule1 is not None and config.dialect == EVOROBOTPY else None
            if problem:
                raise _fail(f"{config.path}: [{where[0]}] {where[1]} = {value!r}: {problem}")
    policy = config.policy
    if config.dialect == EVOROBOTPY and policy.nlayers > 1 and policy.architecture == ARCH_FEED_FORWARD \
            and policy.nhiddens > 0:  # evorobotpy2's evonet builds these layers, evorobotpy's none (docs/networks.md)
        raise _fail(f"{config.path}: [POLICY] nlayers = {policy.nlayers}: not supported by evoseed with architecture "
                    f"= 0 and nhiddens = {policy.nhiddens} (evorobotpy's lib/evonet.cpp initNetArchitecture builds "
                    f"no connection block for a feed-forward network with nlayers > 1, so its outputs stay 0; "
                    f"supported: 1; evorobotpy2's [EXP] files have them)")


def _format_value(value: Any) -> str:
    """A value as .ini text: floats exactly (repr), and as integers when whole, since evorobotpy
    reads some float-looking keys (maxmsteps, wrange) with getint."""
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and abs(value) < 2.0**53 else repr(value)
    return str(value)


# ---------------------------------------------------------------------------------------------
# Parsing.

_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
# configparser's DEFAULT section would leak its keys into [ADAPT] and [POLICY]; a name that no
# header can spell turns it off, so a [DEFAULT] in a file is an unknown section like any other.
_NO_DEFAULT_SECTION = "\n"


def load_config(path: str | os.PathLike[str]) -> Config:
    """Read and validate the .ini file at `path`; a ConfigError (one line) for any problem."""
    name = os.fsdecode(os.fspath(path))
    where = _oneline(name)
    try:
        with open(name, "rb") as file:
            data = file.read()
    except FileNotFoundError:
        raise _fail(f"{where}: no such file") from None
    except IsADirectoryError:
        raise _fail(f"{where}: is a directory, not a config file") from None
    except PermissionError:
        what = "is a directory, not a config file" if os.path.isdir(name) else "permission denied"
        raise _fail(f"{where}: {what}") from None
    except OSError as err:
        raise _fail(f"{where}: cannot read: {err.strerror or err}") from None
    except ValueError as err:  # e.g. an embedded NUL byte in the name
        raise _fail(f"{where}: cannot read: {err}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        # evorobotpy reads with the locale's encoding; old files may carry Latin-1 comments.
        text = data.decode("latin-1")
    return parse_config(text, source=name)


def parse_config(text: str, source: str = "<string>") -> Config:
    """Parse and validate .ini `text` of either dialect; `source` names it in messages and becomes `Config.path`."""
    where = _oneline(str(source))
    parser = configparser.ConfigParser(interpolation=None, default_section=_NO_DEFAULT_SECTION)
    text = text.replace("\r\n", "\n").replace("\r", "\n")  # universal newlines, as for files
    try:
        parser.read_string(text, source=where)
    except configparser.Error as err:
        raise _fail(f"{where}: invalid ini syntax: {_syntax_problem(err, text)}") from None

    dialect = _dialect_of(parser, where)
    algo = _v2_algo(parser, where) if dialect == EVOROBOTPY2 else "Salimans"
    values = _read_sections(parser, dialect, algo, where)
    parts = []
    for cls in _SECTIONS:
        try:
            parts.append(cls(**values[cls]))
        except ConfigError as err:  # cross-field checks
            raise _fail(f"{where}: {err}") from None
    adapt, policy = parts
    if dialect == EVOROBOTPY:
        _check_saveeachg_order(parser, adapt, where)
    return Config(adapt=adapt, policy=policy, path=str(source), dialect=dialect)


def _dialect_of(parser: configparser.ConfigParser, where: str) -> str:
    """evorobotpy2 for a file with [EXP], evorobotpy for one with [ADAPT]; a ConfigError for an unknown or
    mixed section, or neither."""
    sections = [s for s in parser.sections() if s != IGNORED_SECTION]  # evorobotpy never reads [TASK] either
    if "EXP" in sections and "ADAPT" in sections:
        raise _fail(f"{where}: both [ADAPT] (evorobotpy's files) and [EXP] (evorobotpy2's): a file is written in "
                    f"one dialect (docs/config_keys.md)")
    dialect = EVOROBOTPY2 if "EXP" in sections else EVOROBOTPY
    known = list(DIALECT_SECTIONS[dialect])
    for section in sections:
        if section not in known:
            expected = ", ".join(f"[{k}]" for k in known[:-1]) + f" and [{known[-1]}]"
            other = EVOROBOTPY if dialect == EVOROBOTPY2 else EVOROBOTPY2
            hint = (f"; [{section}] belongs to {other}'s files" if section in DIALECT_SECTIONS[other]
                    else _section_hint(section, known))
            raise _fail(f"{where}: unknown section [{section}] (expected {expected}{hint})")
    required = _REQUIRED_SECTION[dialect]
    if not parser.has_section(required):
        raise _fail(f"{where}: missing section [{required}] (it must at least set environment; evorobotpy's files "
                    f"start with [ADAPT], evorobotpy2's with [EXP])")
    return dialect


def _v2_algo(parser: configparser.ConfigParser, where: str) -> str:
    """evoseed's name of an evorobotpy2 file's ``[EXP] algo`` (its [ALGO] keys depend on it)."""
    raw = parser.get("EXP", "algo", raw=True, fallback="OpenAI-ES")
    by_v2 = {V2_ALGO_NAMES.get(name, name): name for name in ALGOS}
    if raw in by_v2:
        return by_v2[raw]
    listing = ", ".join(by_v2)
    why = (f"not supported by evoseed yet (supported: {listing})" if raw in _EVOROBOTPY2_ALGOS
           else f"expected one of {listing}")
    raise _fail(f"{where}: [EXP] algo = {raw!r}: {why}")


def _keys_of(dialect: str, algo: str) -> dict[tuple[str, str], tuple[type, dataclasses.Field]]:
    """(section, lowercased key) -> (section class, field), for the files of `dialect` (and its `algo`)."""
    out = {}
    for cls in _SECTIONS:
        for f in fields(cls):
            where = spelling(cls, f, dialect, algo)
            if where is not None:
                out[(where[0], where[1].lower())] = (cls, f)
    return out


def _read_sections(parser: configparser.ConfigParser, dialect: str, algo: str,
                   where: str) -> dict[type, dict[str, Any]]:
    """The typed, checked values of every key of the file by section class and field name, with the dialect's
    defaults for the keys it does not set."""
    table = _keys_of(dialect, algo)
    values: dict[type, dict[str, Any]] = {cls: {} for cls in _SECTIONS}
    for section in parser.sections():
        if section == IGNORED_SECTION:
            continue
        for key, raw in parser.items(section, raw=True):
            if (section, key) not in table:
                raise _fail(f"{where}: {_unknown_key(table, section, key, dialect, algo)}")
            cls, f = table[(section, key)]
            if f.name == "algo" and dialect == EVOROBOTPY2:
                values[cls][f.name] = algo  # checked, and named as evoseed names it, by _v2_algo
                continue
            name = spelling(cls, f, dialect, algo)[1]
            rule = f.metadata["rule"] if dialect == EVOROBOTPY2 else f.metadata["rule1"] or f.metadata["rule"]
            value = _parse_value(f.type, raw)
            problem = f"expected {rule.allowed}" if value is None else rule.problem(value)
            if problem:
                raise _fail(f"{where}: [{section}] {name} = {raw!r}: {problem}")
            values[cls][f.name] = value
    for (section, _), (cls, f) in table.items():
        if f.name in values[cls]:
            continue
        if f.default is dataclasses.MISSING:
            raise _fail(f"{where}: missing key [{section}] {spelling(cls, f, dialect, algo)[1]} "
                        f"(required: {f.metadata['rule'].allowed})")
    for cls in _SECTIONS:
        for f in fields(cls):
            if f.name not in values[cls] and f.default is not dataclasses.MISSING:
                values[cls][f.name] = dialect_default(f, dialect)
    return values


def _check_saveeachg_order(parser: configparser.ConfigParser, adapt: AdaptConfig, where: str) -> None:
    """evorobotpy's bin/es.py (parseConfigFile) stores fromgeneration's value into saveeachg, keys in file
    order: a fromgeneration line after saveeachg = n > 0 would make evorobotpy save nothing; refused."""
    if adapt.saveeachg == 0:
        return
    order = [key for key, _ in parser.items("ADAPT", raw=True)]
    if "fromgeneration" in order[order.index("saveeachg"):]:
        raise _fail(f"{where}: [ADAPT] saveeachg = {adapt.saveeachg}: not supported by evoseed when fromgeneration "
                    f"follows it (evorobotpy's bin/es.py reads fromgeneration into saveeachg, which makes it "
                    f"{adapt.fromgeneration}); put fromgeneration first or leave it out")


def _parse_value(kind: type, raw: str) -> Any:
    """`raw` (already stripped by configparser) as `kind`, or None if it does not spell one.

    Stricter than int()/float(): no "1_000", "1e3" for integers, "nan" or "inf"."""
    if kind is str:
        return raw
    if kind is int and _INT.fullmatch(raw):
        try:
            return int(raw)
        except ValueError:  # more digits than Python converts
            return None
    if kind is float and _FLOAT.fullmatch(raw):
        value = float(raw)
        return value if math.isfinite(value) else None
    return None


def _unknown_key(table: dict, section: str, key: str, dialect: str, algo: str) -> str:
    """The message for an unknown key of `section` in a file of `dialect` (`table`: :func:`_keys_of`), with the
    section it belongs in, or the closest known key, if any."""
    names = [spelling(cls, f, dialect, algo)[1] for (sec, _), (cls, f) in table.items() if sec == section]
    shown = key if key and key.isprintable() and " " not in key else repr(key)
    message = f"unknown key [{section}] {_clip(shown)}"
    elsewhere = [sec for (sec, k) in table if k == key and sec != section]
    v2_algo = V2_ALGO_NAMES.get(algo, algo)
    other_algos = {k for name in _V2_ALGO_KEYS for (sec, k) in _keys_of(dialect, name) if sec == "ALGO"}
    if elsewhere:
        message += f": it belongs in [{elsewhere[0]}]"
    elif dialect == EVOROBOTPY2 and section == "ALGO" and key in other_algos:
        message += f": evorobotpy2's {v2_algo} does not read it"
    else:
        close = difflib.get_close_matches(key, [n.lower() for n in names], n=1)
        if close:
            message += f": did you mean {names[[n.lower() for n in names].index(close[0])]}?"
    scope = f" with algo = {v2_algo}" if dialect == EVOROBOTPY2 and section == "ALGO" else ""
    return f"{message} (known keys{scope}: {', '.join(names)})"


def _section_hint(section: str, known: list[str]) -> str:
    """'; did you mean [X]?' for a misspelt section name, or ''."""
    same = [k for k in known if k == section.strip().upper()]
    if same:
        return f"; did you mean [{same[0]}]? section names are case-sensitive"
    close = difflib.get_close_matches(section.strip().upper(), known, n=1)
    return f"; did you mean [{close[0]}]?" if close else ""


def _syntax_problem(err: configparser.Error, text: str) -> str:
    """One line saying what configparser did not like in `text`, and where."""
    if isinstance(err, configparser.DuplicateOptionError):
        return (f"line {err.lineno}: duplicate key [{err.section}] {err.option} "
                f"(keys are case-insensitive)")
    if isinstance(err, configparser.DuplicateSectionError):
        return f"line {err.lineno}: duplicate section [{err.section}]"
    lines = text.split("\n")
    if isinstance(err, configparser.MissingSectionHeaderError):
        line = lines[err.lineno - 1].strip()
        return (f"line {err.lineno}: {_clip(line)!r} comes before any section header "
                f"(expected [ADAPT] first)")
    if isinstance(err, configparser.ParsingError) and err.errors:
        lineno = err.errors[0][0]
        line = lines[lineno - 1].strip()
        more = len(err.errors) - 1
        tail = f" (and {more} more bad line{'s' * (more > 1)})" if more else ""
        return (f"line {lineno}: {_clip(line)!r} is not 'key = value', a [SECTION] header "
                f"or a comment{tail}")
    return str(err)


def override_budget(config: Config, maxmsteps: float | None) -> Config:
    """The config with ``[ADAPT] maxmsteps`` replaced (command-line override), validated."""
    if maxmsteps is None:
        return config
    try:
        return dataclasses.replace(config, adapt=dataclasses.replace(config.adapt, maxmsteps=maxmsteps))
    except EvoseedError as err:
        raise ConfigError(f"--maxmsteps {maxmsteps}: {err}") from None


def key_table() -> str:
    """The key table as Markdown (docs/config_keys.md holds it, and a test keeps the two the same): each key's
    spelling in evorobotpy's and evorobotpy2's files, its type, its defaults, whether it may change on resume
    and what it means."""
    rows = ["| evorobotpy | evorobotpy2 | type | default (evorobotpy2's) | resumable | meaning |",
            "| --- | --- | --- | --- | --- | --- |"]
    for cls in _SECTIONS:
        for f in fields(cls):
            v1 = spelling(cls, f, EVOROBOTPY)
            main, sss = spelling(cls, f, EVOROBOTPY2, "Salimans"), spelling(cls, f, EVOROBOTPY2, "SSS")
            v2 = " / ".join(([f"[{main[0]}] {main[1]}"] if main else []) +
                            ([f"[{sss[0]}] {sss[1]} (SSS)"] if sss and sss != main else []))
            default = "required" if f.default is dataclasses.MISSING else _format_value(f.default)
            if f.metadata["default2"] is not _SAME:
                default += f" ({_format_value(f.metadata['default2'])})"
            own = " (evoseed's)" if f.metadata["evoseed_only"] else ""
            rows.append(f"| {f'[{v1[0]}] {v1[1]}' if v1 else '-'} | {v2 or '-'} | {f.type.__name__} | {default} | "
                        f"{'yes' if f.metadata['resumable'] else ''} | {f.metadata['doc']}{own} |")
    return "\n".join(rows) + "\n"
