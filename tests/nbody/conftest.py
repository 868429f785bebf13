"""Small real-REBOUND datasets and one briefly trained model, shared by the N-body tests."""
import pytest

from nff_vision.domains.nbody.api import ExperimentConfig, train
from nff_vision.domains.nbody.generate import generate
from nff_vision.core.train import TrainConfig

SMALL_MODEL = {"hidden": 64, "layers": 3, "integrator": {"method": "verlet", "step_size": 0.1}}


@pytest.fixture(scope="session")
def nbody_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("nbody")
    generate(out, ["train", "val"], workers=1, scale=0.3, progress=False)
    generate(out, ["within", "cross"], workers=1, scale=0.1, progress=False)
    return out


@pytest.fixture(scope="session")
def trained(nbody_data, tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    exp = ExperimentConfig(model_config=SMALL_MODEL,
                           train=TrainConfig(epochs=60, batch_size=256, lr=2e-3, lr_min=1e-5, grad_clip=1.0,
                                             checkpoint_every=20, seed=0))
    return train(nbody_data, run, exp, progress=False)
