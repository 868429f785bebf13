"""Checkpoints carry everything needed to rebuild a model: registry name, config, weights, history."""
from __future__ import annotations

import dataclasses
import os
import pickle
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..config import to_dict
from ..io import atomic_path, sha256_file
from .parallel import is_main
from .registry import create_model, model_domain


def save_checkpoint(path: str | os.PathLike, model: nn.Module, **extra: Any) -> None:
    """Atomically writes ``model`` (built by ``create_model``) and ``extra`` entries to ``path``.

    In a data-parallel group (``core.parallel``) only rank 0 writes; every rank holds the same weights.
    """
    if not is_main():
        return
    payload = {"model_name": model.model_name, "model_config": to_dict(model.config),
               "state_dict": model.state_dict(), **extra}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:  # weights only: tensors and plain containers; a pickled object or callable is refused, never run
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise ValueError(f"checkpoint {path} holds more than weights and plain data (refused without running "
                         f"any of it): {str(e).splitlines()[0]}") from None
    except Exception as e:  # noqa: BLE001 - re-raised with the file's name
        raise ValueError(f"checkpoint {path} cannot be read ({type(e).__name__}: {e})") from e
    for key in ("model_name", "model_config", "state_dict"):
        if key not in ckpt:
            raise ValueError(f"checkpoint {path} lacks the field {key!r}")
    return ckpt


def fingerprint(path: str | os.PathLike) -> str:
    """The sha256 of a checkpoint file: what planning records keep to name the model that made them."""
    read_checkpoint(path)  # a missing or unreadable file fails here, by name
    return sha256_file(path)


def same_model(record: str, recorded: str | None, now: str) -> None:
    """Refuses to add to ``record`` (a planning record) with another model than the one that started it."""
    if recorded is None:
        raise ValueError(f"{record} does not name the checkpoint that planned it (no fingerprint); plan into a new "
                         f"--out, or add the sha256 of that checkpoint to it if you know which one it was")
    if recorded != now:
        raise ValueError(f"{record} was planned with another checkpoint (sha256 {recorded[:12]}…, this one "
                         f"{now[:12]}…); plan into a new --out")


def load_model(path: str | os.PathLike, device: str | torch.device = "cpu", integrator: Any = None,
               step_size: float | None = None, domain: str | None = None) -> nn.Module:
    """Rebuilds a model from its checkpoint alone (config inside), in eval mode.

    ``integrator`` (an ``IntegratorConfig``) replaces the checkpoint's at test time, e.g. a coarser step for
    cheaper rollouts or a finer one for backward integration; ``step_size`` replaces only the step of the
    checkpoint's (or ``integrator``'s) method. Without ``integrator``, a checkpoint's own test-time integrator
    (``set_test_integrator``) replaces the one it was trained with. A model without an integrator refuses
    either by name. With ``domain``, a checkpoint of another domain's model is refused by name."""
    ckpt = read_checkpoint(path)
    owner = model_domain(ckpt["model_name"])
    if domain is not None and owner not in (None, domain):
        raise ValueError(f"{path}: a checkpoint of {ckpt['model_name']!r}, a model of the {owner} domain; "
                         f"nff {domain} needs one of its own")
    model = create_model(ckpt["model_name"], ckpt["model_config"])
    model.load_state_dict(ckpt["state_dict"])
    if integrator is None:
        integrator = integrator_at_test(ckpt)
    if integrator is not None or step_size is not None:
        if not hasattr(model, "integrator"):
            raise ValueError(f"{path}: {type(model).__name__} is a discrete transition model (one learned step "
                             "per frame); it has no integrator and no integration step to set")
        model.integrator = integrator if integrator is not None else model.integrator
        if step_size is not None:
            model.integrator = dataclasses.replace(model.integrator, step_size=step_size)
    return model.to(device).eval()


def integrator_at_test(ckpt: dict[str, Any]):
    """The ``IntegratorConfig`` a checkpoint is integrated with at test time, or None: the training one."""
    from .integrate import IntegratorConfig

    spec = ckpt.get("test_integrator")
    return None if spec is None else IntegratorConfig(**spec)


def set_test_integrator(src: str | os.PathLike, dst: str | os.PathLike, integrator: Any) -> None:
    """Writes ``src`` to ``dst`` (atomically; the same path is allowed) with ``integrator`` as its test-time
    integrator, or with none (``None``: test as trained). The weights, the model config (whose integrator
    is the one it trained with) and the history are unchanged."""
    ckpt = read_checkpoint(src)
    model = create_model(ckpt["model_name"], ckpt["model_config"])
    if integrator is not None and not hasattr(model, "integrator"):
        raise ValueError(f"{src}: {type(model).__name__} has no integrator to set")
    ckpt.pop("test_integrator", None)
    if integrator is not None:
        ckpt["test_integrator"] = to_dict(integrator)
    with atomic_path(dst) as tmp:
        torch.save(ckpt, tmp)
