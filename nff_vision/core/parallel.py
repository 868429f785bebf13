"""Data-parallel training: ``procs`` single-threaded processes on one machine (``launch``), or the process
group of torch's own launcher (``torchrun --nnodes N --nproc-per-node P -m nff_vision ...``:
``from_environment``), gradients averaged as DistributedDataParallel averages them (one all-reduce per step).

Whether it beats one process using every thread depends on the model and batch (small matmuls scale badly
over threads); ``scripts/bench/bench_nbody.py`` and ``scripts/bench/bench_iphyre.py`` measure both in one run.
``fit`` needs no other change of code: it asks ``rank_world()`` and, in a group,
gives every rank its share of each batch, averages the gradients, and lets only rank 0 write files
(``save_checkpoint`` is a no-op elsewhere). Every rank holds the same weights and optimiser state throughout.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
import threading
import time
from typing import Any, Callable, Iterable, Iterator

import torch
import torch.distributed as dist
import torch.multiprocessing as mp


def rank_world() -> tuple[int, int]:
    """``(rank, world size)`` of this process; ``(0, 1)`` outside a process group."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def is_main() -> bool:
    return rank_world()[0] == 0


def average_gradients(params: Iterable[torch.nn.Parameter]) -> None:
    """All-reduces the gradients of ``params`` into their mean over ranks (one flat buffer, one message).

    A parameter without a gradient on this rank counts as a zero gradient, so that every rank sends the same
    buffer layout.
    """
    params = [p for p in params if p.requires_grad]
    world = rank_world()[1]
    if world == 1:
        return
    for p in params:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    flat = torch.cat([p.grad.reshape(-1) for p in params])
    dist.all_reduce(flat)
    flat /= world
    i = 0
    for p in params:
        n = p.numel()
        p.grad.copy_(flat[i:i + n].view_as(p))
        i += n


def sum_over_ranks(*values: float) -> list[float]:
    """Each value summed over ranks (float64; unchanged outside a group)."""
    if rank_world()[1] == 1:
        return list(values)
    t = torch.tensor(values, dtype=torch.float64)
    dist.all_reduce(t)
    return t.tolist()


def any_rank(flag: bool) -> bool:
    """True on every rank when ``flag`` is True on any (keeps stop decisions, taken by clocks, in step)."""
    return bool(sum_over_ranks(float(flag))[0] > 0)


def barrier() -> None:
    """Waits for every rank (so that rank 0's files are written before any rank reads them)."""
    if rank_world()[1] > 1:
        dist.barrier()


@contextlib.contextmanager
def from_environment() -> Iterator[None]:
    """Joins the process group a launcher describes in the environment (``torchrun``'s env:// rendezvous:
    ``RANK``, ``WORLD_SIZE``, ``MASTER_ADDR``, ``MASTER_PORT``, ``LOCAL_RANK``) for the duration of the block:
    gloo for CPU tensors, and nccl with each rank on its own GPU (``cuda:LOCAL_RANK``) where CUDA is present.
    Outside a launcher, or with one process, nothing happens."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1 or (dist.is_available() and dist.is_initialized()):
        yield
        return
    cuda = torch.cuda.is_available()
    if cuda:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    dist.init_process_group("cpu:gloo,cuda:nccl" if cuda else "gloo", init_method="env://")
    try:
        yield
    finally:
        dist.destroy_process_group()


def launch(procs: int, fn: Callable[..., Any], *args: Any) -> None:
    """Runs ``fn(*args)`` in ``procs`` processes of one thread each, joined in a gloo group; ``procs=1``
    calls it here. ``fn`` must be importable by name (a module-level function); CPU tensors only."""
    if procs < 1:
        raise ValueError(f"--procs must be >= 1, got {procs}")
    if procs == 1:
        fn(*args)
        return
    with tempfile.TemporaryDirectory() as tmp:
        mp.spawn(_worker, args=(procs, os.path.join(tmp, "rendezvous"), os.getpid(), fn, args), nprocs=procs,
                 join=True)


def exit_with(parent: int, every_s: float = 1.0) -> None:
    """Ends this process (exit code 1) soon after process ``parent`` is gone. A launcher killed by a signal
    cannot join its workers; without this they would go on training, unseen, on the cores of the next job.
    Rank 0's checkpoints are written atomically, so stopping between two writes loses nothing written."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-launcher", daemon=True).start()


def _worker(rank: int, world: int, rendezvous: str, parent: int, fn: Callable[..., Any], args: tuple) -> None:
    from ..runtime import configure

    exit_with(parent)
    configure()
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{rendezvous}", rank=rank, world_size=world)
    try:
        fn(*args)
    finally:
        dist.destroy_process_group()
