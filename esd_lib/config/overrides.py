"""Dotted overrides ("score.lam=1") applied to the nested, frozen settings classes."""
from __future__ import annotations

import dataclasses
import json
import typing

from esd_lib.config.checks import ConfigError, require


def override_list(overrides) -> list:
    """``overrides`` as a list: a list or tuple as it is, None as none, and a string as one override
    ("score.lam=1") or, when it starts with "[", as a JSON list of them (papermill's
    ``-p overrides '["score.lam=1"]'`` passes the list as a string); ConfigError for anything else."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        text = overrides.strip()
        if not text.startswith("["):
            return [text] if text else []
        try:
            items = json.loads(text)
        except json.JSONDecodeError as err:
            raise ConfigError(f"overrides {overrides!r} starts with '[' but is not a JSON list of strings "
                              f"({err.msg}), e.g. '[\"score.lam=1\", \"il.epochs=4\"]'") from None
        require(all(isinstance(i, str) for i in items),
                 f"overrides {overrides!r} must be a JSON list of strings like \"score.lam=1\"")
        return items
    require(isinstance(overrides, (list, tuple)),
             f"overrides must be a list of key=value strings, got {type(overrides).__name__} {overrides!r}")
    return list(overrides)


def set_value(obj, key: str, text: str, prefix: str = ""):
    """A copy of the (nested) dataclass ``obj`` with the dotted ``key`` set from the string ``text``."""
    head, _, rest = key.partition(".")
    full = prefix + head
    fields = {f.name: f for f in dataclasses.fields(obj)}
    if head not in fields:
        where = f"{prefix.rstrip('.')} ({type(obj).__name__})" if prefix else type(obj).__name__
        raise ConfigError(f"unknown setting {prefix + key!r}: {where} has {', '.join(fields)}")
    current = getattr(obj, head)
    if rest:
        require(dataclasses.is_dataclass(current), f"{full} is not a group of settings; cannot set {prefix + key!r}")
        new = set_value(current, rest, text, full + ".")
    else:
        if dataclasses.is_dataclass(current):
            raise ConfigError(f"{full} is a group of settings: set one of its fields, "
                              f"e.g. {full}.{dataclasses.fields(current)[0].name}=...")
        new = parse_value(typing.get_type_hints(type(obj))[head], text, full)
    try:
        return dataclasses.replace(obj, **{head: new})
    except ConfigError as err:
        if rest:
            raise  # already names the key
        raise ConfigError(f"bad value {full}={text!r}: {err}") from None
    except ValueError as err:  # a settings class outside this module (Camera) checks itself
        raise ConfigError(f"bad value {full}={text!r}: {err}") from None


_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def parse_value(hint, text: str, name: str):
    """``text`` converted to the type ``hint`` (int, float, bool, str, X | None, tuple[int, ...])."""
    args = typing.get_args(hint)
    if type(None) in args:
        if text.lower() in ("none", "null", ""):
            return None
        hint = next(a for a in args if a is not type(None))
    origin = typing.get_origin(hint)
    try:
        if hint is bool:
            require(text.lower() in _TRUE + _FALSE, f"{name} must be true or false, got {text!r}")
            return text.lower() in _TRUE
        if hint is int:
            return int(text)
        if hint is float:
            return float(text)
        if hint is str:
            return text
        if origin is tuple and typing.get_args(hint)[:1] == (int,):
            return tuple(int(t) for t in text.replace(" ", "").split(",") if t)
    except ValueError:
        raise ConfigError(f"{name} must be {getattr(hint, '__name__', hint)}, got {text!r}") from None
    raise ConfigError(f"{name} cannot be set from the command line (type {hint})")
