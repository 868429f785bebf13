"""Process-wide settings every entry point (CLI, scripts) applies before any work."""
from __future__ import annotations

import torch


def configure() -> None:
    """Flushes float32 values below the normal range (~1e-38) to zero.

    Multiply-adds on such denormal numbers cost CPUs up to ~20x: scoring 100 I-PHYRE candidates with a trained
    Interaction Network took 21.6 s with them and 0.93 s without (2026-12-14, this machine). Nothing any model
    here computes depends on values that small.
    """
    torch.set_flush_denormal(True)


def device(spec: str | torch.device) -> torch.device:
    """The torch device ``spec`` names (``cpu``, ``cuda``, ``cuda:1``), checked to exist on this machine;
    a bad or absent device is a ``ValueError`` naming it."""
    try:
        dev = torch.device(spec)
    except RuntimeError as e:
        raise ValueError(f"device {spec!r} is not a torch device (e.g. cpu, cuda, cuda:1)") from e
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {spec!r}: CUDA is not available on this machine (use cpu)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"device {spec!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type != "cpu":
        raise ValueError(f"device {spec!r}: only cpu and cuda are supported")
    return dev


def model_device(model: torch.nn.Module) -> torch.device:
    """The device a model's parameters live on (cpu for a model without parameters)."""
    p = next(model.parameters(), None)
    return p.device if p is not None else torch.device("cpu")
