"""Makes the CPU-only spconv 2.3.8 wheel usable on machines without CUDA.

spconv's autograd functions ask ``get_current_stream()`` for a CUDA stream (through ``torch.cuda``) even
for CPU tensors, which fails where CUDA is unavailable. On such machines both references to that function
(``spconv.pytorch.cppcore`` and the copy imported into ``spconv.pytorch.ops``) are replaced by one that
returns 0, the null stream. With CUDA present nothing is changed.
"""
from __future__ import annotations

import torch

_PATCHED = False


def _null_stream() -> int:
    return 0


def apply() -> bool:
    """Patches spconv if needed; returns True when the shim is active. Safe to call repeatedly."""
    global _PATCHED
    if torch.cuda.is_available():
        return False
    if not _PATCHED:
        import spconv.pytorch.cppcore as cppcore
        import spconv.pytorch.ops as ops

        cppcore.get_current_stream = _null_stream
        ops.get_current_stream = _null_stream
        _PATCHED = True
    return True


def import_spconv():
    """``spconv.pytorch`` with the shim applied."""
    apply()
    import spconv.pytorch as spconv

    return spconv
