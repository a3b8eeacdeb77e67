"""Switchable model extensions: the effect library of the sim-to-real gap diagnosis (DESIGN 8).

Signatures quoted below were measured here with the default engine against the run without the
effect (Eq. 8 between the two simulated tracks, run-time change), Table 1's start and the paper's
fitted snow; "at the end" is where the hypoplastic runs lose grip (WC after 8.9 s, XT after 6.5 s).

An :class:`Effects` value says which unmodelled effects a simulation adds to the paper's model
(``ski_fmu.engine.simulate(..., effects=...)``) and with which parameters; all are off by default
and a simulation without effects is bit-identical to one with ``Effects()``. On the command line
an effect is ``--effect NAME=V[,V...]`` (:func:`parse_effects`), values in the units below.
:data:`EFFECTS` is the one source of truth for names, parameters, units, ranges, physics and the
signature each effect leaves in a track (CLI help and README are made from it).

Physics effects (the diagnosis library)
---------------------------------------
``air_drag=CdA`` (m^2; typical 0.2-0.6, allowed 0..2)
    Aerodynamic drag -1/2 rho CdA |v| v on the sledge's centre of mass (v its velocity, all
    three components as they come; rho = AIR_DENSITY = 1.0 kg/m^3, an estimate for a ski
    resort at about 2000 m). The paper has no drag. Signature: the path hardly moves while the
    skis grip (CdA 0.5 moved the WC track 8 cm, at its end), the run time grows (+0.42 s; DESIGN 8's
    independent generator: +0.43 s), the speed deficit grows with v^2, i.e. late in the run;
    point times fall behind more and more.
``speed_friction=dmu_dv`` (s/m; typical 0..0.01, allowed -0.01..0.03)
    Speed-dependent friction mu = mu0 + dmu_dv v (v the speed of the reference point, updated in
    the contact parameters every step; mu clipped at 0). Signature: like drag but growing with v
    instead of v^2 (WC 0.006 s/m: run time +1.05 s, DESIGN 8: +1.07 s; path 10 cm at the end).
``edge_angle_offset=deg`` (deg; typical -5..5, allowed -15..15)
    Added to the run's edging angle beta (the boot-sole angle of the sledge). The carving radius
    follows Howe's R = r_s cos(beta): a systematic change of curvature from the start, a
    cross-track residual growing along the turn (XT -4 deg: 0.21 m while the skis grip, 0.95 m at
    the end; DESIGN 8: 0.60 m), run time +0.3 s.
``slope_offset=deg`` (deg; typical -1..1, allowed -5..5)
    Added to the slope alpha (a mis-measured or locally different inclination): the
    acceleration changes by about g cos(alpha) delta; the along-track (time) residual grows
    from the start (WC +1 deg: -0.41 s), the track's shape follows through the speed (2 cm while
    the skis grip; the grip is lost earlier: 0.45 m at the end).
``snow_gradient=g`` (1 per 10 m; typical -0.1..0.1, allowed -0.5..0.5)
    H and p* vary along the fall line: H(y) = H0 max(0.1, 1 + g y / 10 m), the same factor
    for p*, y the lower edge point of each sub-segment in S (origin: the reference point's start).
    Signature: inside the grip margin only centimetres (depth follows H; 0.05: WC 11 cm at the
    end, XT 4 cm while gripping and -0.18 s, the grip holds longer); beyond it (softer snow where
    the demand is high, late in the turn) a grip loss: a threshold, not a drift (XT spins out with
    15-18 % softer snow late in the turn).
``plastic_snow=e2_ratio`` (typical 0.85-0.95, allowed 0.5..0.99)
    Switches the hypoplastic unloading law (Eq. 4-5) on, with e2/e_max = e2_ratio and
    e1/e_max = e2_ratio - 0.01 (the paper: 0.90 / 0.89); for an elastic baseline. Signature: the
    tail keeps carving where the elastic law loses grip after the fall line (metres), deeper
    tail penetration.

Construction terms (in the library: what our ski and sledge files only estimate)
--------------------------------------------------------------------------------
The ski and sledge data are estimates (the paper publishes none; DESIGN 3), and the model-form
study (``ski-fmu bench model-form``) found each of these moving the track by 0.3-1.3 m at
defensible values, as much as the physics effects above. Each is a factor on, or an offset to,
an estimate of the shipped files, applied through :class:`ski_fmu.modelform.ModelForm` (the
field named in brackets); a survey's model-form gap is fitted with them.

``bend_fore=factor`` (typical 0.8-1.2, allowed 0.3..3) [bend_scale_fore]
    Bending stiffness of the joints in front of the binding block (their dampers with them).
    Signature: a stiffer forebody carves a longer radius from the start (XT x1.3: 0.38 m while
    gripping, 1.17 m at the end, +0.20 s); WC x1.3: 0.38 m.
``bend_tail=factor`` (typical 0.8-1.2, allowed 0.3..3) [bend_scale_tail]
    The same behind the binding block. Signature: the tail's grip late in the turn (WC x1.3:
    0.63 m while gripping, the grip lost at 9.04 s; x0.7: 0.64 m, kept).
``torsion=factor`` (typical 0.8-1.2, allowed 0.3..3) [torsion_scale]
    Every torsion spring. Signature: the edging angle the snow sees along the ski (WC x0.7:
    0.42 m while gripping, 0.60 m at the end).
``camber=factor`` (typical 0.7-1.3, allowed 0..3) [camber_scale]
    The ski file's camber (the unloaded arch). Signature: where the load sits along the ski
    from the start (WC x0: 1.09 m; x1.5: 0.56 m while gripping, the grip lost at 8.74 s).
``com_height=m`` (typical -0.03..0.03, allowed -0.2..0.3) [com_height_offset]
    Added to the sledge's centre-of-mass height: the load transfer between the skis in the turn
    (XT +3 cm: 0.20 m while gripping, 0.89 m at the end).
``com_lateral=m`` (typical -0.02..0.02, allowed -0.15..0.15) [com_lateral_offset]
    Added to the centre of mass's shift towards the turn centre: the share of the load on the
    inner ski (XT +2 cm outwards: 0.12 m while gripping, 0.93 m at the end, +0.25 s).
``extra_mass=kg`` (kg; allowed -40..100)
    Added to the rigid sledge body's mass (at its centre of mass; inertia unchanged); the start is
    settled with it (0.8 s instead of 0.3 s, engine.EXTRA_MASS_SETTLE_TIME). Signature: deeper
    penetration, hardly any change of run time (gravity and friction scale with the mass; WC
    +20 kg: -0.02 s), but the grip at the end changes (WC holds it: 0.48 m at the end). A heavier
    sledge and a larger edging angle leave nearly the same track (both deepen the edge): a
    verdict naming one of them flags the other.
``plate_binding=on`` (0 or 1: a switch, not a strength)
    The ski bends under the boot instead of the files' rigid binding block (segments 9-12): the
    binding segments are jointed with the ski file's stiffness and the boot sole holds their
    roll (``ModelForm(binding="plate")``), with every joint damper x5 (PLATE_DAMPING: on the
    bending plate the frontal rule of Eq. 4 pumps a flutter that the files' 2 % damping lets
    grow; the model-form study's finding 4). The largest modelling choice of that study: the
    block is a chord of the carved arc, so the middle of the ski never touches the snow, and a
    plate presses evenly, with 40 % more edge capacity. Signature: WC 1.29 m (1.22 m while
    gripping), XT 1.12 m and -0.22 s, the grip kept to the end.

Measurement effect (in the library, but not physics)
----------------------------------------------------
``survey_bias=dx,dy,rot_deg`` (m, m, deg; typical |d| < 0.5 m, |rot| < 2 deg; allowed 5 m, 10 deg)
    A measurement-frame error of the survey: the points are rotated about the origin by rot_deg
    (counter-clockwise seen from +z, i.e. from +x towards +y) and then shifted by (dx, dy).
    Applied to survey points only (``synth``), never to the simulation. Signature: a rigid
    transform of the whole point set: a residual already at the first point (the origin), a
    cross-track residual growing linearly with the distance from the origin for a rotation, no
    run-time change.

Outside the library (blind benchmarks: effects the diagnosis does not know)
--------------------------------------------------------------------------
``hardness_step=rel,y_m`` (1, m; rel allowed -0.9..2, y_m -20..200)
    H and p* multiplied by (1 + rel) for contact points with y > y_m, a smooth (C1) step
    centred on y_m over 0.5 m (ski_fmu.contact.STEP_WIDTH). Signature: a residual with an onset
    where the track crosses y = y_m (WC -0.2 at 20 m: 6 cm while gripping, 0.43 m at the end).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

AIR_DENSITY = 1.0        # kg/m^3: estimate for a ski resort at about 2000 m (1.225 at sea level)
PLATE_DAMPING = 5.0      # plate_binding: factor on the joint dampers (the plate's flutter quiet)


@dataclass(frozen=True)
class EffectInfo:
    """What one effect is: its parameters (names, units, allowed ranges), the typical range, the
    physics, the signature it leaves in a track, and whether the diagnosis library has it."""

    name: str
    params: tuple            # parameter names, in the order of --effect NAME=V1,V2,...
    units: tuple
    ranges: tuple            # allowed (lo, hi) per parameter, inclusive
    typical: str
    physics: str
    signature: str
    library: bool = True     # False: outside the diagnosis library (blind benchmarks only)
    measurement: bool = False  # True: a measurement effect (applied to the survey, not physics)
    construction: bool = False  # True: a construction term (an estimate of the ski/sledge files)


EFFECTS: dict[str, EffectInfo] = {e.name: e for e in (
    EffectInfo("air_drag", ("CdA",), ("m^2",), ((0.0, 2.0),), "0.2-0.6 m^2",
               "aerodynamic drag -1/2 rho CdA |v| v on the sledge's centre of mass "
               f"(rho = {AIR_DENSITY:g} kg/m^3, estimate)",
               "run time grows (WC 0.5 m^2: +0.42 s), speed deficit ~v^2 (late); path a few cm "
               "(WC: 8 cm, at the end)"),
    EffectInfo("speed_friction", ("dmu_dv",), ("s/m",), ((-0.01, 0.03),), "0-0.01 s/m",
               "friction mu = mu0 + dmu_dv v, v the reference point's speed, every step",
               "run time grows (WC 0.006 s/m: +1.05 s), deficit ~v; path a few cm (WC: 10 cm, at "
               "the end)"),
    EffectInfo("edge_angle_offset", ("deg",), ("deg",), ((-15.0, 15.0),), "-5..5 deg",
               "added to the run's edging angle beta (carving radius ~ r_s cos beta)",
               "curvature changed from the start: cross-track residual growing along the turn "
               "(XT -4 deg: 0.21 m while gripping, 0.95 m at the end), run time +0.3 s"),
    EffectInfo("slope_offset", ("deg",), ("deg",), ((-5.0, 5.0),), "-1..1 deg",
               "added to the slope alpha",
               "acceleration changed by ~g cos(alpha) delta: time residual growing from the start "
               "(WC +1 deg: -0.41 s); path 2 cm while gripping, grip loss earlier (0.45 m at the end)"),
    EffectInfo("snow_gradient", ("g",), ("1/10 m",), ((-0.5, 0.5),), "-0.1..0.1 per 10 m",
               "H and p* times max(0.1, 1 + g y / 10 m), y down the fall line from the start",
               "cm while the skis grip (0.05: WC 11 cm, XT 4 cm); beyond the grip margin a grip "
               "loss late in the turn (threshold, not drift)"),
    EffectInfo("plastic_snow", ("e2_ratio",), ("1",), ((0.5, 0.99),), "0.85-0.95",
               "hypoplastic unloading law on, e2/e_max = e2_ratio, e1/e_max = e2_ratio - 0.01",
               "for an elastic baseline: the tail keeps carving after the fall line where the "
               "elastic law spins out (metres); deeper tail"),
    EffectInfo("survey_bias", ("dx", "dy", "rot_deg"), ("m", "m", "deg"),
               ((-5.0, 5.0), (-5.0, 5.0), (-10.0, 10.0)), "dx, dy within 0.5 m, rot within 2 deg",
               "measurement-frame error of the survey: points rotated about the origin by rot_deg "
               "(counter-clockwise from +z), then shifted by (dx, dy); not physics",
               "rigid transform of all points: residual at the first point, growing linearly with "
               "distance for a rotation; no run-time change", measurement=True),
    EffectInfo("hardness_step", ("rel", "y_m"), ("1", "m"), ((-0.9, 2.0), (-20.0, 200.0)),
               "-0.3..0.3 at 10-60 m",
               "H and p* times (1 + rel) for y > y_m (smooth step over 0.5 m centred on y_m)",
               "residual with an onset where the track crosses y = y_m (WC -0.2 at 20 m: 6 cm while "
               "gripping, 0.43 m at the end)", library=False),
    EffectInfo("bend_fore", ("factor",), ("1",), ((0.3, 3.0),), "0.8-1.2",
               "factor on the bending stiffness (and damping) of the joints in front of the binding",
               "carving radius from the start (XT x1.3: 0.38 m while gripping, 1.17 m at the end, "
               "+0.20 s)", construction=True),
    EffectInfo("bend_tail", ("factor",), ("1",), ((0.3, 3.0),), "0.8-1.2",
               "factor on the bending stiffness (and damping) of the joints behind the binding",
               "the tail's grip late in the turn (WC x1.3: 0.63 m while gripping, grip lost at "
               "9.04 s)", construction=True),
    EffectInfo("torsion", ("factor",), ("1",), ((0.3, 3.0),), "0.8-1.2",
               "factor on every torsion spring (and damper)",
               "the edging angle along the ski (WC x0.7: 0.42 m while gripping, 0.60 m at the end)",
               construction=True),
    EffectInfo("camber", ("factor",), ("1",), ((0.0, 3.0),), "0.7-1.3",
               "factor on the ski file's camber",
               "where the load sits along the ski, from the start (WC x0: 1.09 m; x1.5: 0.56 m "
               "while gripping, grip lost at 8.74 s)", construction=True),
    EffectInfo("com_height", ("m",), ("m",), ((-0.2, 0.3),), "-0.03..0.03 m",
               "added to the sledge's centre-of-mass height",
               "load transfer between the skis (XT +3 cm: 0.20 m while gripping, 0.89 m at the end)",
               construction=True),
    EffectInfo("com_lateral", ("m",), ("m",), ((-0.15, 0.15),), "-0.02..0.02 m",
               "added to the centre of mass's shift towards the turn centre",
               "the inner ski's share of the load (XT 2 cm outwards: 0.12 m while gripping, 0.93 m "
               "at the end, +0.25 s)", construction=True),
    EffectInfo("extra_mass", ("kg",), ("kg",), ((-40.0, 100.0),), "0-20 kg",
               "added to the rigid sledge body's mass (inertia unchanged)",
               "deeper penetration; run time hardly changes (WC +20 kg: -0.02 s), the end's grip "
               "changes (0.48 m at the end); mimics a larger edging angle", construction=True),
    EffectInfo("plate_binding", ("on",), ("1",), ((0.0, 1.0),), "0 or 1",
               "the ski bends under the boot (binding segments jointed, their roll held) instead "
               f"of the files' rigid binding block, joint damping x{PLATE_DAMPING:g}",
               "the whole turn: WC 1.29 m (1.22 m while gripping), XT 1.12 m and -0.22 s; the grip "
               "kept to the end (40 % more edge capacity)", construction=True),
)}

#: construction term -> (ModelForm field, how it combines: "scale" multiplies, "offset" adds)
FORM_FIELDS = {"bend_fore": ("bend_scale_fore", "scale"), "bend_tail": ("bend_scale_tail", "scale"),
               "torsion": ("torsion_scale", "scale"), "camber": ("camber_scale", "scale"),
               "com_height": ("com_height_offset", "offset"),
               "com_lateral": ("com_lateral_offset", "offset")}

LIBRARY = tuple(n for n, e in EFFECTS.items() if e.library)
CONSTRUCTION = tuple(n for n, e in EFFECTS.items() if e.construction)


@dataclass(frozen=True)
class Effects:
    """Which effects are on, with their parameters (defaults: no effect). Units as in EFFECTS."""

    air_drag: float = 0.0                    # CdA, m^2
    speed_friction: float = 0.0              # dmu_dv, s/m
    edge_angle_offset: float = 0.0           # deg, added to beta
    slope_offset: float = 0.0                # deg, added to alpha
    snow_gradient: float = 0.0               # relative change of H, p* per 10 m down the fall line
    plastic_snow: float | None = None        # e2_ratio (e1 = e2_ratio - 0.01), None: the law as asked
    survey_bias: tuple = (0.0, 0.0, 0.0)     # dx m, dy m, rot_deg
    hardness_step: tuple | None = None       # (rel, y_m), outside the library
    bend_fore: float = 1.0                   # construction terms: factors and offsets (m)
    bend_tail: float = 1.0
    torsion: float = 1.0
    camber: float = 1.0
    com_height: float = 0.0
    com_lateral: float = 0.0
    extra_mass: float = 0.0                  # kg
    plate_binding: float = 0.0               # 1: the ski bends under the boot (a switch)

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None or v == _DEFAULTS[f.name]:
                continue
            vals = _as_values(f.name, v)
            _check(f.name, vals)
            if f.name == "plate_binding" and vals[0] not in (0.0, 1.0):
                raise ValueError(f"plate_binding is a switch: 0 or 1, got {vals[0]:g}")
            if f.name in ("survey_bias", "hardness_step"):
                object.__setattr__(self, f.name, tuple(vals))
            else:
                object.__setattr__(self, f.name, vals[0])

    # -- queries ----------------------------------------------------------------------------
    def active(self) -> list[str]:
        """Names of the effects that are on, in EFFECTS order."""
        return [n for n in EFFECTS if getattr(self, n) is not None and getattr(self, n) != _DEFAULTS[n]]

    def values(self, name: str) -> tuple:
        """The parameter values of effect ``name`` as a tuple (in EFFECTS[name].params order)."""
        v = getattr(self, name)
        return tuple(v) if isinstance(v, tuple) else (v,)

    def physics_active(self) -> list[str]:
        """The active effects that change the simulation (not the survey)."""
        return [n for n in self.active() if not EFFECTS[n].measurement]

    def apply_form(self, form):
        """``form`` (a :class:`ski_fmu.modelform.ModelForm`, None: the default) with the
        construction terms that are on folded in (the same object when none is)."""
        from dataclasses import replace

        from .modelform import ModelForm
        form = ModelForm() if form is None else form
        change = {}
        for name, (fld, how) in FORM_FIELDS.items():
            v = getattr(self, name)
            if v != _DEFAULTS[name]:
                base = getattr(form, fld)
                change[fld] = base * v if how == "scale" else base + v
        if self.plate_binding == 1.0:
            change.update(binding="plate", damping_scale=form.damping_scale * PLATE_DAMPING)
        return replace(form, **change) if change else form

    def to_specs(self) -> list[str]:
        """The active effects as ``NAME=V[,V...]`` strings (``parse_effects`` reads them back)."""
        return [f"{n}=" + ",".join(_text(v) for v in self.values(n)) for n in self.active()]

    def to_json(self) -> dict:
        """{name: value or [values]} of the active effects ({} when none)."""
        out = {}
        for n in self.active():
            vals = [float(v) for v in self.values(n)]
            out[n] = vals if len(EFFECTS[n].params) > 1 else vals[0]
        return out

    @classmethod
    def from_json(cls, d: dict | None) -> "Effects":
        """Inverse of :meth:`to_json` (a value or a list of values per name); ValueError if bad."""
        if not d:
            return cls()
        if not isinstance(d, dict):
            raise ValueError(f"effects must be a JSON object {{name: value}}, got {d!r}")
        kw = {}
        for name, v in d.items():
            _known(name)
            vals = _as_values(name, v)
            _check(name, vals)
            kw[name] = tuple(vals) if len(EFFECTS[name].params) > 1 else vals[0]
        return cls(**kw)

    def transform_points(self, xy):
        """The survey points (n, 2) with survey_bias applied (rotation about the origin by
        rot_deg counter-clockwise seen from +z, then the shift (dx, dy)); a copy."""
        import numpy as np
        P = np.array(xy, dtype=float).reshape(-1, 2)
        dx, dy, rot = self.survey_bias
        if rot != 0.0:
            c, s = math.cos(math.radians(rot)), math.sin(math.radians(rot))
            P = P @ np.array([[c, s], [-s, c]])        # rows: (c x - s y, s x + c y)
        P[:, 0] += dx
        P[:, 1] += dy
        return P


_DEFAULTS = {f.name: f.default for f in fields(Effects)}


def _text(v: float) -> str:
    """Shortest text that reads back as the same float ("1", "0.05", "-0.3")."""
    v = float(v)
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def _known(name: str) -> None:
    if name not in EFFECTS:
        raise ValueError(f"unknown effect {name!r}: use one of {', '.join(EFFECTS)}")


def _as_values(name: str, v) -> list[float]:
    """Values of one effect as a list of floats of the right length; ValueError if not."""
    _known(name)
    info = EFFECTS[name]
    vals = list(v) if isinstance(v, (tuple, list)) else [v]
    if len(vals) != len(info.params):
        raise ValueError(f"effect {name} takes {len(info.params)} value(s) "
                         f"({','.join(info.params)}), got {len(vals)}")
    out = []
    for p, x in zip(info.params, vals):
        if isinstance(x, bool) or not isinstance(x, (int, float)) and not hasattr(x, "__float__"):
            raise ValueError(f"effect {name}: {p} must be a number, got {x!r}")
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"effect {name}: {p} must be finite, got {x!r}")
        out.append(x)
    return out


def _check(name: str, vals: list[float]) -> None:
    info = EFFECTS[name]
    for p, u, (lo, hi), x in zip(info.params, info.units, info.ranges, vals):
        if not lo <= x <= hi:
            raise ValueError(f"effect {name}: {p} = {x:g} {u} is outside the allowed range "
                             f"[{lo:g}, {hi:g}]")


def parse_effects(specs) -> Effects:
    """Effects from ``NAME=V[,V...]`` strings (the --effect option); one-line ValueErrors for an
    unknown name, a wrong number of values, a non-number, a value out of range or a repeat."""
    kw = {}
    for spec in specs or []:
        if "=" not in spec:
            raise ValueError(f"effect {spec!r} must be NAME=V[,V...] (known: {', '.join(EFFECTS)})")
        name, text = (s.strip() for s in spec.split("=", 1))
        _known(name)
        if name in kw:
            raise ValueError(f"effect {name} given twice")
        info = EFFECTS[name]
        cells = [c.strip() for c in text.split(",")] if text.strip() else []
        if len(cells) != len(info.params):
            raise ValueError(f"effect {name} takes {len(info.params)} value(s) "
                             f"({','.join(info.params)}), got {len(cells)} in {spec!r}")
        vals = []
        for p, c in zip(info.params, cells):
            try:
                vals.append(float(c))
            except ValueError:
                raise ValueError(f"effect {name}: {p} = {c!r} is not a number") from None
        vals = _as_values(name, vals)
        _check(name, vals)
        kw[name] = tuple(vals) if len(info.params) > 1 else vals[0]
    return Effects(**kw)


def effects_help() -> str:
    """One line per effect for CLI help: NAME=PARAMS (units), typical range, what it is."""
    lines = []
    for e in EFFECTS.values():
        tag = "" if e.library else " [not in the diagnosis library]"
        lines.append(f"{e.name}={','.join(e.params)} ({', '.join(e.units)}; typical {e.typical}): "
                     f"{e.physics}{tag}")
    return "\n".join(lines)
