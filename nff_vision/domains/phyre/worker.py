"""phyre worker: runs in the Python 3.9 environment ``.venv-phyre`` and serves requests on stdin/stdout.

Started by ``nff_vision.domains.phyre.bridge`` as a plain script (it imports nothing from nff_vision, whose
dependencies live in the other interpreter). Python 3.9 syntax only.

Wire format, both directions: a 4-byte big-endian length, a UTF-8 JSON header of that length, then the raw
bytes of every array the header lists under ``"arrays"`` as ``[name, dtype, shape]``, in order.
Requests carry ``"method"``; replies carry ``"ok"`` and, on failure, ``"error"``.
"""
import json
import logging
import re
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


def _check_task_ids(task_ids):
    """Names task ids phyre does not have, before phyre fails on a file of its own install."""
    import phyre.loader
    import phyre.settings

    bad = [t for t in task_ids if not re.match(r"^\d{5}:\d{3}$", str(t))]
    if bad:
        raise ValueError("task ids must read TTTTT:VVV (template:variant), got %s" % bad)
    unknown = [t for t in task_ids if not (phyre.settings.TASK_DIR / phyre.loader.task_id_to_pickle(t)).exists()]
    if unknown:
        raise ValueError("unknown task id(s) %s: phyre %s has no template %s" % (
            unknown, getattr(phyre, "__version__", "0.2.2"), sorted({t.split(":")[0] for t in unknown})))


def do_init(req, arrays):
    import phyre

    _check_task_ids(req["task_ids"])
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


def do_relationships(req, arrays):
    """phyre's goal relations (``task.relationships``) of each task, without keeping a simulator."""
    import phyre

    _check_task_ids(req["task_ids"])
    sim = phyre.initialize_simulator(req["task_ids"], req["tier"])
    return {"relationships": [[int(r) for r in t.relationships] for t in sim._tasks]}, {}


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
    # phyre warns when fewer than 100 attempts per task were used; solved tasks stop early by the protocol,
    # so the library reports the mean count itself (Evaluator.attempts_per_task) instead of that alarm.
    metrics_log = logging.getLogger("phyre.metrics")
    level = metrics_log.level
    metrics_log.setLevel(logging.ERROR)
    try:
        return {"auccess": float(ev.get_auccess())}, {}
    finally:
        metrics_log.setLevel(level)


def _local_shapes(features):
    """Body-frame shapes of every object, as phyre rebuilds them from its features (walls excluded).

    Returns packed arrays: convex polygons (``vertices`` [V, 2] px, ``poly_start`` [P+1], ``poly_object``
    [P]) and circles (``circle_object`` [C], ``circle_radius`` [C] px), all centred on the body origin.
    """
    from phyre import objects_util

    verts, starts, owners, c_obj, c_rad = [], [0], [], [], []
    for i in range(len(features)):
        scene = objects_util.featurized_objects_vector_to_scene(features[[i]])
        body = scene.user_input_bodies[0] if scene.user_input_bodies else scene.bodies[-1]
        for shape in body.shapes:
            if shape.polygon is not None:
                verts.extend((v.x, v.y) for v in shape.polygon.vertices)
                starts.append(len(verts))
                owners.append(i)
            else:
                c_obj.append(i)
                c_rad.append(shape.circle.radius)
    return {"vertices": np.array(verts, np.float64).reshape(-1, 2), "poly_start": np.array(starts, np.int64),
            "poly_object": np.array(owners, np.int64), "circle_object": np.array(c_obj, np.int64),
            "circle_radius": np.array(c_rad, np.float64)}


def _body_poses(features):
    """``[T, N, 3]`` body origin (px) and angle (rad) per frame, with phyre's own arithmetic (jars are
    featurized at their centre of mass; their body origin is shifted back exactly as phyre does)."""
    import phyre

    shifted = phyre.simulation.finalize_featurized_objects(
        np.asarray(features, np.float32), phyre.simulation.PositionShift.FROM_CENTER_OF_MASS)
    poses = np.empty(shifted.shape[:2] + (3,), np.float64)
    poses[..., 0] = shifted[..., 0].astype(np.float64) * 256
    poses[..., 1] = shifted[..., 1].astype(np.float64) * 256
    poses[..., 2] = shifted[..., 2].astype(np.float64) * 360.0 / 180.0 * np.pi
    return poses


def _chunk_velocities(fine, stride, n_frames):
    """Velocities ``[n_frames, N, 3]`` (px/s, px/s, rad/s) at frames 0, stride, ...: backward differences
    of the per-step (1/60 s) featurized positions, which is how Box2D's integrator defines them."""
    out = np.zeros((n_frames, fine.shape[1], 3), np.float32)
    for k in range(1, n_frames):
        a, b = fine[k * stride - 1].astype(np.float64), fine[k * stride].astype(np.float64)
        out[k, :, :2] = (b[:, :2] - a[:, :2]) * 256 * 60
        turn = (b[:, 2] - a[:, 2] + 0.5) % 1.0 - 0.5
        out[k, :, 2] = turn * 2 * np.pi * 60
    return out


def do_geometry(req, arrays):
    return {}, _local_shapes(arrays["features"])


