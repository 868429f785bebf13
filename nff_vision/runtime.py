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
