"""The FMU variable contract (DESIGN.md section 6): ONE table for every FMU.

The native FMUs' C tables and model descriptions are generated from here (fmu_src/native/build.py),
the container and SSP builders connect them from here and the tests check against it. Naming is FMI 2.0
``structured``: k = 1 (left), 2 (right), i = 0..18.

Value references are the positions in each FMU's list (the generator, fmu_src/native/build.py,
writes each FMU's modelDescription.xml files and its C table from the same list).
"""
from __future__ import annotations

from dataclasses import dataclass

N_SKIS = 2
N_SEG = 19
XYZ = ("x", "y", "z")
WXYZ = ("w", "x", "y", "z")


@dataclass(frozen=True)
class Var:
    name: str
    type: str                  # "Real" | "Integer" | "Enumeration" | "String"
    causality: str             # "input" | "output" | "parameter" | "independent"
    variability: str           # "continuous" | "discrete" | "fixed" | "tunable"
    start: object = None       # start value (inputs, parameters), in SI
    unit: str | None = None
    display_unit: str | None = None
    description: str = ""
    min: float | None = None   # inclusive bound (Real/Integer); checked at fmi2Set*
    max: float | None = None
    min_exclusive: bool = False   # H > 0 etc.: the FMU refuses the bound itself
    declared_type: str | None = None   # Enumeration type name

    @property
    def is_real(self) -> bool:
        return self.type == "Real"


# units and display units declared in the model descriptions: name -> (SI base exponents kg m s A K mol cd rad,
# display units {name: (factor, offset)}: value_display = factor * value_SI + offset)
UNITS = {
    "m": ({"m": 1}, {"mm": 1e3}),
    "m/s": ({"m": 1, "s": -1}, {}),
    "rad/s": ({"s": -1, "rad": 1}, {}),
    "N": ({"kg": 1, "m": 1, "s": -2}, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, {}),
    "N/m3": ({"kg": 1, "m": -2, "s": -2}, {"N/mm3": 1e-9}),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, {"kPa": 1e-3}),
    "Pa.s/m": ({"kg": 1, "m": -2, "s": -1}, {}),
    "deg": ({"rad": 1}, {}),         # the run set-up angles are given in degrees (factor pi/180 to rad)
    "s": ({"s": 1}, {}),
    "kg": ({"kg": 1}, {}),
    "1": ({}, {}),
}
# the degree unit is not SI: its base-unit factor to rad
UNIT_FACTOR = {"deg": 0.017453292519943295}

ENUMERATIONS = {"ContactLaw": [(1, "elastic", "p = H e (Eq. 2)"),
                               (2, "hypoplastic", "hypoplastic unloading (Eq. 4)")]}


def _seg(k: int, i: int) -> str:
    return f"ski[{k}].seg[{i}]"


def pose_variables(causality: str, start=None) -> list[Var]:
    """Segment poses and velocities in the slope frame S: the contact FMU's inputs, the sledge
    FMU's outputs (same names). Ordered ski, segment, quantity, component. ``start``: optional
    start values, shape (2, 19, 13) in the same order (pos 3, quat 4, vel 3, omega 3)."""
    out = []
    for k in (1, 2):
        for i in range(N_SEG):
            s = _seg(k, i)
            st = (lambda j: None) if start is None else (lambda j, row=start[k - 1][i]: float(row[j]))
            out += [Var(f"{s}.pos.{c}", "Real", causality, "continuous", start=st(j),
                        unit="m", description="origin (base centre) of the segment in S")
                    for j, c in enumerate(XYZ)]
            out += [Var(f"{s}.quat.{c}", "Real", causality, "continuous", start=st(3 + j), unit="1",
                        description="unit quaternion segment-to-S (w, x, y, z)") for j, c in enumerate(WXYZ)]
            out += [Var(f"{s}.vel.{c}", "Real", causality, "continuous", start=st(7 + j), unit="m/s",
                        description="velocity of the segment origin in S") for j, c in enumerate(XYZ)]
            out += [Var(f"{s}.omega.{c}", "Real", causality, "continuous", start=st(10 + j), unit="rad/s",
                        description="angular velocity of the segment in S") for j, c in enumerate(XYZ)]
    return out


def default_contact_pose():
    """Start values of the contact FMU's pose inputs, shape (2, 19, 13): two WC skis straight on
    their left edges, touching the snow, 0.30 m apart (outputs are valid from the start)."""
    import math

    import numpy as np

    from ski_fmu import load_ski
    from ski_fmu.geometry import straight_pose
    ski = load_ski("WC")
    p = np.zeros((N_SKIS, N_SEG, 13))
    for s, x in enumerate((-0.15, 0.15)):
        pos, quat = straight_pose(ski, 0.0, math.radians(35.0), origin=(x, 0.0))
        p[s, :, 0:3], p[s, :, 3:7] = pos, quat
    return p


