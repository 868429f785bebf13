"""Strict configs: the diff that plan errors quote."""
import dataclasses

from nff_vision.config import config_diff, to_dict


@dataclasses.dataclass
class Inner:
    lr: float = 1e-3
    steps: int = 10


@dataclasses.dataclass
class Outer:
    name: str = "a"
    inner: Inner = dataclasses.field(default_factory=Inner)


def test_config_diff_names_every_changed_key_with_both_values():
    a, b = to_dict(Outer()), to_dict(Outer(name="b", inner=Inner(steps=20)))
    assert config_diff(a, a) == ""
    assert config_diff(a, b) == "inner.steps: 10 -> 20; name: 'a' -> 'b'"
    assert config_diff({"x": 1}, {}) == "x: 1 -> <absent>" and config_diff({}, {"x": None}) == "x: <absent> -> None"
