"""How long should I-PHYRE refinement windows be? Fine-tunes a model on one observed play with 6- and
31-frame windows and prints the 15 s open-loop RMSE of that play before and after (one core).

    .venv/bin/python scripts/studies/iphyre_refine_windows.py [--ckpt models/iphyre/nff.pt] [--game hinder]
        [--actions 0,0,2]
"""
import argparse
import copy
import time

import torch

from nff_vision.core.checkpoint import load_model
from nff_vision.core.train import TrainConfig, fine_tune
from nff_vision.domains.iphyre.api import dynamic_loss, metrics, rollout
from nff_vision.domains.iphyre.data import stack, to_trajectories
from nff_vision.domains.iphyre.simulate import play

SETTINGS = [(6, 40, 1e-3), (31, 40, 1e-3), (31, 100, 1e-3)]  # (window frames, epochs, learning rate)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", default="models/iphyre/nff.pt", help="the model to fine-tune")
    ap.add_argument("--game", default="hinder", help="the I-PHYRE game played")
    ap.add_argument("--actions", default="0,0,2", help="elimination times of its blocks, s, comma-separated")
    ap.add_argument("--bf16", action="store_true", help="fine-tune with bf16 matmuls (as the recorded runs did; "
                                                        "slow on CPUs without native bf16)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(args.ckpt)
    traj = to_trajectories(stack([play(args.game, [float(a) for a in args.actions.split(",")])]))
    print(args.game, "frames", traj.n_frames, "before", round(metrics(rollout(model, traj), traj)["rmse"], 4))
    for seg, epochs, lr in SETTINGS:
        tuned = copy.deepcopy(model)
        tc = TrainConfig(epochs=epochs, segment=seg, segment_stride=5, batch_size=150, lr=lr, lr_min=lr / 10,
                         weight_decay=1e-5, autocast_bf16=args.bf16, grad_clip=1.0, seed=0, checkpoint_every=epochs)
        t = time.time()
        fine_tune(tuned, traj, tc, loss_fn=dynamic_loss)
        print(" ", seg, epochs, lr, "after", round(metrics(rollout(tuned, traj), traj)["rmse"], 4), f"{time.time()-t:.0f}s")


if __name__ == "__main__":
    main()