def load_variables(causality: str) -> list[Var]:
    """Snow forces and torques on the segments (S frame, torque about the segment origin); as
    inputs they start at 0 (FMI 2.0: an input has a start value)."""
    out = []
    start = 0.0 if causality == "input" else None
    for k in (1, 2):
        for i in range(N_SEG):
            s = _seg(k, i)
            out += [Var(f"{s}.force.{c}", "Real", causality, "continuous", start=start, unit="N",
                        description="snow force on the segment in S") for c in XYZ]
            out += [Var(f"{s}.torque.{c}", "Real", causality, "continuous", start=start,
                        unit="N.m", description="snow torque on the segment about its origin, "
                        "in S") for c in XYZ]
    return out


# the Real snow parameters of the FMUs, named as ski_fmu.contact.Snow's fields
SNOW_PARAMETERS = ("H", "p_star", "mu", "v_star", "e1_ratio", "e2_ratio", "c_n")


def snow_values(snow) -> dict:
    """A :class:`ski_fmu.contact.Snow` as the FMUs' snow parameter values (SI)."""
    return {k: getattr(snow, k) for k in SNOW_PARAMETERS}


def _snow_parameters() -> list[Var]:
    P = "parameter"
    return [
        Var("law", "Enumeration", P, "fixed", start=2, declared_type="ContactLaw", min=1, max=2,
            description="contact law: 1 elastic, 2 hypoplastic"),
        Var("H", "Real", P, "fixed", start=4.0e8, unit="N/m3", display_unit="N/mm3", min=0.0,
            min_exclusive=True, description="snow hardness (Eq. 2)"),
        Var("p_star", "Real", P, "fixed", start=1.4e5, unit="Pa", display_unit="kPa", min=0.0,
            description="ultimate shear pressure of the snow (Eq. 6)"),
        Var("mu", "Real", P, "fixed", start=0.07, unit="1", min=0.0, description="friction coefficient (Eq. 7)"),
        Var("v_star", "Real", P, "fixed", start=0.03, unit="m/s", min=0.0, min_exclusive=True,
            description="lateral velocity of the smooth shear crossing"),
        Var("e1_ratio", "Real", P, "fixed", start=0.89, unit="1", min=0.0, max=1.0,
            description="hypoplastic unloading: p = 0 below e1 = e1_ratio e_max"),
        Var("e2_ratio", "Real", P, "fixed", start=0.90, unit="1", min=0.0, max=1.0,
            description="hypoplastic unloading: elastic above e2 = e2_ratio e_max"),
        Var("c_n", "Real", P, "fixed", start=5.0e5, unit="Pa.s/m", min=0.0,
            description="viscous normal pressure per penetration rate"),
        Var("n_sub", "Integer", P, "fixed", start=16, min=1, max=256,
            description="sub-segments per segment (paper: 16)"),
    ]


def _ski_parameters() -> list[Var]:
    return [Var("ski_left", "String", "parameter", "fixed", start="WC",
                description="left ski (ski[1]): a shipped name (WC, XT) or a path to a ski JSON"),
            Var("ski_right", "String", "parameter", "fixed", start="WC",
                description="right ski (ski[2]): a shipped name (WC, XT) or a path to a ski JSON")]


def contact_variables() -> list[Var]:
    """SkiSnowContact.fmu / SkiSnowContact3.fmu: poses in, forces out, snow parameters, the
    choice of ``memory``; the independent variable ``time`` last (FMI 3.0 needs one; its value reference comes after all
    the others so that they are today's)."""
    diag = []
    for k in (1, 2):
        diag += [Var(f"ski[{k}].seg[{i}].depth", "Real", "output", "continuous", unit="m",
                     description="deepest edge penetration of the segment") for i in range(N_SEG)]
    for k in (1, 2):
        diag += [Var(f"ski[{k}].{q}", "Real", "output", "continuous", unit="N", description=d)
                 for q, d in (("Fn", "total normal force"), ("Fs", "magnitude of the summed shear force"),
                              ("Ff", "magnitude of the summed friction force"))]
    # after the others (their value references stay), before the time (the table's last); an
    # Integer, not an Enumeration as law is: libcosim does not see Enumeration variables, and
    # there it must be settable
    memory = Var("memory", "Integer", "parameter", "fixed", start=0, min=0, max=1,
                 description="e_max of the hypoplastic unloading (Eq. 4): 0 the paper's frontal "
                 "rule, 1 the snow's memory (a discrete state, advanced once per doStep / "
                 "completed integrator step by the poses given)")
    return [*_snow_parameters(), *_ski_parameters(), *pose_variables("input", default_contact_pose()),
            *load_variables("output"), *diag, memory, _time()]


