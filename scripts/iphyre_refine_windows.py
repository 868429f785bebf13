"""How long should I-PHYRE refinement windows be? Fine-tunes the shipped model on one observed play with
6- and 31-frame windows and prints the 15 s open-loop RMSE of that play before and after (one core).

    .venv/bin/python scripts/iphyre_refine_windows.py
"""
import copy, time, torch
from nff_vision.core.checkpoint import load_model
from nff_vision.core.train import TrainConfig, fine_tune
from nff_vision.domains.iphyre.api import dynamic_loss, metrics, rollout
from nff_vision.domains.iphyre.data import stack, to_trajectories
from nff_vision.domains.iphyre.simulate import play
torch.set_num_threads(1)
model = load_model("models/iphyre/nff.pt")
for game, acts in [("hinder", [0.0, 0.0, 2.0])]:
    try:
        ep = play(game, acts)
    except Exception as e:
        print(game, e); continue
    traj = to_trajectories(stack([ep]))
    print(game, "frames", traj.n_frames, "before", round(metrics(rollout(model, traj), traj)["rmse"], 4))
    for seg, epochs, lr in [(6, 40, 1e-3), (31, 40, 1e-3), (31, 100, 1e-3)]:
        tuned = copy.deepcopy(model)
        tc = TrainConfig(epochs=epochs, segment=seg, segment_stride=5, batch_size=150, lr=lr, lr_min=lr / 10,
                         weight_decay=1e-5, autocast_bf16=True, grad_clip=1.0, seed=0, checkpoint_every=epochs)
        t = time.time()
        fine_tune(tuned, traj, tc, loss_fn=dynamic_loss)
        print(" ", seg, epochs, lr, "after", round(metrics(rollout(tuned, traj), traj)["rmse"], 4), f"{time.time()-t:.0f}s")
