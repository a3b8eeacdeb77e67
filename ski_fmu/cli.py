"""The ``ski-fmu`` command line (DESIGN.md section 9).

Errors from bad input are one line on stderr and exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


class UserError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


def _cmd_demo(args) -> int:
    import numpy as np

    from .demo import carving_pose, demo_model

    results = {}
    for law in ("elastic", "hypoplastic"):
        model, skis = demo_model(law=law, ski=args.ski)
        out = model.evaluate(*carving_pose(skis))
        results[law] = out
    hy, el = results["hypoplastic"], results["elastic"]
    print(f"Contact forces of a demo pose: two {args.ski} skis bent to Howe's radius on a 35 deg edge,")
    print("right (outside) ski 1.2 mm deep, left 0.6 mm (about the sledge weight); paper's fitted WC snow H = 0.40 N/mm^3, "
          "p* = 140 kPa; slope frame S.")
    print(f"{'seg':>4} {'depth mm':>9} | {'Fz hypo N':>10} {'Fx hypo N':>10} | {'Fz elast N':>10} {'Fx elast N':>10}")
    for i in range(19):
        print(f"{i:>4} {1e3 * hy.depth[1, i]:9.2f} | {hy.force[1, i, 2]:10.1f} {hy.force[1, i, 0]:10.1f} |"
              f" {el.force[1, i, 2]:10.1f} {el.force[1, i, 0]:10.1f}")
    for name, out in results.items():
        print(f"{name:>12}: Fn = {out.Fn[1]:8.1f} N (right), {out.Fn[0]:8.1f} N (left); "
              f"shear {out.Fs[1]:8.1f} N; friction {out.Ff[1]:6.1f} N")
    if args.json:
        Path(args.json).write_text(json.dumps({
            law: {"Fn_N": out.Fn.tolist(), "Fs_N": out.Fs.tolist(), "Ff_N": out.Ff.tolist(),
                  "force_N": out.force.tolist(), "torque_Nm": out.torque.tolist(),
                  "depth_m": out.depth.tolist()} for law, out in results.items()}, indent=1))
    if args.out:
        from .plots import plot_contact_detail
        path = plot_contact_detail(results, Path(args.out) / "demo_contact.png", ski_index=1)
        print(f"plot: {path}")
    return 0 if np.isfinite(hy.Fn).all() else 1


def _cmd_bench(args) -> int:
    from . import bench
    if args.what == "contact":
        bench.bench_contact(n_sub=args.n_sub, repeat=args.repeat)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ski-fmu", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="contact forces of a demo carving pose (both laws)")
    d.add_argument("--ski", default="WC", help="shipped ski name or ski JSON path (default WC)")
    d.add_argument("--json", help="write the forces as JSON to this file")
    d.add_argument("--out", default="out", help="folder for the plot (default: out)")
    d.set_defaults(func=_cmd_demo)
    b = sub.add_parser("bench", help="benchmarks that print figures")
    b.add_argument("what", choices=["contact"], help="contact: µs per contact evaluation")
    b.add_argument("--n-sub", type=int, default=16)
    b.add_argument("--repeat", type=int, default=20000)
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (UserError, ValueError, FileNotFoundError) as exc:
        print(f"ski-fmu {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
