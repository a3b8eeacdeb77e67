"""The contact kernel's benchmark, which prints figures (not a timed test): ``ski-fmu bench
contact``. The benchmarks of whole runs are harness/bench.py's, those of the FMUs fmu_src/bench.py's."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ._ckernel import N_SEG_OUT, N_TOTALS
from .contact import N_FIELDS
from .ski import N_SEGMENTS

COLD = """
import time
t0 = time.perf_counter()
from ski_fmu.demo import carving_pose, demo_model
model, skis = demo_model(n_sub={n_sub})
pose = carving_pose(skis)
t1 = time.perf_counter()
model.evaluate(*pose)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


# the numba oracle ``bench contact`` times the C kernel beside (it lives with the tests: see its
# module docstring)
ORACLES = Path(__file__).resolve().parent.parent / "tests" / "oracles"


def numba_oracle():
    """tests/oracles/numba_contact.py of the source tree, imported; a RuntimeError of one line if
    it cannot be (an installed copy without the tests, or numba missing)."""
    if not (ORACLES / "numba_contact.py").is_file():
        raise RuntimeError(f"bench contact times the C kernel beside the numba oracle of the tests, "
                           f"not found in {ORACLES}: run it from a source checkout")
    try:
        import numba  # noqa: F401
    except ImportError:
        raise RuntimeError("bench contact times the C kernel beside the numba oracle, which needs "
                           "numba: pip install -e '.[test]'") from None
    if str(ORACLES.parent) not in sys.path:
        sys.path.append(str(ORACLES.parent))             # as pytest imports it: package 'oracles'
    from oracles import numba_contact
    return numba_contact


def numba_kernel_call(numba_contact, model, pose):
    """A function of no arguments: the numba oracle's kernel (module ``numba_contact``, from
    numba_oracle) called directly on ``pose`` for ``model``'s skis and parameters, with detail,
    into buffers of its own (what ``bench contact`` times beside the C kernel)."""
    oracle = numba_contact.Oracle(model)
    par = numba_contact.oracle_par(model.c_params)
    n, ns = model.n_skis, model.n_sub
    out = (np.empty((n, N_SEGMENTS, N_SEG_OUT)), np.empty((n, N_TOTALS)),
           np.empty((n, N_SEGMENTS, ns, N_FIELDS)))
    kernel = numba_contact.contact_kernel
    return lambda: kernel(*pose, oracle.geo, oracle.runs, par, *out)


def _batches(call, repeat: int) -> list[float]:
    """µs per call in 10 batches of repeat / 10 calls."""
    return _interleaved({"call": call}, repeat)["call"]