def sledge_variables() -> list[Var]:
    """Sledge.fmu: forces in, poses out, run set-up; also the snow it settles the start on."""
    P = "parameter"
    setup = [
        Var("slope_deg", "Real", P, "fixed", start=13.0, unit="deg", min=0.0, max=60.0,
            description="slope inclination"),
        Var("edge_angle_deg", "Real", "input", "continuous", start=35.0, unit="deg", min=-90.0,
            max=90.0, description="edging angle of both skis (the boot soles; + on their left "
            "edges, - on their right ones): its value at initialisation (> 0) builds the sledge; "
            "a skier action afterwards (actuated = 1)"),
        Var("heading_deg", "Real", P, "fixed", start=44.0, unit="deg", min=-180.0, max=180.0,
            description="start heading phi from the fall line, positive towards +x"),
        Var("v0", "Real", P, "fixed", start=0.8, unit="m/s", min=0.0, description="start speed"),
        Var("dt", "Real", P, "fixed", start=5e-5, unit="s", min=0.0, max=0.01, min_exclusive=True,
            description="multibody step (the communication step should equal it)"),
        Var("settle_time", "Real", P, "fixed", start=0.3, unit="s", min=0.0,
            description="settling of the start state on the snow (uses the snow parameters)"),
        Var("sledge", "String", P, "fixed", start="default",
            description="sledge: a shipped name or a path to a sledge JSON"),
    ]
    outs = [Var(f"sledge.pos.{c}", "Real", "output", "continuous", unit="m",
                description="centre of mass of sledge and skis in S") for c in XYZ]
    outs += [Var(f"sledge.vel.{c}", "Real", "output", "continuous", unit="m/s",
                 description="velocity of the centre of mass in S") for c in XYZ]
    outs += [Var("track.x", "Real", "output", "continuous", unit="m",
                 description="reference point (right ski seg[10] base centre), x"),
             Var("track.y", "Real", "output", "continuous", unit="m",
                 description="reference point (right ski seg[10] base centre), y"),
             Var("speed", "Real", "output", "continuous", unit="m/s",
                 description="speed of the reference point in the snow plane"),
             Var("track.length", "Real", "output", "continuous", unit="m",
                 description="distance travelled by the reference point")]
    snow = [v for v in _snow_parameters()]
    # appended: the value references above are those of the FMUs before skier actions
    actions = [
        Var("lean_m", "Real", "input", "continuous", start=0.0, unit="m", min=-0.5, max=0.5,
            description="fore/aft lean: the centre of mass's shift along the skis, + forward "
            "(a skier action, actuated = 1)"),
        Var("actuated", "Integer", P, "fixed", start=0, min=0, max=1,
            description="1: servos roll the skis to edge_angle_deg and move the rider's mass "
            "(lean_m and the inclination); 0: the skis are fixed at the start edge angle, lean 0"),
        Var("incline_ref_deg", "Real", P, "fixed", start=35.0, unit="deg", min=0.0, max=80.0,
            min_exclusive=True, description="edge angle at which the sledge file's lateral "
            "centre of mass holds (actuated = 1: the centre of mass follows the edges across)"),
    ]
    return [*setup, *_ski_parameters(), *snow, *load_variables("input"), *pose_variables("output"),
            *outs, *actions, _time()]


# the Sledge's inputs whose value at initialisation builds it (the run's set-up and the start
# state, settled at the first actions), as parameters do; the container and the SSP set
# edge_angle_deg from the top-level parameter of the same name
BUILD_INPUTS = ("edge_angle_deg", "lean_m")


def schedule_variables() -> list[Var]:
    """SkierSchedule.fmu: a schedule table (DESIGN 7) played as the skier actions' signals."""
    return [
        Var("schedule", "String", "parameter", "fixed", start="",
            description="schedule CSV (t_s,edge_angle_deg,lean_m, linear between rows, held "
            "after the last): a path, or empty for the table built into the FMU (resources/)"),
        Var("edge_angle_deg", "Real", "output", "continuous", unit="deg",
            description="edging angle of both skis: + on their left edges, - on their right ones"),
        Var("lean_m", "Real", "output", "continuous", unit="m",
            description="fore/aft lean: the centre of mass's shift along the skis, + forward"),
        _time(),
    ]


def _time() -> Var:
    """The independent variable, the table's last (FMI 3.0 needs one; FMI 2.0 declares none, so
    that its value references are those of the tables before it)."""
    return Var("time", "Real", "independent", "continuous", unit="s", description="simulation time")


def by_name(variables: list[Var]) -> dict[str, int]:
    """name -> value reference (the index in the list)."""
    return {v.name: vr for vr, v in enumerate(variables)}


# top-level variables of the SledgeOnSnow system (container and SSP): name -> [(component, variable)]
SYSTEM_PARAMETERS = ["law", "H", "p_star", "mu", "v_star", "e1_ratio", "e2_ratio", "c_n", "n_sub",
                     "ski_left", "ski_right", "slope_deg", "edge_angle_deg", "heading_deg", "v0", "sledge"]
SYSTEM_OUTPUTS = ["track.x", "track.y", "speed", "track.length", "sledge.pos.x", "sledge.pos.y",
                  "sledge.pos.z", "ski[1].Fn", "ski[2].Fn", "ski[1].Fs", "ski[2].Fs"]
