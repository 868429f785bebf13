"""Small hand-made PHYRE scenes (a bar, balls) over an untrained vision NFF: the physics tests' scenes and
``scripts/studies/phyre_rigid_contact.py``'s."""
import numpy as np
import torch

from nff_vision.core.registry import create_model
from nff_vision.domains.phyre.masks import ObjectShapes, rasterize
from nff_vision.domains.phyre.states import SCENE, BankBuilder

BAR_Y = 80.0  # px, the bar's centre; it is 8 px thick and 120 px long
GRAY, BLACK = 5, 6


def disc(builder: BankBuilder, r: float) -> int:
    shapes = ObjectShapes(np.zeros((0, 2)), np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(1, np.int64),
                          np.array([r]))
    mask = rasterize(shapes, np.array([[[128.0, 128.0, 0.0]]]))[0, 0]
    return builder.add(("ball", r), mask, np.array([128.0, 128.0]), r)


def bar(builder: BankBuilder, length: float = 120.0, thickness: float = 8.0) -> int:
    """A level bar ``length`` × ``thickness`` px in the bank."""
    half = np.array([length, thickness]) / 2
    shapes = ObjectShapes(np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], float) * half, np.array([0, 4]),
                          np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0))
    mask = rasterize(shapes, np.array([[[128.0, BAR_Y, 0.0]]]))[0, 0]
    rows, cols = np.nonzero(mask)
    return builder.add(("bar", length, thickness), mask, np.array([cols.mean() + 0.5, rows.mean() + 0.5]))


def scene(objects: list[tuple[int, int, float, float]], project: bool = True, **model_cfg):
    """A model (untrained: its contact forces are ~0.1 scene units / s², far below gravity) over objects
    ``(kind, colour, x px, y px)`` (kind: "bar" 120 × 8 px, "short bar" 60 × 8, "line" 200 × 3, or a disc's
    radius 10.0 or 20.0), its context and ``q0`` [1, N, 3]; ``model_cfg`` adds to its config."""
    builder = BankBuilder()
    ids = {"bar": bar(builder), 10.0: disc(builder, 10.0), 20.0: disc(builder, 20.0),
           "short bar": bar(builder, 60.0), "line": bar(builder, 200.0, 3.0)}
    model = create_model("phyre_nff", {"project_contacts": project, "friction": "coulomb", "accel_max": 100.0,
                                       "integrator": {"method": "verlet", "step_size": 0.05}, **model_cfg})
    model.attach(builder.build())
    q0 = torch.tensor([[[x / SCENE, y / SCENE, 0.0] for _, _, x, y in objects]])
    ctx = {"obj_id": torch.tensor([[ids[k] for k, _, _, _ in objects]]),
           "color": torch.tensor([[c for _, c, _, _ in objects]]), "theta0": torch.zeros(1, len(objects)),
           "movable": torch.tensor([[float(c != BLACK) for _, c, _, _ in objects]])}
    return model, q0, ctx


def silent(model):
    """The model with its network's contact terms switched off (no repulsion, friction or free torque):
    what remains is gravity and the hard contacts, a rigid-body engine."""
    with torch.no_grad():
        model.force.field.out.weight.zero_()
        model.force.field.out.bias.fill_(0.0)
        model.force.field.out.bias[0] = -40.0  # softplus(-40): no repulsion
    return model
