"""Model registry: ``create_model(name, config)`` builds any registered model; checkpoints store the name.

Passive: it imports nothing of the domains. The package, where it is assembled (``nff_vision/__init__.py``),
hands it a loader of the domains (``add_loader``), run once at the first lookup, so that importing the library
stays cheap and every model is there when one is asked for."""
from __future__ import annotations

from typing import Any, Callable

from torch import nn

from ..config import from_dict

_MODELS: dict[str, tuple[type, Callable[[Any], nn.Module], str | None]] = {}
_LOADERS: list[Callable[[], Any]] = []


def add_loader(load: Callable[[], Any]) -> None:
    """``load()`` registers models (and augmentations); it runs once, at the first lookup."""
    _LOADERS.append(load)


def load_registered() -> None:
    """Runs the loaders not yet run."""
    while _LOADERS:
        _LOADERS.pop(0)()


def register_model(name: str, config_cls: type,
                   domain: str | None = None) -> Callable[[Callable[[Any], nn.Module]], Callable[[Any], nn.Module]]:
    """Decorator registering ``builder(config) -> nn.Module`` under ``name``; ``domain`` names the one domain
    whose data the model reads (None: a baseline any state-based domain may train)."""

    def deco(builder: Callable[[Any], nn.Module]) -> Callable[[Any], nn.Module]:
        if name in _MODELS:
            raise ValueError(f"model {name!r} registered twice")
        _MODELS[name] = (config_cls, builder, domain)
        return builder

    return deco


def list_models() -> list[str]:
    load_registered()
    return sorted(_MODELS)


def model_config_class(name: str) -> type:
    load_registered()
    if name not in _MODELS:
        raise KeyError(f"unknown model {name!r}; registered models: {list_models()}")
    return _MODELS[name][0]


def model_domain(name: str) -> str | None:
    """The domain model ``name`` belongs to, or None for a baseline shared by the domains."""
    model_config_class(name)  # names an unknown one
    return _MODELS[name][2]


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
