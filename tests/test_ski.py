"""Ski definitions: shipped files, sidecut geometry, the validating loader."""
import json
import math

import numpy as np
import pytest

from ski_fmu import SkiFileError, load_ski, shipped_skis
from ski_fmu.data import make_skis
from ski_fmu.ski import N_JOINTS, N_SEGMENTS

from conftest import DATA


def fit_circle(x, y):
    """Least-squares (Kasa) circle through points; returns the radius."""
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x**2 + y**2
    c = np.linalg.lstsq(A, b, rcond=None)[0]
    xc, yc = c[0] / 2, c[1] / 2
    return math.sqrt(c[2] + xc**2 + yc**2)


def test_shipped_skis_are_flagged_estimates():
    assert {"WC", "XT"} <= set(shipped_skis())
    for name in ("WC", "XT"):
        ski = load_ski(name)
        assert ski.name == name
        assert ski.length.shape == (N_SEGMENTS,) and ski.k_bend.shape == (N_JOINTS,)
        assert ski.estimated is True and "ESTIMATE" in ski.source
        assert 10 in ski.binding_segments


@pytest.mark.parametrize("name, r_s, L_c", [("WC", 32.0, 1.75), ("XT", 12.5, 1.45)])
def test_widths_reproduce_sidecut_radius(name, r_s, L_c):
    ski = load_ski(name)
    assert ski.sidecut_radius == r_s
    assert ski.contact_length == pytest.approx(L_c, rel=1e-5)
    # edge in plan view: half-widths at the body segment boundaries lie on a circle of radius r_s
    x = np.concatenate([ski.segment_front_x[1:], [ski.total_length]]) - ski.length[0]
    half = 0.5 * np.concatenate([ski.width_front[1:], [ski.width_rear[-1]]])
    assert fit_circle(x, half) == pytest.approx(r_s, rel=0.01)
    # and the textbook sidecut-depth approximation R ~ L_c^2 / (8 d) agrees within 2 %
    d = 0.5 * (half[0] + half[-1]) - half.min()
    assert L_c**2 / (8 * d) == pytest.approx(r_s, rel=0.02)
    # widths are continuous from segment to segment
    np.testing.assert_allclose(ski.width_rear[1:-1], ski.width_front[2:], atol=1e-6)


def test_shipped_files_match_their_generator():
    for name in ("WC", "XT"):
        path = DATA.parent.parent / "ski_fmu" / "data" / "skis" / f"{name}.json"
        assert json.loads(path.read_text()) == make_skis.make(name)


def test_ei_profile_matches_design_estimates(wc, xt):
    # the binding plateau carries the centre EI, the shovel joint the shovel EI (DESIGN 3)
    assert wc.EI.max() == pytest.approx(1500, rel=1e-3) and wc.EI[0] == pytest.approx(50, rel=1e-3)
    assert xt.EI.max() == pytest.approx(900, rel=1e-3) and xt.EI[0] == pytest.approx(40, rel=1e-3)
    assert wc.mass.sum() == pytest.approx(1.9 + 1.8, rel=1e-4)


def test_constant_width_ski_loads(straight_ski):
    assert math.isinf(straight_ski.sidecut_radius)
    assert np.all(straight_ski.width_front == 0.07) and np.all(straight_ski.width_rear == 0.07)
    assert straight_ski.total_length == pytest.approx(1.9)


def _bad(tmp_path, mutate):
    d = json.loads((DATA / "straight_ski.json").read_text())
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d["segments"].pop(), ["segments", "19", "18"]),
    (lambda d: d["joints"].pop(), ["joints", "18", "17"]),
    (lambda d: d["segments"][3].__setitem__("length_m", -0.1), ["segments[3].length_m", "positive"]),
    (lambda d: d["segments"][5].pop("width_rear_m"), ["segments[5]", "width_rear_m"]),
    (lambda d: d["joints"][2].pop("torsion_stiffness_Nm_per_rad"), ["joints[2]", "torsion_stiffness"]),
    (lambda d: d["joints"][4].__setitem__("bending_damping_Nms_per_rad", -1), ["joints[4]", "negative"]),
    (lambda d: d.pop("name"), ["missing key 'name'"]),
    (lambda d: d.__setitem__("binding_segments", [9, 11]), ["binding_segments", "consecutive"]),
    (lambda d: d.__setitem__("sidecut_radius_m", "big"), ["sidecut_radius_m", "number"]),
    (lambda d: d["segments"][0].__setitem__("mass_kg", float("nan")), ["segments[0].mass_kg", "finite"]),
])
def test_bad_ski_files_are_refused_naming_the_field(tmp_path, mutate, words):
    with pytest.raises(SkiFileError) as exc:
        load_ski(_bad(tmp_path, mutate))
    for w in words:
        assert w in str(exc.value)
    assert "bad.json" in str(exc.value)


def test_unknown_and_unreadable(tmp_path):
    with pytest.raises(SkiFileError, match="unknown ski 'NOPE'.*WC"):
        load_ski("NOPE")
    p = tmp_path / "broken.json"
    p.write_text("{ not json")
    with pytest.raises(SkiFileError, match="not valid JSON.*line 1"):
        load_ski(p)
