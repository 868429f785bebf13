"""The paper's comparison models behind the core's ``Simulator`` interface (importing registers them).

Discrete transitions (no ODE): ``interaction_network`` (also the "w/o ODE" ablation), ``gcn``, ``egnn``,
``slotformer``. ODE models integrated by the core's solver: ``segno``, ``graph_ode``. The "w/o NOL"
ablation is the NFF with ``operator="mlp"`` (``nff_vision.core.force_field.PairMLPField``). All train
through ``nff_vision.core.train.fit`` and are scored by the same metrics and planners as the NFF.
"""
from . import egnn, gcn, graph_ode, interaction_network, slotformer  # noqa: F401

DISCRETE = ("interaction_network", "gcn", "egnn", "slotformer")
ODE = ("segno", "graph_ode")