def do_raster(req, arrays):
    """phyre's own raster of each object alone (``[N, 256, 256]`` uint8 colour codes), for checks."""
    from phyre import objects_util

    feats = arrays["features"]
    return {}, {"rasters": np.stack([np.asarray(objects_util.featurized_objects_vector_to_raster(feats[[i]]),
                                                np.uint8) for i in range(len(feats))])}


def do_collect(req, arrays):
    """Dataset rollouts of one task: scans ``candidates`` in order (status only, the fast path) until
    ``n_solved`` solved and ``n_unsolved`` unsolved actions are found or ``max_scan`` were tried (with
    ``fill_unsolved``, unsolved actions then stand in for missing solved ones), and simulates the chosen
    ones with images, featurized objects, body poses and chunk velocities."""
    sim = _sim(req["handle"])
    task = int(req["task_index"])
    stride, n_solved, n_unsolved = int(req["stride"]), int(req["n_solved"]), int(req["n_unsolved"])
    solved, unsolved, scanned = [], [], 0
    spare = n_solved if req.get("fill_unsolved") else 0  # unsolved ones that may stand in for solved ones
    for idx, a in enumerate(arrays["candidates"][: int(req["max_scan"])]):
        scanned = idx + 1
        status = int(sim.simulate_action(task, a, need_images=False, need_featurized_objects=False).status)
        if status == 1 and len(solved) < n_solved:
            solved.append(idx)
        elif status == -1 and len(unsolved) < n_unsolved + spare:
            unsolved.append(idx)
        if len(solved) == n_solved and len(unsolved) >= n_unsolved:
            break
    unsolved = unsolved[: n_unsolved + n_solved - len(solved)]
    chosen = sorted(solved + unsolved)  # candidate order
    statuses = [1 if i in solved else -1 for i in chosen]
    images, feats, poses, vels, lengths = [], [], [], [], []
    for idx in chosen:
        a = arrays["candidates"][idx]
        res = sim.simulate_action(task, a, need_images=True, need_featurized_objects=True, stride=stride)
        fine = sim.simulate_action(task, a, need_images=False, need_featurized_objects=True, stride=1)
        f = np.asarray(res.featurized_objects.features, np.float32)
        images.append(np.asarray(res.images, np.uint8))
        feats.append(f)
        poses.append(_body_poses(f))
        vels.append(_chunk_velocities(np.asarray(fine.featurized_objects.features, np.float32), stride, len(f)))
        lengths.append(len(f))
    scene_features = np.asarray(sim.initial_featurized_objects[task].features, np.float32)[0]
    n_obj = len(scene_features) + 1
    ball = [_local_shapes(f[0][[-1]])["circle_radius"][0] for f in feats]
    out = {"chosen": np.array(chosen, np.int64), "statuses": np.array(statuses, np.int64),
           "lengths": np.array(lengths, np.int64),
           "images": np.concatenate(images, 0) if images else np.zeros((0, 256, 256), np.uint8),
           "features": np.concatenate(feats, 0) if feats else np.zeros((0, n_obj, 14), np.float32),
           "poses": np.concatenate(poses, 0) if poses else np.zeros((0, n_obj, 3)),
           "velocities": np.concatenate(vels, 0) if vels else np.zeros((0, n_obj, 3), np.float32),
           "ball_radius": np.array(ball, np.float64)}
    out.update({"scene_" + k: v for k, v in _local_shapes(scene_features).items()})
    return {"scanned": scanned}, out


def do_candidates(req, arrays):
    """Candidate actions of one task as phyre would place them, without simulating: ``valid`` [K] (in the
    action range, inside the scene and not occluding a scene object: phyre's own checks), the placed ball
    ``ball`` [K, 3] (x, y, radius px, quantised as phyre does; zeros where invalid), and the initial scene:
    featurized objects, body poses and body-frame shapes. Uses ActionSimulator internals of phyre 0.2.2."""
    import phyre

    sim = _sim(req["handle"])
    task = int(req["task_index"])
    serialized = sim._serialized[task]
    mapper = sim._action_mapper
    valid = np.zeros(len(arrays["actions"]), bool)
    ball = np.zeros((len(arrays["actions"]), 3), np.float64)
    for i, a in enumerate(arrays["actions"]):
        user_input, ok = sim._get_user_input(a)
        if ok and not mapper.OCCLUSIONS_ALLOWED:
            ok = not phyre.simulator.check_for_occlusions(serialized, user_input,
                                                           keep_space_around_bodies=sim._keep_spaces)
        if ok:
            b = user_input.balls[0]
            valid[i] = True
            ball[i] = (b.position.x, b.position.y, b.radius)
    feats = np.asarray(sim.initial_featurized_objects[task].features, np.float32)[0]
    out = {"valid": valid, "ball": ball, "features": feats, "poses": _body_poses(feats[None])[0]}
    out.update({"scene_" + k: v for k, v in _local_shapes(feats).items()})
    return {}, out


METHODS = {"ping": do_ping, "get_fold": do_get_fold, "init": do_init, "simulate": do_simulate,
           "action_cache": do_action_cache, "evaluator": do_evaluator, "geometry": do_geometry,
           "raster": do_raster, "collect": do_collect, "candidates": do_candidates,
           "relationships": do_relationships}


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
