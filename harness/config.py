"""Typed configuration: dataclasses whose fields carry their own help text.

Every configurable thing (a task, an algorithm, a backend, the run itself) has
a dataclass ``Config`` whose fields are declared with :func:`option`, so the
CLI's ``--help``, the README and error messages all come from one place
(CleanRL's ``Args``). ``--set section.key=value`` overrides are parsed and
type-checked here; unknown keys are errors that name the valid ones (VMAS's
``check_kwargs_consumed``). An option also declares its domain
(``option(3e-4, "...", domain="positive")``): a value outside it, and a NaN or
infinite float anywhere unless the domain allows it, is refused here, at
resolve, rather than deep inside a physics engine or an optimiser mid-run.

Nothing here knows about tasks or algorithms in particular.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass
from typing import Any, Mapping


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message says which and why."""


def read_toml(path, kind: str, *, missing: type[Exception], invalid: type[Exception]) -> dict:
    """The table of TOML file ``path``; a missing file raises ``missing``, a file that is
    not TOML ``invalid``, each with a sentence naming the ``kind`` of file ("suite file")."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise missing(f"{kind} {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise invalid(f"{kind} {str(path)!r} is not valid TOML: {exc}") from None


@dataclass(frozen=True)
class Range:
    """Numbers from ``low`` to ``high`` (None: unbounded), each end closed unless ``*_open``.

    NaN and infinities are outside every range unless ``nonfinite`` is set.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    nonfinite: bool = False

    def contains(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return True  # not a number: the type check speaks for it
        if not math.isfinite(value):
            return self.nonfinite
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            return False
        return True

    def bounds(self) -> str:
        """``'> 0'``, ``'in [0, 1]'``, ``'>= 1'``; ``'finite'`` or ``'any'`` when unbounded."""
        low, high = _number_text(self.low), _number_text(self.high)
        if self.low is not None and self.high is not None:
            return (f"in {'(' if self.low_open else '['}{low}, {high}"
                    f"{')' if self.high_open else ']'}")
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {low}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {high}"
        return "any" if self.nonfinite else "finite"

    def describe(self, integer: bool = False) -> str:
        """``'an integer >= 1'``, ``'a finite number in [0, 1]'``, ..."""
        kind = "an integer" if integer else ("a number" if self.nonfinite else "a finite number")
        bounds = self.bounds()
        return kind if bounds in ("any", "finite") else f"{kind} {bounds}"


@dataclass(frozen=True)
class Pattern:
    """Strings matching ``regex`` as a whole; ``text`` says which, for error messages."""

    regex: str
    text: str

    def contains(self, value) -> bool:
        return not isinstance(value, str) or re.fullmatch(self.regex, value) is not None

    def describe(self, integer: bool = False) -> str:
        return self.text


DOMAINS = {
    "positive": Range(0, low_open=True),
    "non_negative": Range(0),
    "probability": Range(0, 1),
    "unit_interval": Range(0, 1),
    "at_least_one": Range(1),
    "finite": Range(),
    "any_float": Range(nonfinite=True),
    "torch_device": Pattern(r"cpu|auto|cuda(:[0-9]+)?", "cpu, cuda, cuda:N or auto"),
    # numpy's legacy seeding (np.random.seed, which SB3's set_random_seed calls) takes
    # [0, 2**32 - 1]; the harness adds offsets to a seed (one per env copy, 1000 per
    # episode), so a run's seed keeps half that range as headroom.
    "seed": Range(0, 2**31 - 1),
    # An agent-step count: exact as a float in every metric row (2**53) and well inside
    # SQLite's 64-bit integers.
    "agent_steps": Range(0, 2**53),
    # Episodes or games asked for on the command line: each is played, so a count past
    # this is a typo, not a plan.
    "count": Range(1, 10**6),
}
"""Named domains for :func:`option`'s ``domain``: ``positive`` > 0, ``non_negative`` >= 0,
``probability`` and ``unit_interval`` [0, 1], ``at_least_one`` >= 1 (counts), ``finite`` any
finite number (a declaration that no bound applies), ``any_float`` NaN and infinities too,
``torch_device`` a torch device name, ``seed`` [0, 2**31 - 1] (what numpy's, torch's and
Python's seeding all take, with headroom for the offsets added per env copy and episode),
``agent_steps`` [0, 2**53], ``count`` [1, 10**6] (episodes or games to play)."""


def _number_text(x) -> str:
    if isinstance(x, int) and not isinstance(x, bool):
        return f"{x:,}" if abs(x) >= 10**6 else str(x)  # 2,147,483,647, not 2.14748e+09
    return "" if x is None else f"{x:g}"


def _domain(domain) -> Range | Pattern | None:
    if domain is None or isinstance(domain, (Range, Pattern)):
        return domain
    if domain not in DOMAINS:
        raise ValueError(f"unknown domain {domain!r}; named domains: {', '.join(DOMAINS)} "
                         "(or pass a harness.config.Range or Pattern)")
    return DOMAINS[domain]


def option(default: Any, help: str, *, choices: tuple | None = None, domain=None):
    """A dataclass field with a help text, optionally its allowed ``choices`` or its ``domain``:
    a name from :data:`DOMAINS` (``domain="positive"``), a :class:`Range`
    (``domain=Range(0, 180, low_open=True, high_open=True)``) or a :class:`Pattern`.
    The domain of a tuple option applies to each element; None passes an optional one."""
    meta = {"help": help}
    if choices is not None:
        meta["choices"] = tuple(choices)
    if domain is not None:
        meta["domain"] = _domain(domain)
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def accepts(f: dataclasses.Field, type_name: str) -> str:
    """An option's type with what it accepts: ``'float > 0'``, ``"str: one of 'a', 'b'"``."""
    domain = f.metadata.get("domain")
    if "choices" in f.metadata:
        return f"{type_name}: one of {', '.join(map(repr, f.metadata['choices']))}"
    if isinstance(domain, Range):
        each = ", each" if type_name in ("tuple", "list") else ""
        return f"{type_name}{each} {domain.bounds()}"
    if domain is not None:
        return f"{type_name}: {domain.describe()}"
    return type_name


def describe(cls) -> list[tuple[str, str, Any, str]]:
    """(name, type name, default, help) for each field of a config dataclass."""
    hints = typing.get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        rows.append((f.name, _type_name(hints.get(f.name, Any)), default, f.metadata.get("help", "")))
    return rows


def _type_name(tp) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _suggest(key: str, valid) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def coerce(value: Any, tp, key: str, choices: tuple | None = None, domain=None) -> Any:
    """Convert ``value`` (often a string from the command line) to type ``tp``, then check it
    against ``choices`` or ``domain`` (see :func:`option`). A float must be finite unless the
    domain allows NaN and infinities.

    Raises ConfigError naming the key, the value and the expected type or range.
    """
    domain = _domain(domain)
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    try:
        if origin is typing.Union or origin is types.UnionType:  # Optional[X], X | None
            if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
                if type(None) in args:
                    return None
            inner = [a for a in args if a is not type(None)]
            return coerce(value, inner[0], key, choices, domain)
        if tp is bool:
            if isinstance(value, bool):
                out = value
            elif isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
                out = True
            elif isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
                out = False
            else:
                raise ValueError
        elif tp is int:
            if isinstance(value, bool):
                raise ValueError
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            if isinstance(value, str) and "e" in value.lower():
                number = float(value)
                if not number.is_integer():
                    raise ValueError
                out = int(number)
            else:
                out = int(value)
        elif tp is float:
            if isinstance(value, bool):
                raise ValueError
            out = float(value)
        elif tp is str:
            if not isinstance(value, str):
                raise ValueError
            out = value
        elif origin in (tuple, list):
            items = value
            if isinstance(value, str):
                items = [v for v in value.strip("()[]").split(",") if v.strip()]
            elem = args[0] if args else str
            try:  # each element's type here; its domain below, with the element in the message
                out = origin(coerce(v.strip() if isinstance(v, str) else v, elem, key, None,
                                    _ANY) for v in items)
            except ConfigError:
                raise ValueError from None
            if origin is tuple and args and Ellipsis not in args and len(out) != len(args):
                raise ValueError
        else:
            out = value
    except ConfigError:  # from an Optional's inner type: it already names key and value
        raise
    except (ValueError, TypeError, OverflowError):
        raise ConfigError(
            f"bad value for {key!r}: {value!r} is not a valid {_type_name(tp)}") from None
    if choices is not None and out not in choices:
        raise ConfigError(
            f"bad value for {key!r}: {out!r}; expected one of {', '.join(map(repr, choices))}")
    for item in out if isinstance(out, (tuple, list)) else (out,):
        _check_domain(item, key, domain)
    return out


_ANY = Range(nonfinite=True)


def _check_domain(value: Any, key: str, domain) -> None:
    """ConfigError unless ``value`` lies in ``domain``; a float must be finite unless it says."""
    if isinstance(value, float) and not math.isfinite(value) and not isinstance(domain, Range):
        raise ConfigError(f"bad value for {key!r}: {value!r}; expected a finite number")
    if domain is not None and not domain.contains(value):
        integer = isinstance(value, int) and not isinstance(value, bool)
        raise ConfigError(f"bad value for {key!r}: {value!r}; expected {domain.describe(integer)}")


def build(cls, values: Mapping[str, Any] | None, section: str):
    """Instantiate config dataclass ``cls`` from a mapping, type-checking every value.

    Unknown keys raise ConfigError naming them and the valid keys.
    """
    values = dict(values or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in values if k not in fields]
    if unknown:
        k = unknown[0]
        raise ConfigError(
            f"unknown option {section}.{k}{_suggest(k, fields)}; valid options of "
            f"{section!r}: {', '.join(sorted(fields)) or '(none)'}")
    kwargs = {}
    for k, v in values.items():
        kwargs[k] = coerce(v, hints[k], f"{section}.{k}", fields[k].metadata.get("choices"),
                           fields[k].metadata.get("domain"))
    obj = cls(**kwargs)
    # Defaults are checked too: a subclass may narrow choices.
    for name, f in fields.items():
        if name not in kwargs:
            coerce(getattr(obj, name), hints[name], f"{section}.{name}", f.metadata.get("choices"),
                   f.metadata.get("domain"))
    return obj


def parse_sets(pairs: list[str] | None) -> dict[str, dict[str, str]]:
    """Parse ``section.key=value`` strings into ``{section: {key: value}}``."""
    out: dict[str, dict[str, str]] = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise ConfigError(f"bad --set {pair!r}: expected section.key=value, e.g. ppo.learning_rate=3e-4")
        key, value = pair.split("=", 1)
        if "." not in key:
            raise ConfigError(f"bad --set {pair!r}: the key must name its section, e.g. task.{key}")
        section, name = key.split(".", 1)
        out.setdefault(section.strip(), {})[name.strip()] = value.strip()
    return out


def merge(base: dict[str, dict], override: dict[str, dict]) -> dict[str, dict]:
    out = {k: dict(v) for k, v in base.items()}
    for section, kv in override.items():
        out.setdefault(section, {}).update(kv)
    return out
