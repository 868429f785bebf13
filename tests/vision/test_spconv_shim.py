import torch

from nff_vision.vision.spconv_shim import apply, import_spconv


def test_sparse_conv_forward_and_backward_on_cpu():
    spconv = import_spconv()
    assert apply() == (not torch.cuda.is_available())
    torch.manual_seed(0)
    dense = torch.zeros(1, 1, 16, 16)
    dense[0, 0, 4:9, 5:11] = 1.0  # a rectangular mask
    idx = dense[0, 0].nonzero().int()
    indices = torch.cat([torch.zeros(len(idx), 1, dtype=torch.int32), idx], 1)
    x = spconv.SparseConvTensor(torch.ones(len(idx), 1, requires_grad=True), indices, [16, 16], 1)
    net = spconv.SparseSequential(spconv.SubMConv2d(1, 4, 3, indice_key="s1"), torch.nn.ReLU(),
                                  spconv.SparseConv2d(4, 8, 3, stride=2))
    y = net(x)
    y.features.sum().backward()
    assert y.features.shape[1] == 8 and torch.isfinite(y.features).all()
    assert net[0].weight.grad is not None and net[0].weight.grad.abs().sum() > 0
    # a submanifold conv keeps the active set: output sites are exactly the mask's pixels
    sub = spconv.SubMConv2d(1, 2, 3)(x)
    assert torch.equal(sub.indices, x.indices)
