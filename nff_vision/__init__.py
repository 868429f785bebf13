"""nff_vision: Neural Force Fields — learn forces from a few trajectories, integrate them to predict and plan."""
from .core import (DeepONetField, IntegratorConfig, LearnedSimulator, TrainConfig, Trajectories, create_model,
                   fit, list_models, odeint, summarize, trajectory_metrics)
from .core.checkpoint import load_model, save_checkpoint
from .core.registry import add_loader as _add_loader

_add_loader(lambda: __import__("nff_vision.domains"))  # every domain's models and baselines, at the first lookup

__version__ = "0.1.0"
__all__ = ["DeepONetField", "IntegratorConfig", "LearnedSimulator", "TrainConfig", "Trajectories", "create_model",
           "fit", "list_models", "odeint", "summarize", "trajectory_metrics", "load_model", "save_checkpoint"]
