"""The worker of the side-by-side kernel benchmark (``ski-fmu bench contact``, harness/baseline.py).

Run as a script in a source tree, ``PYTHONPATH=TREE python3 bench_worker.py`` with TREE as the
working directory: it imports that tree's ``ski_fmu`` -- this one's, or the baseline build of an
earlier commit (issue 33: a972729), which has the same kernel API -- and answers one JSON line on
stdout for each JSON line on stdin, so that a parent can take timing batches of two trees in turn:

  {"op": "setup", "n_sub": 16, "poses": F.npz or null, "numba": true}
      -> {"ok": true, "measures": [name, ...], "info": {...}}
  {"op": "time", "measure": name, "calls": n}  -> {"ok": true, "us": µs a call}
  {"op": "loads", "law": L, "n_sub": 16}       -> {"ok": true, "seg": [...]} (demo pose)
  {"op": "quit"}

A measure is LAW/POSE/KIND: LAW hypoplastic or elastic, POSE ``demo`` (ski_fmu.demo's carving
pose) or ``wc`` (the poses of F.npz, taken in turn), KIND one of KINDS. The C calls are the bare
ctypes calls with prebuilt arguments (as ContactModel.bare_calls), so that what is timed is the
kernel and one ctypes call; ``null`` and ``null_tangent`` are the same calls with a NULL model,
which return at once (the parent subtracts them). The tangent is the engine's (ski_engine.c
``contact_tangent``): one skc_evaluate_tangents call, primal without the sub-segment detail and
10 directions -- unit v_x, v_y, v_z, omega_x, omega_y, omega_z of all segments at once, p_z of all
segments, and the rotations of every segment about the x, y, z axes of S, dq = (1/2) (0, e_a) q.
Only names both trees have are used: ski_fmu.demo, ContactModel (its C model memory ``_mem`` and
parameters ``_cpar``, as ski_fmu._cengine reads them) and ski_fmu._ckernel.
"""
from __future__ import annotations

import ctypes
import functools
import json
import os
import sys
import time

import numpy as np

LAWS = ("hypoplastic", "elastic")
# kinds of measure: primal with and without the sub-segment detail, primal + the engine's
# tangent, the NULL-model calls of skc_evaluate and skc_evaluate_tangents, the numba oracle's
# kernel with detail (the current tree only)
KINDS = ("primal", "primal_lean", "tangent", "null", "null_tangent", "numba")
N_DIR = 10
OPS = ("setup", "time", "loads")


def rotation_directions(quat: np.ndarray) -> np.ndarray:
    """(3, n_skis, 19, 4): dq/dtheta of each segment's quaternion (w, x, y, z) for a rotation by
    theta about axis a = x, y, z of S, dq = (1/2) (0, e_a) q (ski_engine.c rotate_quat)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return 0.5 * np.stack([np.stack([-x, w, -z, y], -1),        # e_x
                           np.stack([-y, z, w, -x], -1),        # e_y
                           np.stack([-z, -y, x, w], -1)])       # e_z


def engine_directions(quat: np.ndarray) -> list:
    """The engine's 10 tangent directions at ``quat`` as (dpos, dquat, dvel, domega) arrays (the
    shapes of the inputs; zeros where a direction has no part)."""
    s3, s4 = quat.shape[:-1] + (3,), quat.shape
    rot = rotation_directions(quat)
    dirs = []
    for d in range(N_DIR):
        part = [np.zeros(s3), np.zeros(s4), np.zeros(s3), np.zeros(s3)]
        if d < 3:
            part[2][..., d] = 1.0                       # v_x, v_y, v_z of every segment
        elif d < 6:
            part[3][..., d - 3] = 1.0                   # omega_x, omega_y, omega_z
        elif d == 6:
            part[0][..., 2] = 1.0                       # p_z
        else:
            part[1] = np.ascontiguousarray(rot[d - 7])  # rotation about x, y, z of S
        dirs.append(part)
    return dirs


class KernelCalls:
    """The bare C calls of one ContactModel, prebuilt for a list of poses: ``calls[kind]`` a
    function of no arguments per pose (kinds primal, primal_lean, tangent, null, null_tangent),
    each returning the kernel's status."""

    def __init__(self, ck, model, poses):
        from ski_fmu.contact import N_FIELDS
        self.model = model                               # owns the C model the calls point at
        vp = ctypes.c_void_p
        self._keep = []                                  # everything the pointers point at
        mem, par = vp(model._mem.ctypes.data), ck.address(model._cpar)
        err = ck.Error()
        self._keep += [mem, par, err]
        err_p = ck.address(err)
        n, ns = model.n_skis, model.n_sub
        seg, tot = np.empty((n, 19, ck.N_SEG_OUT)), np.empty((n, ck.N_TOTALS))
        sub = np.empty((n, 19, ns, N_FIELDS))
        out = ck.Outputs(seg.ctypes.data, tot.ctypes.data, sub.ctypes.data)
        out_lean = ck.Outputs(seg.ctypes.data, tot.ctypes.data, None)
        dseg = np.empty((N_DIR, n, 19, ck.N_SEG_OUT))
        dtot = np.empty((N_DIR, n, ck.N_TOTALS))
        out_dot = (ck.Outputs * N_DIR)(*(ck.Outputs(dseg[d].ctypes.data, dtot[d].ctypes.data,
                                                    None) for d in range(N_DIR)))
        self._keep += [out, out_lean, out_dot]
        # where the calls write: segment rows and totals (the primal's, with or without the
        # detail ``sub``), and the tangent's rows and totals per direction
        self.seg, self.tot, self.sub, self.dseg, self.dtot = seg, tot, sub, dseg, dtot
        out_p, lean_p, dot_p = ck.address(out), ck.address(out_lean), ck.address(out_dot)
        evaluate = model._call                            # skc_evaluate, c_void_p arguments
        tangents = ctypes.PYFUNCTYPE(ctypes.c_int, *[vp] * 3, ctypes.c_int, *[vp] * 4)(
            ("skc_evaluate_tangents", ck.lib))
        n_dir = ctypes.c_int(N_DIR)
        self.calls = {k: [] for k in ("primal", "primal_lean", "tangent", "null", "null_tangent")}
        P = functools.partial
        for pose in poses:
            arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in pose]
            inp = ck.Inputs(*(a.ctypes.data for a in arrays))
            dirs = [[np.ascontiguousarray(a) for a in d] for d in engine_directions(arrays[1])]
            in_dot = (ck.Inputs * N_DIR)(*(ck.Inputs(*(a.ctypes.data for a in d)) for d in dirs))
            self._keep += [arrays, inp, dirs, in_dot]
            in_p, in_dot_p = ck.address(inp), ck.address(in_dot)
            self.calls["primal"].append(P(evaluate, mem, par, in_p, out_p, err_p))
            self.calls["primal_lean"].append(P(evaluate, mem, par, in_p, lean_p, err_p))
            self.calls["tangent"].append(P(tangents, mem, par, in_p, n_dir, in_dot_p, lean_p,
                                           dot_p, err_p))
            self.calls["null"].append(P(evaluate, None, par, in_p, out_p, err_p))
            self.calls["null_tangent"].append(P(tangents, None, par, in_p, n_dir, in_dot_p,
                                                lean_p, dot_p, err_p))
        for c in self.calls["primal"] + self.calls["tangent"]:
            if c() != 0:
                raise RuntimeError(f"the kernel refused a pose: {ck.error_message(err)}")


