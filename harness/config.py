"""Typed configuration: dataclasses whose fields carry their own help text.

Every configurable thing (a task, an algorithm, a backend, the run itself) has
a dataclass ``Config`` whose fields are declared with :func:`option`, so the
CLI's ``--help``, the README and error messages all come from one place
(CleanRL's ``Args``). ``--set section.key=value`` overrides are parsed and
type-checked here; unknown keys are errors that name the valid ones (VMAS's
``check_kwargs_consumed``).

Nothing here knows about tasks or algorithms in particular.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from typing import Any, Mapping


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message says which and why."""


def option(default: Any, help: str, *, choices: tuple | None = None):
    """A dataclass field with a help text (and optionally allowed choices)."""
    meta = {"help": help}
    if choices is not None:
        meta["choices"] = tuple(choices)
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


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


def coerce(value: Any, tp, key: str, choices: tuple | None = None) -> Any:
    """Convert ``value`` (often a string from the command line) to type ``tp``.

    Raises ConfigError naming the key, the value and the expected type.
    """
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    try:
        if origin is typing.Union or origin is types.UnionType:  # Optional[X], X | None
            if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
                if type(None) in args:
                    return None
            inner = [a for a in args if a is not type(None)]
            return coerce(value, inner[0], key, choices)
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
            out = int(float(value)) if isinstance(value, str) and "e" in value.lower() else int(value)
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
            out = origin(coerce(v.strip() if isinstance(v, str) else v, elem, key) for v in items)
        else:
            out = value
    except (ValueError, TypeError):
        raise ConfigError(
            f"bad value for {key!r}: {value!r} is not a valid {_type_name(tp)}") from None
    if choices is not None and out not in choices:
        raise ConfigError(
            f"bad value for {key!r}: {out!r}; expected one of {', '.join(map(repr, choices))}")
    return out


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
        kwargs[k] = coerce(v, hints[k], f"{section}.{k}", fields[k].metadata.get("choices"))
    obj = cls(**kwargs)
    # Defaults are checked too: a subclass may narrow choices.
    for name, f in fields.items():
        ch = f.metadata.get("choices")
        if ch is not None and getattr(obj, name) not in ch:
            raise ConfigError(f"bad value for {section}.{name}: {getattr(obj, name)!r}; "
                              f"expected one of {', '.join(map(repr, ch))}")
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
