"""Domain-agnostic core: force field -> integrator -> rollout -> loss / metrics."""
from .data import Trajectories, segments
from .dynamics import DiscreteSimulator, LearnedSimulator, Simulator
from .force_field import DeepONetField, PairMLPField, mlp
from .integrate import METHODS, IntegratorConfig, odeint
from .metrics import summarize, trajectory_metrics
from .registry import create_model, list_models, register_model
from .train import TrainConfig, fit

__all__ = ["Trajectories", "segments", "Simulator", "LearnedSimulator", "DiscreteSimulator", "DeepONetField",
           "PairMLPField", "mlp", "METHODS", "IntegratorConfig",
           "odeint", "summarize", "trajectory_metrics", "create_model", "list_models", "register_model",
           "TrainConfig", "fit"]
