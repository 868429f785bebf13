"""phyre worker: runs in the Python 3.9 environment ``.venv-phyre`` and serves requests on stdin/stdout.

Started by ``nff_vision.domains.phyre.bridge`` as a plain script (it imports nothing from nff_vision, whose
dependencies live in the other interpreter). Python 3.9 syntax only.

Wire format, both directions: a 4-byte big-endian length, a UTF-8 JSON header of that length, then the raw
bytes of every array the header lists under ``"arrays"`` as ``[name, dtype, shape]``, in order.
Requests carry ``"method"``; replies carry ``"ok"`` and, on failure, ``"error"``.
"""
import json
import struct
import sys
import traceback

import numpy as np

_SIMS = {}


def read_exact(stream, n):
    """Exactly ``n`` bytes (pipes may return fewer per read); None at end of stream."""
    chunks, got = [], 0
    while got < n:
        chunk = stream.read(n - got)
        if not chunk:
            return None
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def read_message(stream):
    head = read_exact(stream, 4)
    if head is None:
        return None, None
    (n,) = struct.unpack(">I", head)
    header = json.loads(read_exact(stream, n).decode("utf-8"))
    arrays = {}
    for name, dtype, shape in header.get("arrays", []):
        count = int(np.prod(shape)) * np.dtype(dtype).itemsize
        raw = read_exact(stream, count) if count else b""
        if raw is None:
            raise EOFError("stream ended inside array %r" % name)
        arrays[name] = np.frombuffer(raw, dtype=dtype).reshape(shape)
    return header, arrays


def write_message(stream, header, arrays=None):
    arrays = arrays or {}
    header = dict(header)
    header["arrays"] = [[k, str(v.dtype), list(v.shape)] for k, v in arrays.items()]
    raw = json.dumps(header).encode("utf-8")
    stream.write(struct.pack(">I", len(raw)) + raw)
    for v in arrays.values():
        stream.write(np.ascontiguousarray(v).tobytes())
    stream.flush()


def _sim(handle):
    if handle not in _SIMS:
        raise KeyError("unknown simulator handle %r; call init first" % (handle,))
    return _SIMS[handle]


def do_ping(req, arrays):
    import phyre

    return {"phyre": getattr(phyre, "__version__", "0.2.2"), "python": sys.version.split()[0]}, {}


def do_get_fold(req, arrays):
    import phyre

    train, dev, test = phyre.get_fold(req["setup"], int(req["fold"]))
    return {"train": list(train), "dev": list(dev), "test": list(test),
            "tier": phyre.eval_setup_to_action_tier(req["setup"])}, {}


def do_init(req, arrays):
    import phyre

    sim = phyre.initialize_simulator(req["task_ids"], req["tier"])
    handle = len(_SIMS)
    _SIMS[handle] = sim
    feats = [np.asarray(f.features, dtype=np.float32)[0] for f in sim.initial_featurized_objects]
    counts = np.array([len(f) for f in feats], dtype=np.int64)
    return {"handle": handle}, {"scenes": np.asarray(sim.initial_scenes, dtype=np.uint8),
                                "features": np.concatenate(feats, 0), "object_counts": counts}


def do_simulate(req, arrays):
    sim = _sim(req["handle"])
    actions = arrays["actions"]
    need_images, need_objects = bool(req["need_images"]), bool(req["need_featurized_objects"])
    statuses, lengths, images, feats = [], [], [], []
    for a in actions:
        res = sim.simulate_action(int(req["task_index"]), a, need_images=need_images,
                                  need_featurized_objects=need_objects, stride=int(req["stride"]))
        statuses.append(int(res.status))
        n = 0
        if need_images and res.images is not None:
            images.append(np.asarray(res.images, dtype=np.uint8))
            n = len(res.images)
        if need_objects and res.featurized_objects is not None:
            f = np.asarray(res.featurized_objects.features, dtype=np.float32)
            feats.append(f)
            n = len(f)
        lengths.append(n)
    out = {"statuses": np.array(statuses, dtype=np.int64), "lengths": np.array(lengths, dtype=np.int64)}
    if need_images:
        out["images"] = np.concatenate(images, 0) if images else np.zeros((0, 256, 256), np.uint8)
    if need_objects:
        out["features"] = np.concatenate(feats, 0) if feats else np.zeros((0, 0, 14), np.float32)
    return {}, out


def do_action_cache(req, arrays):
    import phyre

    sim = phyre.initialize_simulator([req.get("task_id", "00000:000")], req["tier"])
    acts = sim.build_discrete_action_space(int(req["n"]), seed=int(req["seed"]))
    return {}, {"actions": np.asarray(acts, dtype=np.float32)}


def do_evaluator(req, arrays):
    import phyre

    ev = phyre.Evaluator(req["task_ids"])
    for i, status in zip(arrays["task_index"].tolist(), arrays["status"].tolist()):
        if ev.get_attempts_for_task(i) < phyre.MAX_TEST_ATTEMPTS:
            ev.maybe_log_attempt(i, phyre.SimulationStatus(status))
    return {"auccess": float(ev.get_auccess())}, {}


METHODS = {"ping": do_ping, "get_fold": do_get_fold, "init": do_init, "simulate": do_simulate,
           "action_cache": do_action_cache, "evaluator": do_evaluator}


def main():
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # stray prints must not corrupt the protocol
    while True:
        req, arrays = read_message(stdin)
        if req is None:
            return
        try:
            fn = METHODS.get(req.get("method"))
            if fn is None:
                raise KeyError("unknown method %r; valid: %s" % (req.get("method"), sorted(METHODS)))
            header, out = fn(req, arrays)
            header["ok"] = True
            write_message(stdout, header, out)
        except Exception as e:  # reported to the caller, the worker keeps serving
            write_message(stdout, {"ok": False, "error": "%s: %s" % (type(e).__name__, e),
                                   "traceback": traceback.format_exc()})


if __name__ == "__main__":
    main()