def numba_calls(model, poses) -> list:
    """The numba oracle's kernel with detail for each pose (the current tree's oracle, as
    ski_fmu.bench times it); [] where the tree has none."""
    try:
        from ski_fmu import bench
        numba_contact = bench.numba_oracle()
        make = bench.numba_kernel_call
    except (ImportError, AttributeError, RuntimeError):
        return []
    return [make(numba_contact, model, [np.ascontiguousarray(a) for a in p]) for p in poses]


def timed(calls: list, n: int) -> float:
    """µs a call of ``calls`` taken in turn, about ``n`` calls in all (whole passes)."""
    reps = max(1, -(-n // len(calls)))
    t = time.perf_counter()
    for _ in range(reps):
        for c in calls:
            c()
    return (time.perf_counter() - t) / (reps * len(calls)) * 1e6


class Worker:
    def __init__(self):
        self.measures = {}

    def setup(self, n_sub=16, poses=None, numba=True):
        from ski_fmu import _ckernel as ck
        from ski_fmu.demo import carving_pose, demo_model
        sets = {}
        info = {}
        for law in LAWS:
            model, skis = demo_model(law=law, n_sub=n_sub)
            sets["demo"] = [carving_pose(skis)]
            if poses:
                with np.load(poses) as f:
                    sets["wc"] = [tuple(f[k][i] for k in ("pos", "quat", "vel", "omega"))
                                  for i in range(len(f["pos"]))]
            for name, ps in sets.items():
                kc = KernelCalls(ck, model, ps)
                calls = dict(kc.calls)
                if numba:
                    nb = numba_calls(model, ps)
                    if nb:
                        calls["numba"] = nb
                for kind, cs in calls.items():
                    self.measures[f"{law}/{name}/{kind}"] = (cs, kc)
                info[f"{law}/{name}"] = {"poses": len(ps)}
            out = model.evaluate(*sets["demo"][0])
            info[f"{law}/demo"].update(sub_segments=int(out.edge_depth.size),
                                       in_snow=int((out.edge_depth > 0).sum()))
        for cs, _ in self.measures.values():             # warm-up (numba: compile or cache)
            timed(cs, 1)
        return {"measures": list(self.measures), "info": info}

    def time(self, measure, calls):
        cs = self.measures[measure][0]
        us = timed(cs, int(calls))
        if measure.rsplit("/", 1)[1] in ("primal", "primal_lean", "tangent") and cs[-1]():
            raise RuntimeError(f"{measure}: the kernel returned an error")   # timed no work
        return {"us": us}

    def loads(self, law="hypoplastic", n_sub=16):
        from ski_fmu.demo import carving_pose, demo_model
        model, skis = demo_model(law=law, n_sub=n_sub)
        out = model.evaluate(*carving_pose(skis))
        return {"force": out.force.tolist(), "torque": out.torque.tolist(),
                "depth": out.depth.tolist()}


def serve(stdin=None, stdout=None) -> None:
    """Answer the requests on ``stdin`` until ``quit`` or the end of the input."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    worker = Worker()
    for line in stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        op = req.pop("op", None)
        if op == "quit":
            break
        try:
            if op not in OPS:
                raise ValueError(f"unknown op {op!r}: use {', '.join(OPS)} or quit")
            reply = {"ok": True, **getattr(worker, op)(**req)}
        except Exception as exc:                         # reported to the parent, one line
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        stdout.write(json.dumps(reply) + "\n")
        stdout.flush()


if __name__ == "__main__":
    # the protocol keeps the original stdout; whatever else writes to it (Python or C) goes to
    # stderr
    protocol = os.fdopen(os.dup(sys.stdout.fileno()), "w")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    sys.stdout = sys.stderr
    serve(sys.stdin, protocol)
