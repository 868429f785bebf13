"""Object-mask encoder: strided 3×3 convolutions over each object's mask, pooled to one embedding.

The paper encodes PHYRE masks with sparse convolutions (four layers, 16/32/32/32 channels). Masks are
mostly empty, so the layers run on occupied sites only. Three backends share the same weights and give
the same embedding (tests/vision/test_encoder.py):

- ``"spconv"``: spconv's ``SparseConv2d`` kernels (the default with CUDA). On CPU, spconv 2.3.8's
  gather-GEMM-scatter path returns wrong values that change from call to call when the allocator hands
  it reused memory (its index pairs are right; reproduced here), so it is not the CPU default.
- ``"sparse"``: the same sparse convolution in plain torch — every kernel tap is one gather, one matmul
  and one ``index_add`` over the active input/output site pairs (the default on CPU).
- ``"dense"``: ordinary ``conv2d`` on the full canvas, each layer masked to the sites a sparse
  convolution makes active; needs neither spconv nor sparsity, for checks and odd platforms.

Input: ``SparseMasks`` — occupied pixel coordinates ``[P, 3]`` = (object, row, col) on a canvas of
``shape`` (H, W). Output: ``[B, 2 * C]`` mean and max of the last layer's features over its active sites.
"""
from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn.functional as F
from torch import nn


@dataclasses.dataclass
class SparseMasks:
    """Occupied pixels of B object masks: ``coords`` ``[P, 3]`` int (object, row, col), canvas ``shape``."""

    coords: torch.Tensor
    batch_size: int
    shape: tuple[int, int]

    @classmethod
    def from_dense(cls, masks: torch.Tensor) -> "SparseMasks":
        """From ``[B, H, W]`` bool masks."""
        if masks.dim() != 3:
            raise ValueError(f"masks must be [B, H, W], got {tuple(masks.shape)}")
        return cls(masks.nonzero().int().contiguous(), masks.shape[0], tuple(masks.shape[1:]))

    def to_dense(self) -> torch.Tensor:
        out = torch.zeros((self.batch_size, 1) + tuple(self.shape), device=self.coords.device)
        c = self.coords.long()
        out[c[:, 0], 0, c[:, 1], c[:, 2]] = 1.0
        return out

    def counts(self) -> torch.Tensor:
        """Occupied pixels per object ``[B]``."""
        return torch.bincount(self.coords[:, 0].long(), minlength=self.batch_size)


def spconv_available() -> bool:
    try:
        from .spconv_shim import import_spconv

        import_spconv()
        return True
    except ImportError:
        return False


