"""Strict configs: the diff that plan errors quote; overrides and field types."""
import dataclasses

import pytest

from nff_vision.config import apply_overrides, config_diff, from_dict, to_dict


@dataclasses.dataclass
class Inner:
    lr: float = 1e-3
    steps: int = 10
    fast: bool = False


@dataclasses.dataclass
class Outer:
    name: str = "a"
    inner: Inner = dataclasses.field(default_factory=Inner)


def test_config_diff_names_every_changed_key_with_both_values():
    a, b = to_dict(Outer()), to_dict(Outer(name="b", inner=Inner(steps=20)))
    assert config_diff(a, a) == ""
    assert config_diff(a, b) == "inner.steps: 10 -> 20; name: 'a' -> 'b'"
    assert config_diff({"x": 1}, {}) == "x: 1 -> <absent>" and config_diff({}, {"x": None}) == "x: <absent> -> None"


def test_overrides_take_true_and_false_and_wrong_types_fail_by_name():
    # "false" used to stay a (truthy) string and switch the option on
    assert apply_overrides(Outer(), ["inner.fast=false"]).inner.fast is False
    assert apply_overrides(Outer(), ["inner.fast=TRUE"]).inner.fast is True
    assert apply_overrides(Outer(), ["inner.fast=True", "inner.lr=1"]).inner == Inner(lr=1.0, steps=10, fast=True)
    assert isinstance(apply_overrides(Outer(), ["inner.lr=1"]).inner.lr, float)
    with pytest.raises(TypeError, match="inner.fast must be true or false, got 'yes'"):
        apply_overrides(Outer(), ["inner.fast=yes"])
    with pytest.raises(TypeError, match="inner.steps must be an integer, got 2.5"):
        apply_overrides(Outer(), ["inner.steps=2.5"])
    with pytest.raises(TypeError, match="config.inner.lr must be a number, got 'fast'"):
        from_dict(Outer, {"inner": {"lr": "fast"}})
    assert from_dict(Outer, {"inner": {"fast": "false"}}).inner.fast is False  # files written before the fix
