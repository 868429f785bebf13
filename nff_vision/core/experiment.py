"""Experiment configs: a registered model, its config and the trainer's config, read from JSON."""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import TypeVar

from ..config import apply_overrides, from_dict, to_dict
from .integrate import IntegratorConfig
from .registry import model_config_class
from .train import TrainConfig

E = TypeVar("E", bound="Experiment")


@dataclasses.dataclass
class Experiment:
    """Base of the domains' experiment configs (each sets its default ``model`` and trainer settings)."""

    model: str = ""
    model_config: dict = dataclasses.field(default_factory=dict)
    train: TrainConfig = dataclasses.field(default_factory=TrainConfig)
    # the integrator the trained model is evaluated and planned with, when not the one it trains with
    # (``"adaptive:1e-6"``, ``"verlet:0.02"``; "" = the model config's); kept in the final checkpoint
    test_integrator: str = ""

    def __post_init__(self) -> None:
        if self.test_integrator:
            IntegratorConfig.parse(self.test_integrator)  # a bad spec fails here, named

    def checkpoint_fields(self) -> dict:
        """What the final checkpoint keeps of this experiment besides the model and trainer configs."""
        if not self.test_integrator:
            return {}
        return {"test_integrator": to_dict(IntegratorConfig.parse(self.test_integrator))}


SECTIONS = ("model.", "train.", "experiment.")  # what an override names: the model's, the trainer's or the
# experiment's own fields (``experiment.val_tasks=1``)


def read_experiment(cls: type[E], path: str | os.PathLike | None, overrides: list[str] = ()) -> E:
    """Reads an experiment JSON (unknown keys fail) and applies ``train.x=...`` / ``model.x=...`` /
    ``experiment.x=...`` overrides."""
    exp = cls()
    if path is not None:
        exp = from_dict(cls, json.loads(Path(path).read_text()), where=str(path))
    bad = [o for o in overrides if not o.startswith(SECTIONS)]
    if bad:
        raise ValueError(f"overrides must start with one of {SECTIONS}: {bad}")
    part = lambda sec: [o[len(sec):] for o in overrides if o.startswith(sec)]  # noqa: E731
    nested = [o for o in part("experiment.") if o.split("=", 1)[0].split(".")[0] in ("model", "model_config", "train")]
    if nested:
        raise ValueError(f"experiment.{nested[0]}: set the model's and the trainer's fields as model.KEY / train.KEY")
    exp = apply_overrides(exp, part("experiment."), where="experiment")
    mcfg = from_dict(model_config_class(exp.model), exp.model_config, where=f"{path}: model_config")
    mcfg = apply_overrides(mcfg, part("model."), where="model")
    return dataclasses.replace(exp, model_config=to_dict(mcfg),
                               train=apply_overrides(exp.train, part("train."), where="train"))
