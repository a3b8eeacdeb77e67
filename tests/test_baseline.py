"""The baseline build of issue 33 (harness/baseline.py) and the side-by-side kernel benchmark's
worker (ski_fmu/bench_worker.py): a commit that cannot be built is one clear line, the worker's
prebuilt calls compute what ContactModel computes, its pose directions are the engine's
rotations, the parent's batches take turns and its ratios are those of the kernel's own times;
and (slow) the baseline built from the history gives the same segment loads as this tree."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from harness import baseline as bl
from ski_fmu import _ckernel as ck
from ski_fmu.bench_worker import KernelCalls, engine_directions
from ski_fmu.demo import carving_pose, demo_model


# ---------------------------------------------------------------------------------- the build

def test_a_commit_not_in_the_history_is_one_clear_line(tmp_path):
    target = tmp_path / "base"
    with pytest.raises(bl.BaselineError) as exc:
        bl.build("0123456789abcdef0123456789abcdef01234567", target, progress=None)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "0123456789abcdef" in msg and "not in the history" in msg and "--commit" in msg
    assert not target.exists()


def test_a_shallow_clone_says_how_to_fetch_the_history(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", "--depth", "1", f"file://{bl.ROOT}", str(clone)],
                   check=True, capture_output=True)
    with pytest.raises(bl.BaselineError) as exc:
        bl.resolve_commit("a972729", repo=clone)
    assert "shallow" in str(exc.value) and "git -C" in str(exc.value) and \
        "fetch --unshallow" in str(exc.value)


def test_a_directory_that_is_not_a_baseline_build_is_left_alone(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(bl.BaselineError, match="not a baseline build"):
        bl.build("HEAD", tmp_path, progress=None)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_the_command_line_of_each_tree():
    assert bl.cli_module(bl.ROOT) == "harness.cli"
    out = subprocess.run(["git", "-C", str(bl.ROOT), "cat-file", "-e",
                          f"{bl.BASELINE_COMMIT}:ski_fmu/cli.py"], capture_output=True)
    if out.returncode != 0:
        pytest.skip("a972729 is not in this clone's history")
    # a972729 has ski_fmu/cli.py and no harness/cli.py
    assert subprocess.run(["git", "-C", str(bl.ROOT), "cat-file", "-e",
                           f"{bl.BASELINE_COMMIT}:harness/cli.py"],
                          capture_output=True).returncode != 0


# ---------------------------------------------------------------------------------- the worker

@pytest.fixture(scope="module")
def demo():
    model, skis = demo_model()
    return model, [np.ascontiguousarray(a) for a in carving_pose(skis)]


def test_the_workers_prebuilt_calls_compute_what_the_model_computes(demo):
    """The bare calls the worker times write, bit for bit, ContactModel.evaluate's segment rows
    (primal, with and without the detail) and ContactModel.tangents' derivatives along the
    engine's 10 directions (so the timed calls do the engine's work)."""
    model, pose = demo
    kc = KernelCalls(ck, model, [pose])
    ref = model.evaluate(*pose)
    assert kc.calls["primal"][0]() == 0
    assert np.array_equal(kc.seg[..., 0:3], ref.force) and np.array_equal(kc.sub, ref.detail)
    assert kc.calls["primal_lean"][0]() == 0
    assert np.array_equal(kc.seg[..., 3:6], ref.torque)
    assert kc.calls["tangent"][0]() == 0
    _, derivs = model.tangents(*pose, engine_directions(pose[1]))
    assert len(derivs) == 10
    for d, deriv in enumerate(derivs):
        assert np.array_equal(kc.dseg[d, ..., 0:3], deriv.force)
        assert np.array_equal(kc.dseg[d, ..., 3:6], deriv.torque)
    assert kc.calls["null"][0]() == ck.ERR_MODEL                # the NULL model: returns at once
    assert kc.calls["null_tangent"][0]() == ck.ERR_MODEL


def _quat_mul(a, b):
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2],
                    -1)


def test_the_pose_directions_are_rotations_about_the_axes_of_s(demo):
    """Directions 7-9 (dq = (1/2) (0, e_a) q) are d/dtheta of every segment rotated by theta
    about the x, y, z axis of S: the tangent along them matches the central difference of the
    forces at the exactly rotated quaternions to the difference's truncation."""
    model, (pos, quat, vel, omega) = demo
    dirs = engine_directions(quat)
    _, derivs = model.tangents(pos, quat, vel, omega, dirs[7:])
    h = 1e-6
    for a, deriv in enumerate(derivs):
        axis = np.zeros(3)
        axis[a] = 1.0

        def rotated(theta):
            r = np.concatenate([[np.cos(theta / 2)], np.sin(theta / 2) * axis])
            return model.evaluate(pos, _quat_mul(r, quat), vel, omega).force
        diff = (rotated(h) - rotated(-h)) / (2 * h)
        scale = np.abs(deriv.force).max()
        assert scale > 0
        assert np.abs(diff - deriv.force).max() <= 1e-4 * scale, a


