"""Strict dataclass configs: unknown keys fail loudly, values round-trip through checkpoints."""
from __future__ import annotations

import dataclasses
import typing
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigTypeError(TypeError):
    """A config value of the wrong type, named by its dotted field (what the CLI prints as an error)."""


def from_dict(cls: type[T], data: dict[str, Any], where: str = "config") -> T:
    """Builds dataclass ``cls`` from ``data``; nested dataclass fields are built recursively.

    Raises:
        KeyError: a key of ``data`` is not a field of ``cls`` (the message lists the valid ones).
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)  # resolves postponed annotations, inherited fields included
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise KeyError(f"{where}: unknown key(s) {unknown} for {cls.__name__}; valid keys: {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        ftype = hints.get(name)
        sub = ftype if dataclasses.is_dataclass(ftype) else None
        if sub is not None and isinstance(value, dict):
            value = from_dict(sub, value, where=f"{where}.{name}")
        kwargs[name] = checked(ftype, value, f"{where}.{name}")
    return cls(**kwargs)


BOOLS = {"true": True, "false": False}


def checked(ftype: Any, value: Any, where: str) -> Any:
    """``value`` for a field annotated ``ftype``: a bool field takes a bool (or the text true / false, any
    case: a string is truthy, so "false" would otherwise switch the option on), a float field an int or
    float, an int field an int; other annotations pass unchecked.

    Raises:
        ConfigTypeError: the value does not fit, naming the field and the value.
    """
    if ftype is bool:
        if isinstance(value, str) and value.lower() in BOOLS:
            return BOOLS[value.lower()]
        if not isinstance(value, bool):
            raise ConfigTypeError(f"{where} must be true or false, got {value!r}")
    elif ftype in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (ftype is int and isinstance(value, float)):
            raise ConfigTypeError(f"{where} must be {'an integer' if ftype is int else 'a number'}, got {value!r}")
        return ftype(value)
    return value


def to_dict(cfg: Any) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def config_diff(old: dict[str, Any], new: dict[str, Any], where: str = "") -> str:
    """The keys where two config dicts differ, as ``"key: old -> new"`` joined by ``"; "`` (dotted keys
    for nested configs; a key missing on one side reads ``<absent>``); ``""`` when they are equal."""
    def shown(d: dict[str, Any], k: str) -> str:
        return repr(d[k]) if k in d else "<absent>"

    out = []
    for k in sorted(set(old) | set(new), key=str):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            sub = config_diff(a, b, f"{where}{k}.")
            out += [sub] if sub else []
        elif k not in old or k not in new or a != b:
            out.append(f"{where}{k}: {shown(old, k)} -> {shown(new, k)}")
    return "; ".join(out)


def apply_overrides(cfg: T, overrides: list[str], where: str = "config") -> T:
    """Returns a copy of ``cfg`` with ``key=value`` overrides (dotted keys reach nested configs); errors name
    the key as ``<where>.<key>`` (e.g. ``train.epochs``, as the user typed it).

    Values are parsed as Python literals where possible (``lr=1e-3``, ``method='rk4'`` or ``method=rk4``);
    a bool field also takes ``true`` / ``false`` (``checked``).
    """
    import ast

    data = to_dict(cfg)
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override '{where}.{item}' is not of the form key=value")
        key, raw = item.split("=", 1)
        try:
            value = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            value = raw
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            if p not in node or not isinstance(node[p], dict):
                raise KeyError(f"override '{where}.{item}': {p!r} is not a nested config")
            node = node[p]
        if parts[-1] not in node:
            raise KeyError(f"override '{where}.{item}': unknown key {parts[-1]!r}; valid keys: {sorted(node)}")
        node[parts[-1]] = value
    return from_dict(type(cfg), data, where=where)
