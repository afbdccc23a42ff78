"""Read evorobotpy's experiment .ini files ([ADAPT], [POLICY]) into frozen, validated dataclasses.

evorobotpy (snolfi/evorobotpy, es.py and policy.py) reads these files with Python's configparser,
so keys are case-insensitive, and it stops on unknown keys. evoseed reads the same files unchanged,
with evorobotpy's defaults, and rejects what it does not implement. Every problem is a
`ConfigError` of one line naming the file, the section, the key, the bad value and what is allowed.

Each key is declared once, as one line in `AdaptConfig` or `PolicyConfig`: its field name, type
and default, its ini spelling when that differs, and the `_Rule` of allowed values. Parsing,
validation (also on `dataclasses.replace`), error messages and `Config.to_ini` all read those lines.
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

# lib/evonet.cpp's constructor turns any nbins outside 1..20 into 1 (no bins): refused rather than guessed.
_NBINS = _Rule(f"an integer from 1 to {MAX_BINS} (evorobotpy's lib/evonet.cpp turns any other value into 1, no bins)",
               lambda v: 1 <= v <= MAX_BINS)


def _default_only(default: Any, evorobotpy: Callable[[Any], bool]) -> _Rule:
    """A key evorobotpy reads that evoseed implements only at evorobotpy's default: the other values
    evorobotpy takes (``evorobotpy``) are refused as not supported, rather than accepted and ignored."""
    return _one_of({default: ""}, evorobotpy=evorobotpy)


def _key(default: Any = dataclasses.MISSING, rule: _Rule | None = None, *, ini: str | None = None,
         evoseed_only: bool = False, resumable: bool = False) -> Any:
    """A config field: `default`, the `rule` for its values, its spelling in the .ini file when it
    differs from the field name, whether it is evoseed's own key (unknown to evorobotpy), and
    whether it may change when a run is resumed (it does not alter the trajectory)."""
    assert rule is not None
    return field(default=default, metadata={"rule": rule, "ini": ini, "evoseed_only": evoseed_only,
                                            "resumable": resumable})


def _ini_name(f: dataclasses.Field) -> str:
    """How key `f` is spelled in an .ini file (and in messages)."""
    return f.metadata["ini"] or f.name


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
    """[ADAPT]: the evolution strategy and the run (defaults are evorobotpy's, from es.py)."""

    SECTION: ClassVar[str] = "ADAPT"

    environment: str = _key(rule=_ENVIRONMENT)                    # required, no default
    maxmsteps: float = _key(1.0, _MAXMSTEPS, resumable=True)      # budget in millions of steps
    stepsize: float = _key(0.01, _above(0))                       # Adam learning rate
    noise_std: float = _key(0.02, _above(0), ini="noiseStdDev")   # perturbation std deviation
    sample_size: int = _key(20, _at_least(1), ini="sampleSize")   # OpenAI-ES: antithetic pairs; the others: lambda
    wdecay: int = _key(0, _FLAG)                                  # weight decay
    sameenvcond: int = _key(0, _FLAG)                             # same episode seeds for all
    evalcenter: int = _key(1, _default_only(1, lambda v: v == 0), ini="evalCenter")  # also evaluate the centre
    saveeach: int = _key(60, _at_least(0), resumable=True)        # minutes between saves
    # fromgeneration comes first: es.py reads it into saveeachg, so to_ini's copy must not end with it
    fromgeneration: int = _key(0, _default_only(0, lambda v: v > 0))             # restart from gen n
    saveeachg: int = _key(0, _at_least(0), resumable=True)        # S<seed>G<gen>*.npy each n gens
    nrobots: int = _key(1, _one_of({1: ""}, evorobotpy=lambda v: v > 1))
    heterogeneous: int = _key(0, _one_of({0: ""}, evorobotpy={1}))
    algo: str = _key("Salimans", _one_of(ALGOS, evorobotpy=_EVOROBOTPY_ALGOS))
    # evoseed's own keys (evorobotpy does not know them):
    checkpointeach: int = _key(10, _at_least(1), evoseed_only=True, resumable=True)  # gens a checkpoint
    noise_mode: str = _key("auto", _one_of({"auto": "", "shared": "", "reduce": ""}),
                           evoseed_only=True)
    checksumeach: int = _key(10, _at_least(1), evoseed_only=True, resumable=True)    # gens a checksum
    split: str = _key("auto", _one_of({"auto": "", "dynamic": ""}), evoseed_only=True)  # how work is shared out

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
    """[POLICY]: the network and its evaluation (defaults are evorobotpy's, from policy.py)."""

    SECTION: ClassVar[str] = "POLICY"

    ntrials: int = _key(1, _at_least(1))                          # episodes an evaluation
    nttrials: int = _key(0, _at_least(0))                         # episodes a post-evaluation
    maxsteps: int = _key(1000, _at_least(1))                      # steps an episode
    nhiddens: int = _key(50, _at_least(0))                        # hidden units (a layer)
    nhiddens2: int = _key(0, _at_least(0))                        # read by evorobotpy, used by nothing
    nlayers: int = _key(1, _at_least(1))                          # nhiddens x nlayers hidden units
    bias: int = _key(0, _FLAG)
    out_type: int = _key(2, _one_of(OUTPUT_NAMES))                # output activation
    nbins: int = _key(1, _NBINS)                                  # output units an action
    afunction: int = _key(2, _one_of(OUTPUT_NAMES))  # 4: binary hidden units (lib/evonet.cpp, neuron type 4)
    architecture: int = _key(0, _one_of(ARCHITECTURE_NAMES))
    winit: int = _key(0, _one_of(WINIT_NAMES))                    # initial centroid
    action_noise: int = _key(0, _one_of({0: "none", 1: "fixed", 2: "evolved"}))  # noise on the actions
    action_noise_range: float = _key(0.01, _not_below(0))         # its std with action_noise = 1
    normalize: int = _key(0, _FLAG)                               # running observation normalisation
    clip: int = _key(0, _FLAG)                                    # clip observations to [-5, 5]
    wrange: float = _key(1.0, _above(0))                          # winit = 2: uniform in +-wrange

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

#: ini names of the keys that may change on resume (they do not alter the run)
RESUMABLE_KEYS = tuple(_ini_name(f) for cls in _SECTIONS for f in fields(cls) if f.metadata["resumable"])


@dataclass(frozen=True)
class Config:
    """A whole experiment config: [ADAPT], [POLICY] and the file it came from."""

    adapt: AdaptConfig
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    path: str = "<string>"

    def __post_init__(self) -> None:
        if not isinstance(self.adapt, AdaptConfig) or not isinstance(self.policy, PolicyConfig):
            raise TypeError("Config needs an AdaptConfig and a PolicyConfig")

    def to_ini(self) -> str:
        """This config as .ini text that `parse_config` reads back to an equal Config.

        Keys use evorobotpy's spelling (noiseStdDev, sampleSize) and every evorobotpy key is
        written; evoseed's own keys only when they differ from their defaults, so that the copy
        of an evorobotpy-compatible config stays readable by evorobotpy.
        """
        lines = [f"; evoseed config, from {_oneline(self.path)}"]
        for section_config in (self.adapt, self.policy):
            lines += ["", f"[{section_config.SECTION}]"]
            own = []
            for f in fields(section_config):
                value = getattr(section_config, f.name)
                line = f"{_ini_name(f)} = {_format_value(value)}"
                if not f.metadata["evoseed_only"]:
                    lines.append(line)
                elif value != f.default:
                    own.append(line)
            if own:
                lines += ["; evoseed's own keys (evorobotpy does not know them)", *own]
        return "\n".join(lines) + "\n"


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
    """Parse and validate .ini `text`; `source` names it in messages and becomes `Config.path`."""
    where = _oneline(str(source))
    parser = configparser.ConfigParser(interpolation=None, default_section=_NO_DEFAULT_SECTION)
    text = text.replace("\r\n", "\n").replace("\r", "\n")  # universal newlines, as for files
    try:
        parser.read_string(text, source=where)
    except configparser.Error as err:
        raise _fail(f"{where}: invalid ini syntax: {_syntax_problem(err, text)}") from None

    known = [cls.SECTION for cls in _SECTIONS]
    for section in parser.sections():
        if section == IGNORED_SECTION:  # evorobotpy never reads it either (docs/evorobotpy_policy.md 1)
            continue
        if section not in known:
            raise _fail(f"{where}: unknown section [{section}] (expected [ADAPT] and [POLICY]"
                        f"{_section_hint(section, known)})")
    if not parser.has_section("ADAPT"):
        raise _fail(f"{where}: missing section [ADAPT] (it must at least set environment)")

    parts = []
    for cls in _SECTIONS:
        values = _read_section(parser, cls, where) if parser.has_section(cls.SECTION) else {}
        try:
            parts.append(cls(**values))
        except ConfigError as err:  # cross-field checks
            raise _fail(f"{where}: {err}") from None
    adapt, policy = parts
    _check_saveeachg_order(parser, adapt, where)
    _check_evorobotpy_layers(policy, where)
    return Config(adapt=adapt, policy=policy, path=str(source))


def _check_evorobotpy_layers(policy: PolicyConfig, where: str) -> None:
    """evorobotpy's lib/evonet.cpp (unlike evorobotpy2's) builds no connection block for a feed-forward network
    with hidden units and nlayers > 1, so its outputs stay 0: refused in an evorobotpy ([ADAPT]) file."""
    if policy.nlayers > 1 and policy.architecture == ARCH_FEED_FORWARD and policy.nhiddens > 0:
        raise _fail(f"{where}: [POLICY] nlayers = {policy.nlayers}: not supported by evoseed with architecture = 0 and "
                    f"nhiddens = {policy.nhiddens} (evorobotpy's lib/evonet.cpp initNetArchitecture builds no "
                    f"connection block for a feed-forward network with nlayers > 1, so its outputs stay 0; "
                    f"supported: 1)")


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


def _read_section(parser: configparser.ConfigParser, cls: type, where: str) -> dict[str, Any]:
    """The typed, checked values of section `cls.SECTION`, by field name."""
    by_key = {_ini_name(f).lower(): f for f in fields(cls)}
    values: dict[str, Any] = {}
    for key, raw in parser.items(cls.SECTION, raw=True):
        f = by_key.get(key)
        if f is None:
            raise _fail(f"{where}: {_unknown_key(cls, key)}")
        rule = f.metadata["rule"]
        value = _parse_value(f.type, raw)
        problem = f"expected {rule.allowed}" if value is None else rule.problem(value)
        if problem:
            raise _fail(f"{where}: [{cls.SECTION}] {_ini_name(f)} = {raw!r}: {problem}")
        values[f.name] = value
    for f in fields(cls):
        if f.name not in values and f.default is dataclasses.MISSING:
            raise _fail(f"{where}: missing key [{cls.SECTION}] {_ini_name(f)} "
                        f"(required: {f.metadata['rule'].allowed})")
    return values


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


def _unknown_key(cls: type, key: str) -> str:
    """The message for an unknown key of section `cls`, with the closest known key if any."""
    names = [_ini_name(f) for f in fields(cls)]
    shown = key if key and key.isprintable() and " " not in key else repr(key)
    message = f"unknown key [{cls.SECTION}] {_clip(shown)}"
    for other in _SECTIONS:
        if other is not cls and key in {_ini_name(f).lower() for f in fields(other)}:
            message += f": it belongs in [{other.SECTION}]"
            break
    else:
        close = difflib.get_close_matches(key, [n.lower() for n in names], n=1)
        if close:
            message += f": did you mean {names[[n.lower() for n in names].index(close[0])]}?"
    return f"{message} (known keys: {', '.join(names)})"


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