# ------------------------------------------------------------------ the parent's arithmetic

FAKE_WORKER = r"""
import json, sys
base = float(sys.argv[1])
count = {}
for line in sys.stdin:
    req = json.loads(line)
    op = req["op"]
    if op == "quit":
        break
    if op == "setup":
        reply = {"ok": True, "measures": ["hypoplastic/demo/primal", "hypoplastic/demo/null"],
                 "info": {}}
    elif op == "time" and req["measure"].endswith("/null"):
        reply = {"ok": True, "us": 1.0}
    elif op == "time":
        k = count[req["measure"]] = count.get(req["measure"], -1) + 1
        reply = {"ok": True, "us": base + k % 3, "calls": req["calls"]}
    else:
        reply = {"ok": False, "error": "ValueError: no such op"}
    print(json.dumps(reply), flush=True)
"""


def _fake(label, base):
    return bl.WorkerProcess(bl.ROOT, label, argv=[sys.executable, "-c", FAKE_WORKER, str(base)])


def test_the_batches_take_turns_and_the_ratios_are_of_the_kernels_own_times():
    """Two fake workers (µs a call: 5, 6, 7, 5, ... in the new tree, 10, 11, 12, ... in the
    baseline; 1 for the NULL call): each gets 10 batches of each measure, which tree goes first
    alternates, and the kernel's time is the call's less the NULL call's: best 4 against 9,
    median 5 against 10."""
    with _fake("new", 5.0) as new, _fake("baseline", 10.0) as base:
        workers = {"new": new, "baseline": base}
        for w in workers.values():
            w.measures = w.request("setup")["measures"]
        order = []
        for label, w in workers.items():
            sent = w.request

            def logged(op, _label=label, _sent=sent, **kw):
                order.append((_label, kw.get("measure")))
                return _sent(op, **kw)
            w.request = logged
        samples = bl.interleaved_batches(workers, new.measures, {m: 100 for m in new.measures})
        assert len(order) == 2 * 2 * bl.BATCHES
        with pytest.raises(bl.BaselineError, match="no such op"):
            new.request("nonsense")
    firsts = [order[i][0] for i in range(0, len(order), 2)]
    assert firsts[:4] == ["new", "baseline", "baseline", "new"]       # alternates per measure
    assert all(len(v) == bl.BATCHES for by in samples.values() for v in by.values())
    rows = bl.kernel_figures(samples, "hypoplastic", "demo")
    row = rows["primal_detail"]
    assert row["new"]["us"] == 4.0 and row["baseline"]["us"] == 9.0
    assert row["new"]["median_us"] == 5.0 and row["baseline"]["median_us"] == 10.0
    assert row["ratio"] == pytest.approx(4 / 9) and row["ratio_median"] == pytest.approx(0.5)


def test_a_worker_that_stops_is_reported_with_its_tree():
    w = bl.WorkerProcess(bl.ROOT, "baseline", argv=[sys.executable, "-c", "import sys; sys.exit(3)"])
    with pytest.raises(bl.BaselineError, match=r"baseline bench worker .* stopped \(exit status 3\)"):
        w.request("setup")
    w.close()


# ------------------------------------------------------------------------------ the baseline

@pytest.mark.slow
def test_the_baseline_built_from_the_history_gives_this_trees_segment_loads(tmp_path):
    """a972729 extracted and built (about a minute; a second build is a no-op), then its kernel
    and this tree's on the demo pose, both laws, in two workers: every segment's force and
    torque agree to 1e-9 of that segment's load (the physics is the same; a reformulation of
    the kernel changes round-off only)."""
    try:
        bl.resolve_commit()
    except bl.BaselineError as exc:
        pytest.skip(str(exc))
    said = []
    path = bl.build(dir=tmp_path / "base", progress=said.append)
    assert any("built in" in s for s in said)
    assert (path / bl.STAMP).read_text().startswith("a972729")
    said.clear()
    assert bl.build(dir=path, progress=said.append) == path
    assert said == [f"baseline a972729: up to date in {path}"]
    with bl.WorkerProcess(bl.ROOT, "new") as new, bl.WorkerProcess(path, "baseline") as base:
        for law in ("hypoplastic", "elastic"):
            a, b = new.request("loads", law=law), base.request("loads", law=law)
            for key in ("force", "torque"):
                x, y = np.array(a[key]), np.array(b[key])
                load = np.linalg.norm(y, axis=-1, keepdims=True)
                assert np.all(np.abs(x - y) <= 1e-9 * load), (law, key)
                assert (load > 0).sum() > 20, (law, key)     # most segments carry a load


def test_bench_run_refuses_fewer_than_one_repeat_before_any_work(capsys):
    from harness.cli import main
    assert main(["bench", "run", "--repeats", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "ski-fmu bench: error: --repeats must be at least 1, got 0"
