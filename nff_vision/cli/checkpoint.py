"""``nff checkpoint <verb>``: what every domain's checkpoints share."""
from __future__ import annotations

import argparse


NAME, HELP = "checkpoint", "checkpoints of any domain"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(NAME, help=HELP)
    v = p.add_subparsers(dest="verb", required=True)
    i = v.add_parser("integrator", help="set the integrator a checkpoint is evaluated and planned with "
                                        "(its training integrator stays on record)")
    i.add_argument("--ckpt", required=True, help="the checkpoint to change (rewritten atomically)")
    i.add_argument("--integrator", required=True, metavar="METHOD[:STEP]",
                   help="e.g. verlet:0.02 or adaptive:1e-6; 'trained' = the integrator it was trained with")
    i.add_argument("--out", default=None, help="where to write it (default: in place)")
    i.set_defaults(func=_integrator)


def _integrator(a: argparse.Namespace) -> None:
    from ..core.checkpoint import set_test_integrator
    from ..core.integrate import IntegratorConfig

    spec = None if a.integrator == "trained" else IntegratorConfig.parse(a.integrator)
    set_test_integrator(a.ckpt, a.out or a.ckpt, spec)
    print(f"{a.out or a.ckpt}: test-time integrator {a.integrator}")
