import pytest
import torch

from nff_vision.vision.encoder import MaskEncoder, SparseMasks


def shapes(size: int = 96) -> torch.Tensor:
    """A bar, a thin tilted bar, a disc and a jar-like U: the kinds of objects PHYRE scenes hold."""
    yy, xx = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
    m = torch.zeros(4, size, size, dtype=torch.bool)
    m[0, 10:16, 5:80] = True
    m[1] = ((yy - xx).abs() <= 2) & (xx > 20) & (xx < 70)
    m[2] = (yy - 60) ** 2 + (xx - 30) ** 2 <= 12 ** 2
    m[3, 40:80, 60:64] = m[3, 40:80, 84:88] = m[3, 76:80, 60:88] = True
    return m


@pytest.mark.parametrize("training", [True, False])
def test_sparse_and_dense_backends_agree(training):
    torch.manual_seed(0)
    enc = MaskEncoder(backend="sparse").train(training)
    masks = SparseMasks.from_dense(shapes())
    for _ in range(3):  # reused allocator memory must not change the result
        junk = torch.randn(1000, 1000) * 1e6
        del junk
        sparse, dense = enc(masks, "sparse"), enc(masks, "dense")
        torch.testing.assert_close(sparse, dense, rtol=1e-5, atol=1e-6)
    assert sparse.shape == (4, enc.out_dim) and sparse.abs().max() > 0
    torch.testing.assert_close(sparse, dense, rtol=1e-5, atol=1e-6)
    # and the gradients with respect to the shared weights
    g_sparse = torch.autograd.grad(sparse.square().sum(), list(enc.parameters()))
    g_dense = torch.autograd.grad(enc(masks, "dense").square().sum(), list(enc.parameters()))
    for a, b in zip(g_sparse, g_dense):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.skipif(not torch.cuda.is_available(),
                    reason="spconv 2.3.8's CPU kernels return call-dependent wrong values (see vision/encoder.py)")
def test_spconv_backend_agrees_on_cuda():
    enc = MaskEncoder(backend="spconv").cuda()
    masks = SparseMasks.from_dense(shapes().cuda())
    torch.testing.assert_close(enc(masks, "spconv"), enc(masks, "dense"), rtol=1e-4, atol=1e-5)


def test_embedding_is_translation_invariant_on_the_stride_grid():
    enc = MaskEncoder(backend="dense")
    m = torch.nn.functional.pad(shapes(), (0, 32, 0, 32))  # room to move without leaving the canvas
    shifted = torch.roll(m, shifts=(16, 16), dims=(1, 2))  # 16 = 2^4, the encoder's total stride
    a, b = enc(SparseMasks.from_dense(m)), enc(SparseMasks.from_dense(shifted))
    torch.testing.assert_close(a, b)
    assert not torch.allclose(a[0], a[2])  # different shapes, different embeddings


def test_bad_masks_are_rejected():
    with pytest.raises(ValueError, match=r"\[B, H, W\]"):
        SparseMasks.from_dense(torch.zeros(4, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="backend"):
        MaskEncoder(backend="gpu")