def _interleaved(calls: dict, repeat: int) -> dict:
    """µs per call of each of ``calls`` (name: function) in 10 batches of repeat / 10 calls,
    the batches of the different calls taking turns (so that a busy machine slows them alike)."""
    n = max(1, repeat // 10)
    out = {name: [] for name in calls}
    for _ in range(10):
        for name, call in calls.items():
            t = time.perf_counter()
            for _ in range(n):
                call()
            out[name].append((time.perf_counter() - t) / n * 1e6)
    return out


def bench_contact(n_sub: int = 16, repeat: int = 20000) -> dict:
    """µs per contact evaluation for 2 skis x 19 segments x n_sub on the demo carving pose: the C
    kernel through ContactModel (evaluate, which allocates; evaluate_into with and without the
    sub-segment detail), the C kernel's own time (the bare ctypes call with prebuilt arguments,
    less that of a call that returns at once) and so the binding's overhead, beside the numba
    oracle's kernel (tests/oracles/numba_contact.py, called directly, detail included) in the
    same run."""
    from .demo import carving_pose, demo_model
    numba_contact = numba_oracle()

    res = subprocess.run([sys.executable, "-c", COLD.format(n_sub=n_sub)], capture_output=True,
                         text=True, check=True)
    t_import, t_first = (float(v) for v in res.stdout.split())
    figures = {"cold_import_s": t_import, "cold_first_evaluate_s": t_first}
    med = statistics.median
    for law in ("hypoplastic", "elastic"):
        model, skis = demo_model(law=law, n_sub=n_sub)
        pose = [np.ascontiguousarray(a) for a in carving_pose(skis)]
        out = model.evaluate(*pose)
        in_snow = int((out.edge_depth > 0).sum())
        f = {"sub_segments": out.edge_depth.size, "in_snow": in_snow}
        full, lean = model.new_result(), model.new_result(detail=False)
        times = {
            "evaluate": lambda: model.evaluate(*pose),
            "into": lambda: model.evaluate_into(*pose, full),
            "into_lean": lambda: model.evaluate_into(*pose, lean),
        }
        for name in ("into", "into_lean"):                   # binds the result's pointers
            times[name]()
        times["call"], call_null = model.bare_calls(full)
        times["call_lean"], _ = model.bare_calls(lean)
        times["call_null"] = call_null                       # returns at once
        times["numba"] = numba_kernel_call(numba_contact, model, pose)
        oracle = numba_contact.Oracle(model)
        # the oracle's numbers to round-off (the kernel computes some values in other forms):
        # within 1e-12 of each field's scale (its largest |value| over the ski's rows)
        got, ref = model.evaluate(*pose).detail, oracle.evaluate(*pose)[1].detail
        scale = np.abs(ref).reshape(-1, ref.shape[-1]).max(axis=0)
        assert np.all(np.abs(got - ref) <= 1e-12 * np.maximum(np.abs(ref), scale)), \
            float(np.max(np.abs(got - ref) / np.maximum(scale, 1e-300)))
        for fn in times.values():
            fn()                                             # warm-up (numba: compile / cache)
        for name, b in _interleaved(times, repeat).items():
            f[name + "_median_us"], f[name + "_min_us"] = med(b), min(b)
        # the kernel alone and the binding's overhead from the best batches (the least disturbed
        # by other work on the machine)
        null = f["call_null_min_us"]
        f["c_kernel_us"] = f["call_min_us"] - null
        f["c_kernel_lean_us"] = f["call_lean_min_us"] - null
        f["binding_overhead_us"] = f["into_min_us"] - f["c_kernel_us"]
        f["binding_overhead_lean_us"] = f["into_lean_min_us"] - f["c_kernel_lean_us"]
        # kept names of earlier versions of this benchmark
        f["median_us"], f["min_us"] = f["evaluate_median_us"], f["evaluate_min_us"]
        figures[law] = f
    print(f"contact evaluation, 2 skis x 19 segments x {n_sub} sub-segments (demo carving pose; "
          "µs, median of 10 batches, best in brackets):")
    for law in ("hypoplastic", "elastic"):
        f = figures[law]
        m = lambda k: f"{f[k + '_median_us']:6.1f} ({f[k + '_min_us']:.1f})"     # noqa: E731
        print(f"  {law}: {f['in_snow']} of {f['sub_segments']} sub-segments in the snow")
        print(f"    C kernel alone      {f['c_kernel_us']:6.1f}         with detail, "
              f"{f['c_kernel_lean_us']:.1f} without (best bare ctypes call less "
              f"{f['call_null_min_us']:.2f} for a call that returns at once)")
        print(f"    numba oracle kernel {m('numba')}  with detail (called directly)")
        print(f"    evaluate_into       {m('into')}  with detail; {m('into_lean')} without "
              f"(new_result(detail=False))")
        print(f"    binding overhead    {f['binding_overhead_us']:6.1f}         with detail, "
              f"{f['binding_overhead_lean_us']:.1f} without (best evaluate_into less the kernel)")
        print(f"    evaluate            {m('evaluate')}  (allocates the result)")
    print(f"  cold start: import + model set-up {t_import:.2f} s, first evaluation {t_first:.3f} s")
    return figures
