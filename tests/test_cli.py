"""The command line: main job, benchmarks' presence, one-line errors."""
import json
import subprocess
import sys

import numpy as np


def run(*args):
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True)


def test_demo_writes_forces_and_plot(tmp_path):
    res = run("demo", "--json", str(tmp_path / "d.json"), "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    d = json.loads((tmp_path / "d.json").read_text())
    hy, el = d["hypoplastic"], d["elastic"]
    # the hypoplastic pressure never exceeds the elastic one pointwise: totals obey the same order
    assert np.all(np.array(hy["Fn_N"]) <= np.array(el["Fn_N"]) + 1e-9)
    # equal edge depths give equal shear (Eq. 6 does not depend on the law)
    np.testing.assert_allclose(hy["Fs_N"], el["Fs_N"], rtol=1e-9)
    # the outside (right) ski is the deeper and more loaded one
    assert hy["Fn_N"][1] > hy["Fn_N"][0]
    assert (tmp_path / "demo_contact.png").stat().st_size > 10_000


def test_bad_input_is_one_line_not_a_traceback():
    res = run("demo", "--ski", "NOPE")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert res.stderr.strip().count("\n") == 0 and "unknown ski 'NOPE'" in res.stderr


def test_simulate_bad_input_is_one_line(tmp_path):
    bad = tmp_path / "run.json"
    bad.write_text('{"name": "X", "ski": "WC", "measured_snow": {}}')
    for args, words in ((["simulate", "WC", "--v0", "-1"], "--v0"),
                        (["simulate", "WC", "--H", "-0.1"], "--H"),
                        (["simulate", str(bad)], "missing key 'phi_deg'"),
                        (["simulate", "NOPE"], "unknown run 'NOPE'")):
        res = run(*args)
        assert res.returncode == 2, res.stderr
        assert "Traceback" not in res.stderr and words in res.stderr
        assert res.stderr.strip().count("\n") == 0
