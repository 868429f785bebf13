"""Model registry: ``create_model(name, config)`` builds any registered model; checkpoints store the name."""
from __future__ import annotations

from typing import Any, Callable

from torch import nn

from ..config import from_dict

_MODELS: dict[str, tuple[type, Callable[[Any], nn.Module]]] = {}


def register_model(name: str, config_cls: type) -> Callable[[Callable[[Any], nn.Module]], Callable[[Any], nn.Module]]:
    """Decorator registering ``builder(config) -> nn.Module`` under ``name``."""

    def deco(builder: Callable[[Any], nn.Module]) -> Callable[[Any], nn.Module]:
        if name in _MODELS:
            raise ValueError(f"model {name!r} registered twice")
        _MODELS[name] = (config_cls, builder)
        return builder

    return deco


def list_models() -> list[str]:
    import nff_vision.domains  # noqa: F401

    return sorted(_MODELS)


def model_config_class(name: str) -> type:
    if name not in _MODELS:
        import nff_vision.domains  # noqa: F401 - registers the domains' models
    if name not in _MODELS:
        raise KeyError(f"unknown model {name!r}; registered models: {list_models()}")
    return _MODELS[name][0]


def create_model(name: str, config: Any | dict | None = None) -> nn.Module:
    """Builds model ``name`` from a config dataclass, a dict of its fields, or the defaults."""
    cls = model_config_class(name)
    if config is None:
        config = cls()
    elif isinstance(config, dict):
        config = from_dict(cls, config, where=f"model {name}")
    model = _MODELS[name][1](config)
    model.model_name, model.config = name, config
    return model