def sparse_conv(coords: torch.Tensor, feats: torch.Tensor, shape: tuple[int, int], batch_size: int,
                weight: torch.Tensor, bias: torch.Tensor, stride: int = 2,
                padding: int = 1) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
    """Sparse 2-D convolution (cross-correlation, like ``conv2d``) over active sites.

    Args:
        coords: ``[P, 3]`` (batch, row, col) of the active input sites; feats: ``[P, Cin]``.
        weight: ``[Cout, Cin, k, k]``; bias: ``[Cout]``.

    Returns:
        Output coords ``[Q, 3]``, features ``[Q, Cout]`` and shape: an output site is active when any
        input site lies under its kernel, exactly as spconv's ``SparseConv2d``.
    """
    k = weight.shape[-1]
    H, W = shape
    Ho, Wo = (H + 2 * padding - k) // stride + 1, (W + 2 * padding - k) // stride + 1
    b, y, x = coords.long().unbind(1)
    taps, keys = [], []
    for ky in range(k):
        for kx in range(k):
            oy, ox = y + padding - ky, x + padding - kx  # input = out * stride - padding + tap
            ok = (oy % stride == 0) & (ox % stride == 0)
            oy, ox = oy // stride, ox // stride
            ok &= (oy >= 0) & (oy < Ho) & (ox >= 0) & (ox < Wo)
            src = ok.nonzero().squeeze(1)
            taps.append((ky, kx, src))
            keys.append((b[src] * Ho + oy[src]) * Wo + ox[src])
    unique, inverse = torch.unique(torch.cat(keys), return_inverse=True)
    out = feats.new_zeros(len(unique), weight.shape[0])
    start = 0
    for (ky, kx, src), key in zip(taps, keys):
        n = len(key)
        if n:
            out.index_add_(0, inverse[start:start + n], (feats[src] @ weight[:, :, ky, kx].T).to(out.dtype))
        start += n
    out = out + bias
    out_coords = torch.stack([unique // (Ho * Wo), (unique // Wo) % Ho, unique % Wo], 1).int()
    return out_coords, out, (Ho, Wo)


class MaskEncoder(nn.Module):
    """Strided conv layers + ReLU over a mask, mean- and max-pooled over active sites.

    Args:
        channels: output channels per layer (paper: 16, 32, 32, 32).
        stride: stride of every layer (each halves the resolution, widening the receptive field).
        backend: ``"spconv"``, ``"sparse"`` (torch), ``"dense"``, or ``"auto"`` (spconv with CUDA, else sparse).
    """

    def __init__(self, channels: tuple[int, ...] = (16, 32, 32, 32), stride: int = 2, backend: str = "auto"):
        super().__init__()
        if backend not in ("auto", "spconv", "sparse", "dense"):
            raise ValueError(f"backend must be 'auto', 'spconv', 'sparse' or 'dense', got {backend!r}")
        if backend == "auto":
            backend = "spconv" if torch.cuda.is_available() and spconv_available() else "sparse"
        self.backend, self.stride, self.channels = backend, stride, tuple(channels)
        dims = (1,) + self.channels
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for cin, cout in zip(dims[:-1], dims[1:]):
            w = torch.empty(cout, cin, 3, 3)
            nn.init.kaiming_uniform_(w, a=math.sqrt(5))
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(cout)))
        self._sparse_layers = None

    @property
    def out_dim(self) -> int:
        return 2 * self.channels[-1]

    def forward(self, masks: SparseMasks, backend: str | None = None) -> torch.Tensor:
        backend = backend or self.backend
        if masks.batch_size == 0:
            return self.weights[0].new_zeros(0, self.out_dim)
        run = {"spconv": self._spconv, "sparse": self._sparse, "dense": self._dense}[backend]
        return run(masks)

    @staticmethod
    def _pool(owner: torch.Tensor, feats: torch.Tensor, batch_size: int) -> torch.Tensor:
        """Mean and max of ``feats`` ``[Q, C]`` per object (features are ReLU outputs, so 0 starts the max)."""
        C = feats.shape[1]
        total = feats.new_zeros(batch_size, C).index_add_(0, owner, feats)
        n = torch.bincount(owner, minlength=batch_size).clamp(min=1)[:, None]
        peak = feats.new_zeros(batch_size, C).scatter_reduce(0, owner[:, None].expand(-1, C), feats, "amax",
                                                             include_self=True)
        return torch.cat([total / n, peak], 1)

    def _sparse(self, masks: SparseMasks) -> torch.Tensor:
        coords, shape = masks.coords, masks.shape
        x = torch.ones(len(coords), 1, dtype=self.weights[0].dtype, device=coords.device)
        for w, b in zip(self.weights, self.biases):
            coords, x, shape = sparse_conv(coords, x, shape, masks.batch_size, w, b, self.stride)
            x = F.relu(x)
        return self._pool(coords[:, 0].long(), x, masks.batch_size)

    def _dense(self, masks: SparseMasks) -> torch.Tensor:
        x = masks.to_dense().to(self.weights[0].dtype)
        occ = x
        for w, b in zip(self.weights, self.biases):
            occ = F.max_pool2d(occ, 3, self.stride, 1)  # sites a sparse conv would make active
            x = F.relu(F.conv2d(x, w, b, self.stride, 1)) * occ
        n = occ.sum((2, 3)).clamp(min=1)  # [B, 1]
        mean = x.sum((2, 3)) / n
        peak = x.amax((2, 3))  # ReLU outputs >= 0 and inactive sites are 0: the max over active sites
        return torch.cat([mean, peak], 1)

    def _spconv(self, masks: SparseMasks) -> torch.Tensor:
        from .spconv_shim import import_spconv

        spconv = import_spconv()
        if self._sparse_layers is None:  # spconv modules for their index bookkeeping; weights stay ours
            dims = (1,) + self.channels
            self._sparse_layers = [spconv.SparseConv2d(a, b, 3, stride=self.stride, padding=1)
                                   for a, b in zip(dims[:-1], dims[1:])]
        feats = torch.ones(len(masks.coords), 1, dtype=self.weights[0].dtype, device=masks.coords.device)
        # spconv reads the index memory directly: it must be contiguous int32 (nonzero() is not)
        x = spconv.SparseConvTensor(feats, masks.coords.int().contiguous(), list(masks.shape), masks.batch_size)
        for layer, w, b in zip(self._sparse_layers, self.weights, self.biases):
            # training=True always: spconv on CPU only adds the bias outside its kernel in that mode
            x = layer._conv_forward(True, x, w.permute(0, 2, 3, 1).contiguous(), b)
            x = x.replace_feature(F.relu(x.features))
        return self._pool(x.indices[:, 0].long(), x.features, masks.batch_size)
