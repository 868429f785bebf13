"""The force-field picture (Fig. 3(a)): finite differences of the real simulator and of the model."""
import numpy as np
import torch

from nff_vision.core.registry import create_model
from nff_vision.domains.phyre import field
from nff_vision.domains.phyre.bridge import PhyreWorker
from nff_vision.domains.phyre.model import PhyreNFFConfig

TASK = "00002:197"  # a bar over the floor, a green ball at the top: free fall almost everywhere


def test_true_field_is_gravity_in_free_space_and_learned_field_of_a_contact_free_model_too(tmp_path):
    actions = field.grid_actions(16, 0.2)
    cfg = PhyreNFFConfig(hidden=16)
    model = create_model("phyre_nff", cfg).eval()
    with torch.no_grad():
        model.force.field.out.bias[0] = -60.0  # softplus ≈ 0: no normal force
        model.force.field.out.weight.zero_()
        model.force.field.out.bias[1:] = 0.0
    with PhyreWorker() as w:
        true, valid = field.true_field(w, TASK, actions)
        learned = field.learned_field(model, w, TASK, actions, valid)
        _, scenes, _ = w.init([TASK])
    assert 100 < valid.sum() < len(actions)  # some placements overlap the bar or the green ball
    assert np.isnan(true[~valid]).all() and np.isnan(learned[~valid]).all()
    g = 0.234 * 256  # phyre's free fall, px/s² (tests/phyre/test_model.py measures it)
    free = valid & (actions[:, 1] > 0.15)  # off the floor
    down = true[free, 1]
    assert (np.abs(down + g) < 1.5).mean() > 0.6  # most free placements fall at g
    assert (np.abs(true[free, 0]) < 1e-6).mean() > 0.6
    np.testing.assert_allclose(learned[valid], np.tile([0.0, cfg.gravity * 256], (valid.sum(), 1)), atol=1e-2)
    agree = field.agreement(true[valid], learned[valid])
    assert agree["cosine"] > 0.5
    out = tmp_path / "field.png"
    field.plot_fields(out, [{"task": TASK, "image": scenes[0], "true": true, "learned": learned}], 16)
    assert out.stat().st_size > 10_000


def test_field_cli_writes_picture_and_agreement(tmp_path, capsys):
    import json

    from nff_vision.cli.main import main
    from nff_vision.core.checkpoint import save_checkpoint

    ckpt = tmp_path / "m.pt"
    save_checkpoint(ckpt, create_model("phyre_nff", PhyreNFFConfig(hidden=16)))
    out, js = tmp_path / "f.png", tmp_path / "f.json"
    assert main(["phyre", "field", "--ckpt", str(ckpt), "--tasks", TASK, "--grid", "8", "--out", str(out),
                 "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    assert rep["grid"] == 8 and 0 < rep["tasks"][TASK]["valid_points"] < 64
    assert len(rep["fields"][TASK]["true"]) == 64 and out.stat().st_size > 5_000
    assert None in sum(rep["fields"][TASK]["learned"], [])  # invalid placements are null, not NaN
    assert main(["phyre", "field", "--ckpt", str(ckpt), "--tasks", "99999:000", "--grid", "4",
                 "--out", str(out)]) == 2  # an unknown task is a clear error, not a traceback
