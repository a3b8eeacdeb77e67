"""Issue 17, the skier's actions: the schedule file (DESIGN 7), the actuated sledge (servos as
joint springs) against the rigid one, a lean's load shift, and the shipped S-turn (two edge
changes through flat skis, curvature changing sign twice, no tip, no spin-out)."""
import math

import numpy as np
import pytest

from ski_fmu.engine import simulate
from ski_fmu.schedule import ScheduleError, constant, load_schedule
from harness.reproduce import tail_ratio

S_TURN = "examples/s-turn.csv"


def _write(tmp_path, text, name="s.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_schedule_is_linear_between_rows_and_bad_files_are_one_clear_error(tmp_path):
    s = load_schedule(_write(tmp_path, "# comment\nt_s,edge_angle_deg,lean_m\n0,30,0\n1,-30,0.1\n2,-30,0.1\n"))
    assert s.at(0.25) == pytest.approx((15.0, 0.025)) and s.at(5.0) == (-30.0, 0.1)
    assert s.edge_changes == pytest.approx([0.5])
    for text, words in (("t_s,edge_angle_deg\n0,30\n", "missing lean_m"),
                        ("t_s,edge_angle_deg,lean_m\n0,30,0\n1,x,0\n", "line 3"),
                        ("t_s,edge_angle_deg,lean_m\n0.5,30,0\n", "t_s = 0"),
                        ("t_s,edge_angle_deg,lean_m\n0,30,0\n1,30,0\n1,20,0\n", "increase strictly"),
                        ("t_s,edge_angle_deg,lean_m\n0,85,0\n", "<= 80"),
                        ("t_s,edge_angle_deg,lean_m\n0,30,0.9\n", "lean_m"),
                        ("t_s,edge_angle_deg,lean_m\n0,-30,0\n", "left edges"),
                        ("t_s,edge_angle_deg,lean_m\n", "no rows")):
        with pytest.raises(ScheduleError, match=words):
            load_schedule(_write(tmp_path, text))
    with pytest.raises(ScheduleError, match="cannot read"):
        load_schedule(tmp_path / "absent.csv")


def test_the_actuated_sledge_at_a_constant_schedule_is_the_rigid_one_within_its_servos_compliance():
    """WC with the schedule 35 deg, no lean, against the run without a schedule (skis fixed to
    the sledge): the servos (roll 1e5 N m/rad, the rider on 2e5 N/m springs) give way by 0.02 deg
    and a fraction of a millimetre, so the track agrees within 1.5 cm (measured 1.2 cm; Eq. 8's
    scale is decimetres) and the run time within 1 ms (measured 0.2 ms)."""
    rigid = simulate("WC", progress=False)
    act = simulate("WC", progress=False, schedule=constant(35.0))
    assert act.reached_length and rigid.reached_length
    assert abs(act.run_time - rigid.run_time) < 1e-3                  # measured 0.2 ms
    n = min(len(act.ref), len(rigid.ref))
    assert np.max(np.hypot(*(act.ref[:n] - rigid.ref[:n]).T)) < 0.015   # measured 1.2 cm
    # the edge angle against the snow is the rigid sledge's (which itself rolls by 0.7 deg as
    # the load grows) within 0.1 deg: the servo's own give is 0.02 deg
    assert np.max(np.abs(act.edge_angle[:n] - rigid.edge_angle[:n])) < 0.1
    assert rigid.lean is None and np.max(np.abs(act.lean)) < 1e-3


def test_leaning_forward_loads_the_forebody():
    """WC with the centre of mass 0.15 m forward (lean_m = 0.15 from the start) against no lean:
    the outside ski's tail carries less of its maximum depth while carving."""
    base = simulate("WC", progress=False, schedule=constant(35.0))
    fwd = simulate("WC", progress=False, schedule=constant(35.0, 0.15))
    assert np.median(fwd.lean[len(fwd.lean) // 10:]) == pytest.approx(0.15, abs=2e-3)
    assert tail_ratio(fwd) < tail_ratio(base) - 0.02


def test_the_shipped_s_turn_changes_edges_through_flat_skis_without_tipping_or_spinning():
    """examples/s-turn.csv on WC: left - right - left. The track's curvature changes sign twice
    (each turn's heading swing beyond 10 deg), the skis are flat (|edge angle| < 0.5 deg) at both
    edge changes, the sledge rolls less than 1.5 deg (it does not tip), the attack angle stays
    below 3 deg (no spin-out), and it runs to the track length without diverging."""
    sch = load_schedule(S_TURN)
    res = simulate("WC", progress=False, schedule=sch)
    assert "diverged" not in res.extra and res.reached_length
    assert len(sch.edge_changes) == 2
    for tc in sch.edge_changes:
        k = int(np.argmin(np.abs(res.t - tc)))
        assert np.max(np.abs(res.edge_angle[k])) < 0.5                  # measured 0.1 deg
    # measured: roll 0.7 deg, attack 1.9 deg
    assert np.max(np.abs(res.roll)) < 1.5 and np.max(np.abs(res.attack)) < 3.0
    # heading of travel along the track: down, up, down again (curvature - + -)
    d = np.diff(res.ref, axis=0)
    head = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    t = res.t[1:]
    cuts = [0.0, *sch.edge_changes, t[-1]]
    swings = [head[(t >= a) & (t < b)][-1] - head[(t >= a) & (t < b)][0] for a, b in zip(cuts, cuts[1:])]
    assert swings[0] < -10 and swings[1] > 10 and swings[2] < -10


def test_the_tail_depth_ratio_reads_the_outside_ski_of_either_turn():
    """tail_ratio takes the right ski on the left edges (a left turn) and the left ski on the
    right edges: two records of the same depths mirrored between the skis and the edges give
    the same ratio (the outside ski's tail at half its maximum depth, the inside ski's at a
    fifth), and a constant-beta run (left edges) reads the right ski as before."""
    from types import SimpleNamespace
    outside = np.linspace(1.0, 0.5, 19)            # tail (14-18) about half of the maximum
    inside = np.linspace(1.0, 0.2, 19)
    left_turn = SimpleNamespace(attack=np.zeros(2), t=np.array([1.0, 1.1]),
                                edge_angle=np.full((2, 2), 35.0),
                                depth=np.stack([np.stack([inside, outside])] * 2))
    right_turn = SimpleNamespace(attack=np.zeros(2), t=np.array([1.0, 1.1]),
                                 edge_angle=np.full((2, 2), -35.0),
                                 depth=np.stack([np.stack([outside, inside])] * 2))
    expected = float(outside[14:19].mean())
    assert tail_ratio(left_turn) == pytest.approx(expected)
    assert tail_ratio(right_turn) == pytest.approx(expected)
    assert tail_ratio(right_turn) > tail_ratio(SimpleNamespace(**{**vars(right_turn),
                                                                  "edge_angle": np.full((2, 2), 35.0)}))
