"""nff_vision: Neural Force Fields — learn forces from a few trajectories, integrate them to predict and plan."""
from .core import (DeepONetField, IntegratorConfig, LearnedSimulator, TrainConfig, Trajectories, create_model,
                   fit, list_models, odeint, summarize, trajectory_metrics)
from .core.checkpoint import load_model, save_checkpoint
from . import domains as _domains  # noqa: E402,F401 - the package assembled: every domain's models and baselines

__version__ = "0.1.0"
__all__ = ["DeepONetField", "IntegratorConfig", "LearnedSimulator", "TrainConfig", "Trajectories", "create_model",
           "fit", "list_models", "odeint", "summarize", "trajectory_metrics", "load_model", "save_checkpoint"]
