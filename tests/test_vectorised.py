"""The kernel's hot loops are vectorised in the library the package loads: a fact about the
compiled code that no timing shows reliably on a shared machine, and that GCC's if-conversion
has twice lost to a harmless-looking change of the source (measured then: the primal 11 -> 15 µs,
primal + the engine's tangent 67 -> 130 µs; docs/performance.md). Checked on the AVX2 clones of
the sub-segment passes (GCC on x86-64 Linux, see SKC_HOT in ski_contact.c), from the library's
disassembly: the share of scalar double arithmetic (``v...sd``) among all double arithmetic.
Vectorised, it is 0-7 % (the per-segment values around the loops); the build whose loops ran
scalar (the ramp without its select, docs/performance.md) had 75 % in each of the loads passes."""
from __future__ import annotations

import re
import shutil
import subprocess
from collections import Counter

import pytest

from ski_fmu import _ckernel as ck

# the sub-segment passes of the primal, the single-direction tangent and the block tangent
HOT = ("edges", "ski_forces", "tan1_edges", "tan1_ski_forces", "tanb_edges", "tanb_ski_forces")
SCALAR_SHARE_MAX = 0.15
ARITH = re.compile(r"\sv(?:add|sub|mul|div|sqrt|max|min|fn?m(?:add|sub)\d*)(sd|pd)\s")


def _arithmetic_by_function(path) -> dict[str, Counter]:
    out = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(path)], capture_output=True,
                         text=True, check=True).stdout
    counts: dict[str, Counter] = {}
    name = None
    for line in out.splitlines():
        m = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
        if m:
            name = m.group(1)
            continue
        a = ARITH.search(line)
        if a and name is not None:
            counts.setdefault(name, Counter())[a.group(1)] += 1
    return counts


@pytest.mark.skipif(shutil.which("objdump") is None, reason="needs objdump (binutils)")
def test_the_sub_segment_loops_run_vectorised():
    counts = _arithmetic_by_function(ck.library_path())
    clones = {f: counts.get(f + ".avx2") for f in HOT}
    if not any(clones.values()):
        pytest.skip("no AVX2 clones in this build (not GCC on x86-64 Linux, or SKC_NO_CLONES)")
    shares = {}
    for f, c in clones.items():
        assert c is not None, f"{f}.avx2 is missing from {ck.library_path()}"
        shares[f] = c["sd"] / (c["sd"] + c["pd"])
    print("scalar share of the double arithmetic:", {f: round(s, 4) for f, s in shares.items()})
    assert all(s <= SCALAR_SHARE_MAX for s in shares.values()), shares
