"""Benchmarks that print figures (not timed tests). ``ski-fmu bench contact``."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time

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


def bench_contact(n_sub: int = 16, repeat: int = 20000) -> dict:
    """µs per ContactModel.evaluate for 2 skis x 19 segments x n_sub on the demo carving pose."""
    from .demo import carving_pose, demo_model

    res = subprocess.run([sys.executable, "-c", COLD.format(n_sub=n_sub)], capture_output=True,
                         text=True, check=True)
    t_import, t_first = (float(v) for v in res.stdout.split())
    figures = {"cold_import_s": t_import, "cold_first_evaluate_s": t_first}
    for law in ("hypoplastic", "elastic"):
        model, skis = demo_model(law=law, n_sub=n_sub)
        pose = carving_pose(skis)
        out = model.evaluate(*pose)                      # warm-up (compile or load the cache)
        in_snow = int((out.edge_depth > 0).sum())
        batches = []
        n = max(1, repeat // 10)
        for _ in range(10):
            t = time.perf_counter()
            for _ in range(n):
                model.evaluate(*pose)
            batches.append((time.perf_counter() - t) / n * 1e6)
        figures[law] = {"median_us": statistics.median(batches), "min_us": min(batches),
                        "sub_segments": out.edge_depth.size, "in_snow": in_snow}
    print(f"contact evaluation, 2 skis x 19 segments x {n_sub} sub-segments (demo carving pose):")
    for law in ("hypoplastic", "elastic"):
        f = figures[law]
        print(f"  {law:>11}: {f['median_us']:7.1f} µs per evaluation (median of 10 batches, "
              f"best {f['min_us']:.1f}); {f['in_snow']} of {f['sub_segments']} sub-segments in the snow")
    print(f"  cold start: import + model set-up {t_import:.2f} s, first evaluation {t_first:.3f} s "
          "(numba compiles once, then loads its cache)")
    return figures
