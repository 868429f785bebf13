"""nff_vision: Neural Force Fields — learn forces from a few trajectories, integrate them to predict and plan."""
from .core import (DeepONetField, IntegratorConfig, LearnedSimulator, TrainConfig, Trajectories, create_model,
                   fit, list_models, odeint, summarize, trajectory_metrics)
from .core.checkpoint import load_model, save_checkpoint

__version__ = "0.1.0"
__all__ = ["DeepONetField", "IntegratorConfig", "LearnedSimulator", "TrainConfig", "Trajectories", "create_model",
           "fit", "list_models", "odeint", "summarize", "trajectory_metrics", "load_model", "save_checkpoint"]
