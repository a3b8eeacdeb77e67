"""Ski-snow contact forces of Mössner et al. (Eq. 1-7), DESIGN.md section 4.

Data flow: segment poses -> running surface (G1 Hermite centre line, straight cross lines)
-> n_sub sub-segments per segment -> edge depth, frontal maximum -> pressure law integrated
across the width -> normal, shear and friction forces -> force and torque per segment about
its origin, all in the slope frame S (x across, y down the fall line, z out of the snow).

Geometry of one sub-segment (length L, local width w, edging angle beta, edge depth e_bar):
the base cross line dips at beta; a point at distance sigma from the lower edge along the
base is at local depth u = e_bar - sigma sin(beta). The base is fully in the snow when
e_bar > w sin(beta) (a trapezoidal cross-section). Pressure acts on the horizontal projection
(Eq. 3: F = int p dx dy = H V), so the force per unit length is
    F' = H cos(beta) int_0^sigma_max p~(u(sigma)) d sigma = (H / tan(beta)) [G(e_bar) - G(u_lo)]
with G the antiderivative of the dimensionless pressure p~ = p / H in u (closed form below).

The kernel works ski by ski: ``frames`` (surface.py) checks the inputs and sets up the running
surface; pass 1 (``_edges``, vectorised) finds the lower edge, edging angle and edge tangent of
every sub-segment, independently of each other; pass 2 runs front to tail (the frontal maximum of
Eq. 4 needs the sub-segments in front): edge depth, pressure law, forces and the sums per segment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .ski import N_SEGMENTS, Ski, load_ski
from .surface import (ERR_QUANTITY, ERR_QUAT_NORM, N_CURVE, QUAT_NORM_TOL, curve_piece, frames,
                      point_layout, surface_point)

THIRD = 1.0 / 3.0
SIN_BETA_FLAT = 1e-9     # below this the base is treated as flat (no division by sin(beta))
DEPTH_TOL = 1e-12        # m; a frontal groove deeper by less than this is round-off, not unloading

LAWS = {"elastic": 1, "hypoplastic": 2}


@dataclass(frozen=True)
class Snow:
    """Snow and contact parameters, SI units.

    H        snow hardness, N/m^3 (paper: N/mm^3 = 1e9 N/m^3), Eq. 2
    p_star   ultimate shear pressure, Pa (paper: kPa), Eq. 6
    mu       Coulomb friction coefficient, Eq. 7 (paper: 0.07, Kaps et al. 1996)
    v_star   lateral velocity of the smooth shear crossing, m/s (paper: 0.03)
    e1_ratio, e2_ratio  hypoplastic unloading thresholds e1/e_max, e2/e_max (paper: 0.89, 0.90)
    c_n      viscous normal pressure per penetration rate, Pa s/m (not in the paper; damps the
             one-way frontal rule, see DESIGN 4.9; same for both laws; 0 switches it off)
    v_mu     speed of the smooth friction crossing near zero sliding speed, m/s (not in the paper)
    """

    H: float
    p_star: float
    mu: float = 0.07
    v_star: float = 0.03
    e1_ratio: float = 0.89
    e2_ratio: float = 0.90
    c_n: float = 5.0e5
    v_mu: float = 0.01

    def __post_init__(self):
        for name in ("H", "p_star", "mu", "v_star", "e1_ratio", "e2_ratio", "c_n", "v_mu"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(v):
                raise ValueError(f"Snow.{name} must be a finite number, got {v!r}")
        if self.H <= 0:
            raise ValueError(f"Snow.H (snow hardness) must be positive, got {self.H!r} N/m^3")
        for name in ("p_star", "mu", "c_n"):
            if getattr(self, name) < 0:
                raise ValueError(f"Snow.{name} must not be negative, got {getattr(self, name)!r}")
        for name in ("v_star", "v_mu"):
            if getattr(self, name) <= 0:
                raise ValueError(f"Snow.{name} must be positive, got {getattr(self, name)!r} m/s")
        if not 0.0 < self.e1_ratio < self.e2_ratio < 1.0:
            raise ValueError(f"Snow needs 0 < e1_ratio < e2_ratio < 1, got e1_ratio={self.e1_ratio!r}, "
                             f"e2_ratio={self.e2_ratio!r}")

    @classmethod
    def paper_units(cls, H_N_mm3: float, p_star_kPa: float, **kw) -> "Snow":
        """Build from the paper's units: H in N/mm^3, p* in kPa."""
        return cls(H=H_N_mm3 * 1e9, p_star=p_star_kPa * 1e3, **kw)


class ContactResult:
    """Forces on the segments (slope frame S) and per-sub-segment detail (views of the kernel's
    output buffers).

    Per segment, shape (n_skis, 19[, 3]): ``force`` N, ``torque`` N m about the segment origin,
    ``depth`` m (deepest edge penetration of the segment).
    Per ski, shape (n_skis,): ``Fn``, ``Fs``, ``Ff`` N (total normal force, magnitude of the summed
    shear and of the summed friction force).
    Per sub-segment, shape (n_skis, 19, n_sub[, 3]), front to tail within a segment:
    ``edge_depth`` (m), ``e_max`` (m, deepest edge among the sub-segments in front, Eq. 4),
    ``unloading`` (bool: the hypoplastic unloading branch), ``beta`` (rad, local edging angle),
    ``normal`` (N, along +z), ``shear`` and ``friction`` (N, vectors), ``point`` (where the
    normal force and friction act: the centre of pressure on the base, m), ``edge_point`` (the
    lower edge point, where shear acts, m), ``v_lat`` (m/s, lateral velocity of the edge point).
    """

    def __init__(self, seg_out: np.ndarray, totals: np.ndarray, sub_out: np.ndarray):
        self._seg, self._tot, self._sub = seg_out, totals, sub_out

    force = property(lambda self: self._seg[..., 0:3])
    torque = property(lambda self: self._seg[..., 3:6])
    depth = property(lambda self: self._seg[..., 6])
    Fn = property(lambda self: self._tot[:, 0])
    Fs = property(lambda self: self._tot[:, 1])
    Ff = property(lambda self: self._tot[:, 2])
    edge_depth = property(lambda self: self._sub[..., F_EDGE_DEPTH])
    e_max = property(lambda self: self._sub[..., F_E_MAX])
    unloading = property(lambda self: self._sub[..., F_UNLOADING] > 0.5)
    beta = property(lambda self: np.arcsin(self._sub[..., F_SIN_BETA]))
    normal = property(lambda self: self._sub[..., F_NORMAL])
    v_lat = property(lambda self: self._sub[..., F_V_LAT])
    shear = property(lambda self: self._sub[..., F_SHEAR:F_SHEAR + 3])
    friction = property(lambda self: self._sub[..., F_FRICTION:F_FRICTION + 3])
    point = property(lambda self: self._sub[..., F_POINT:F_POINT + 3])
    edge_point = property(lambda self: self._sub[..., F_EDGE_POINT:F_EDGE_POINT + 3])


# ----------------------------------------------------------------------------- kernel helpers

@numba.njit(cache=True, inline="always", error_model="numpy")
def _smooth_sign(x):
    """Odd, C1 crossing: 1.5 x - 0.5 x^3 on |x| < 1, sign(x) beyond (value 1, slope 0 at |x| = 1)."""
    if x >= 1.0:
        return 1.0
    if x <= -1.0:
        return -1.0
    return x * (1.5 - 0.5 * x * x)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _G(u, u1, u2, k, r1, D):
    """Antiderivative int_0^u p~(u') du' of the dimensionless hypoplastic pressure (Eq. 4,
    continuous reading): p~ = u above u2, k((1-r1)u - r1 D) on (u1, u2], 0 below u1.
    D = 0 (loading) gives u^2/2 (taken directly: the common case)."""
    if u <= u1:
        return 0.0
    if D == 0.0:
        return 0.5 * (u * u)
    b = u if u < u2 else u2
    g = k * (0.5 * (1.0 - r1) * (b * b - u1 * u1) - r1 * D * (b - u1))
    if u > u2:
        g += 0.5 * (u * u - u2 * u2)
    return g


@numba.njit(cache=True, inline="always", error_model="numpy")
def _M(u, u1, u2, k, r1, D):
    """First moment int_0^u u' p~(u') du' (for the centre of pressure); u^3/3 for D = 0."""
    if u <= u1:
        return 0.0
    if D == 0.0:
        return (u * u * u) * THIRD
    b = u if u < u2 else u2
    m = k * ((1.0 - r1) * THIRD * (b * b * b - u1 * u1 * u1) - 0.5 * r1 * D * (b * b - u1 * u1))
    if u > u2:
        m += (u * u * u - u2 * u2 * u2) * THIRD
    return m


@numba.njit(cache=True, inline="always", error_model="numpy")
def _snow_factor(y, grad, y0, step_rel, step_y, inv_step_w):
    """Factor on H and p* at a point y (m, down the fall line in S): the linear gradient
    max(0.1, 1 + grad (y - y0)) (grad per metre) times the smooth hardness step
    1 + step_rel S((y - step_y) / width + 1/2), S the C1 smoothstep 3 s^2 - 2 s^3 on [0, 1]
    (0 below, 1 above: the step is centred on step_y and takes ``width``)."""
    f = 1.0 + grad * (y - y0)
    if f < 0.1:
        f = 0.1
    if step_rel != 0.0:
        u = (y - step_y) * inv_step_w + 0.5
        if u >= 1.0:
            f *= 1.0 + step_rel
        elif u > 0.0:
            f *= 1.0 + step_rel * (u * u * (3.0 - 2.0 * u))
    return f


# fields of the parameter vector ``par`` of the kernel (ContactModel._par): the snow (Snow's
# fields), the law flag, and the snow varying along the slope (ContactModel's snow_gradient,
# hardness_step); P_VARY is nonzero when either of those is on (else the kernel skips them)
(P_H, P_P_STAR, P_MU, P_V_STAR, P_V_MU, P_E1, P_E2, P_C_N, P_LAW, P_VARY, P_GRAD, P_Y0, P_STEP_REL,
 P_STEP_Y, P_STEP_INV_W, P_FORM) = range(16)
N_PAR = 16
# bits of par[P_FORM]: modelling choices DESIGN 4 leaves open (0: the defaults), for the
# model-form study (harness/modelform.py). FORM_CENTROID: the normal force (and friction) acts
# at the centroid of the penetrated area instead of the centre of pressure; FORM_SHEAR_MID: the
# shear acts at, and its lateral velocity is taken at, the centre of the penetrated width
# instead of the lower edge point
FORM_CENTROID, FORM_SHEAR_MID = 1, 2
CONTACT_FORMS = {"centroid": FORM_CENTROID, "shear_mid": FORM_SHEAR_MID}
STEP_WIDTH = 0.5         # m, width of the smooth hardness step (ski_fmu.effects hardness_step)

# fields of the per-sub-segment detail rows (last axis of ``sub_out``)
(F_EDGE_DEPTH, F_E_MAX, F_UNLOADING, F_SIN_BETA, F_NORMAL, F_V_LAT, F_SHEAR, F_FRICTION, F_POINT,
 F_EDGE_POINT) = 0, 1, 2, 3, 4, 5, 6, 9, 12, 15
N_FIELDS = 18
# fields of the sub-segment constants (``geo[s, G_*, j]``, j = i n_sub + k the sub-segment index
# along ski s, front to tail)
G_T, G_LEN, G_WIDTH, G_DW = 0, 1, 2, 3
# fields of the kernel's work rows (``work[W_*, j]``): the geometry handed from pass 1 to pass 2 --
# the lower edge point; the unit vector up the base from the lower edge, whose z is sin(beta);
# the unit edge tangent g in the snow plane (x, y); cos(beta) and 1 / sin(beta)
W_EX, W_EY, W_EZ, W_UPX, W_UPY, W_SIN_BETA, W_GX, W_GY, W_COS_BETA, W_INV_SIN_BETA = range(10)
N_WORK = 10


@numba.njit(cache=True, inline="always", error_model="numpy")
def _edges(curve, runs, geo, work):
    """Pass 1 (DESIGN 4.1-4.2), one ski: running surface, lower edge and edging angle of every
    sub-segment, into work[W_*, j]. ``runs[r]`` = (curve row, first j, end j) of the sub-segments
    on one piece.

    The inner loop is written to be vectorised by LLVM (4 sub-segments per instruction): the
    piece's coefficients are values (no curve memory is read in it), its arrays are indexed
    [row, j] with j last, and j is unsigned (numba then emits no negative-index wrap-around,
    which would hide the unit stride from LLVM). Vectorising does not change the results."""
    for r in range(runs.shape[0]):
        piece = curve_piece(curve, runs[r, 0])
        for j in range(np.uint64(runs[r, 1]), np.uint64(runs[r, 2])):
            # ---- running surface point C, forward tangent T, cross direction Y (DESIGN 4.1)
            cx, cy, cz, Tx, Ty, Tz, Yx, Yy, Yz = surface_point(piece, geo[G_T, j])
            # ---- lower edge, edging angle (DESIGN 4.2)
            side = -1.0 if Yz > 0.0 else 1.0     # +1: the +y_s (left) edge is the lower one
            hw = side * 0.5 * geo[G_WIDTH, j]
            work[W_EX, j] = cx + hw * Yx
            work[W_EY, j] = cy + hw * Yy
            work[W_EZ, j] = cz + hw * Yz
            work[W_UPX, j] = -side * Yx
            work[W_UPY, j] = -side * Yy
            sb = abs(Yz)                         # sin(beta) = -side Y_z, clipped (round-off)
            sb = 1.0 if sb > 1.0 else sb
            work[W_SIN_BETA, j] = sb
            work[W_COS_BETA, j] = math.sqrt(1.0 - sb * sb)
            work[W_INV_SIN_BETA, j] = 1.0 / sb   # used only if sb > SIN_BETA_FLAT
            # ---- edge tangent g in the snow plane, with the sidecut slope (for Eq. 6 and 7)
            half_dw = side * 0.5 * geo[G_DW, j]
            gx = Tx + half_dw * Yx
            gy = Ty + half_dw * Yy
            ng = math.sqrt(gx * gx + gy * gy)
            inv_ng = 1.0 / ng
            work[W_GX, j] = gx * inv_ng if ng > 0.0 else 0.0
            work[W_GY, j] = gy * inv_ng if ng > 0.0 else 1.0


@numba.njit(cache=True, error_model="numpy")
def _contact_kernel(pos, quat, vel, omega, geo, runs, par, seg_out, totals, sub_out):
    """All skis, segments and sub-segments; writes seg_out (n, 19, 7: force, torque, depth),
    totals (n, 3: Fn, |sum Fs|, |sum Ff|) and sub_out (n, 19, n_sub, N_FIELDS). Returns the input
    check's (error code, ski, segment), code 0 if the inputs are valid."""
    H, p_star, mu, v_star, v_mu, r1, r2, c_n = par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7]
    hypo = par[P_LAW] != 0.0                 # the hypoplastic law (else elastic)
    # snow varying along the slope (ski_fmu.effects): a factor on H and p* from the edge point's y
    vary = par[P_VARY] != 0.0
    grad, y0 = par[P_GRAD], par[P_Y0]
    step_rel, step_y, inv_step_w = par[P_STEP_REL], par[P_STEP_Y], par[P_STEP_INV_W]
    form = int(par[P_FORM])
    at_centroid = (form & FORM_CENTROID) != 0
    shear_mid = (form & FORM_SHEAR_MID) != 0
    err = np.zeros(3, dtype=np.int64)
    n_skis, n_seg, n_sub = sub_out.shape[0], sub_out.shape[1], sub_out.shape[2]
    R = np.empty((n_seg, 3, 3))             # columns: x_s, y_s, z_s of each segment in S
    curve = np.empty((n_seg + 1, N_CURVE))   # running-surface rows of one ski (surface.py)
    work = np.empty((N_WORK, n_seg * n_sub))
    k_ramp = r2 / (r2 - r1)
    u1_per_D = r1 / (1.0 - r1)               # Eq. 4: u1 = r1 D / (1 - r1), u2 = r2 D / (1 - r2)
    u2_per_D = r2 / (1.0 - r2)
    inv_v_star = 1.0 / v_star
    inv_v_mu = 1.0 / v_mu
    for s in range(n_skis):
        if not frames(pos, quat, vel, omega, s, R, curve, err):
            return err[0], err[1], err[2]
        _edges(curve, runs[s], geo[s], work)
        # ---- pass 2: edge depth, frontal maximum (Eq. 4), pressure law, forces, sums per segment
        emax_run = 0.0                  # deepest edge among the sub-segments in front (Eq. 4)
        Fn_tot = 0.0
        sfx = 0.0
        sfy = 0.0
        ffx_tot = 0.0
        ffy_tot = 0.0
        for i in range(n_seg):
            fx = 0.0
            fy = 0.0
            fz = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0
            dmax = 0.0
            px0, py0, pz0 = pos[s, i, 0], pos[s, i, 1], pos[s, i, 2]
            vx0, vy0, vz0 = vel[s, i, 0], vel[s, i, 1], vel[s, i, 2]
            wx, wy, wz = omega[s, i, 0], omega[s, i, 1], omega[s, i, 2]
            for k in range(n_sub):
                j = i * n_sub + k
                # ---- edge depth and edging angle (DESIGN 4.2), frontal maximum (Eq. 4)
                ex, ey, ez = work[W_EX, j], work[W_EY, j], work[W_EZ, j]
                upx, upy, sb = work[W_UPX, j], work[W_UPY, j], work[W_SIN_BETA, j]
                eb = -ez if ez < 0.0 else 0.0
                sub_out[s, i, k, F_EDGE_DEPTH] = eb
                sub_out[s, i, k, F_E_MAX] = emax_run
                sub_out[s, i, k, F_SIN_BETA] = sb
                sub_out[s, i, k, F_EDGE_POINT] = ex
                sub_out[s, i, k, F_EDGE_POINT + 1] = ey
                sub_out[s, i, k, F_EDGE_POINT + 2] = ez
                if eb > dmax:
                    dmax = eb
                D = 0.0
                if hypo and emax_run - eb > DEPTH_TOL:
                    D = emax_run - eb
                if eb > emax_run:
                    emax_run = eb
                sub_out[s, i, k, F_UNLOADING] = 1.0 if D > 0.0 else 0.0
                if eb <= 0.0:
                    for c in range(F_NORMAL, F_POINT):
                        sub_out[s, i, k, c] = 0.0
                    sub_out[s, i, k, F_POINT] = ex
                    sub_out[s, i, k, F_POINT + 1] = ey
                    sub_out[s, i, k, F_POINT + 2] = ez
                    continue
                cb = work[W_COS_BETA, j]
                w = geo[s, G_WIDTH, j]
                L = geo[s, G_LEN, j]
                Hl = H                               # local H and p* (snow varying along y)
                pl = p_star
                if vary:
                    f = _snow_factor(ey, grad, y0, step_rel, step_y, inv_step_w)
                    Hl = H * f
                    pl = p_star * f
                # ---- pressure law integrated across the width (Eq. 1-5)
                u1 = u1_per_D * D                # local depth below which p = 0
                u2 = u2_per_D * D                # local depth above which p = H e
                if sb > SIN_BETA_FLAT:
                    inv_sb = work[W_INV_SIN_BETA, j]
                    sig_max = min(w, eb * inv_sb)
                    u_lo = eb - sig_max * sb
                    dG = _G(eb, u1, u2, k_ramp, r1, D) - _G(u_lo, u1, u2, k_ramp, r1, D)
                    Fp = Hl * cb * L * dG * inv_sb                               # Eq. 3 / Eq. 5
                    sig_bar = 0.0
                    if at_centroid:
                        sig_bar = 0.5 * sig_max
                    elif dG > 0.0:
                        dM = _M(eb, u1, u2, k_ramp, r1, D) - _M(u_lo, u1, u2, k_ramp, r1, D)
                        sig_bar = (eb * dG - dM) / (sb * dG)
                    sig_c = 0.0                      # loaded (p > 0) width along the base
                    if eb > u1:
                        sig_c = min(sig_max, (eb - u1) * inv_sb)
                else:                                # flat base: uniform depth across the width
                    pt = 0.0
                    if eb > u2:
                        pt = eb
                    elif eb > u1:
                        pt = k_ramp * ((1.0 - r1) * eb - r1 * D)
                    Fp = Hl * cb * L * w * pt
                    sig_max = w
                    sig_bar = 0.5 * w
                    sig_c = w if pt > 0.0 else 0.0
                qx = ex + sig_bar * upx             # centre of pressure on the base
                qy = ey + sig_bar * upy
                qz = ez + sig_bar * sb
                rex = ex - px0                      # lower edge and centre of pressure relative
                rey = ey - py0                      # to the segment origin
                rez = ez - pz0
                rqx = qx - px0
                rqy = qy - py0
                rqz = qz - pz0
                # velocities: v_e = v + omega x r_e at the edge, v_q = v_e + sig_bar omega x up
                vex = vx0 + wy * rez - wz * rey
                vey = vy0 + wz * rex - wx * rez
                vez = vz0 + wx * rey - wy * rex
                vqx = vex + sig_bar * (wy * sb - wz * upy)
                vqy = vey + sig_bar * (wz * upx - wx * sb)
                vqz = vez + sig_bar * (wx * upy - wy * upx)
                # viscous normal pressure c_n * penetration rate over the loaded area (DESIGN 4.9)
                Fn = Fp - (c_n * cb * sig_c * L) * vqz
                if Fn < 0.0:
                    Fn = 0.0
                # ---- shear (Eq. 6) across the edge tangent g in the snow plane, at the lower
                # edge (or, FORM_SHEAR_MID, at the centre of the penetrated width)
                gx, gy = work[W_GX, j], work[W_GY, j]
                nx, ny = -gy, gx                    # z x g: lateral direction in the snow plane
                if shear_mid:
                    hm = 0.5 * sig_max
                    rex += hm * upx
                    rey += hm * upy
                    rez += hm * sb
                    vsx = vex + hm * (wy * sb - wz * upy)
                    vsy = vey + hm * (wz * upx - wx * sb)
                    vl = vsx * nx + vsy * ny
                else:
                    vl = vex * nx + vey * ny
                Fs = -pl * eb * L * _smooth_sign(vl * inv_v_star)
                sx, sy = Fs * nx, Fs * ny
                # ---- friction (Eq. 7) along the edge tangent, at the centre of pressure
                Ff = -mu * Fn * _smooth_sign((vqx * gx + vqy * gy) * inv_v_mu)
                ffx, ffy = Ff * gx, Ff * gy
                sub_out[s, i, k, F_NORMAL] = Fn
                sub_out[s, i, k, F_V_LAT] = vl
                sub_out[s, i, k, F_SHEAR] = sx
                sub_out[s, i, k, F_SHEAR + 1] = sy
                sub_out[s, i, k, F_SHEAR + 2] = 0.0
                sub_out[s, i, k, F_FRICTION] = ffx
                sub_out[s, i, k, F_FRICTION + 1] = ffy
                sub_out[s, i, k, F_FRICTION + 2] = 0.0
                sub_out[s, i, k, F_POINT] = qx
                sub_out[s, i, k, F_POINT + 1] = qy
                sub_out[s, i, k, F_POINT + 2] = qz
                # ---- sum per segment; torque about the segment origin (DESIGN 4.9)
                fx += sx + ffx
                fy += sy + ffy
                fz += Fn
                tx += rqy * Fn - rqz * ffy - rez * sy
                ty += rqz * ffx - rqx * Fn + rez * sx
                tz += rqx * ffy - rqy * ffx + rex * sy - rey * sx
                Fn_tot += Fn
                sfx += sx
                sfy += sy
                ffx_tot += ffx
                ffy_tot += ffy
            seg_out[s, i, 0] = fx
            seg_out[s, i, 1] = fy
            seg_out[s, i, 2] = fz
            seg_out[s, i, 3] = tx
            seg_out[s, i, 4] = ty
            seg_out[s, i, 5] = tz
            seg_out[s, i, 6] = dmax
        totals[s, 0] = Fn_tot
        totals[s, 1] = math.sqrt(sfx * sfx + sfy * sfy)
        totals[s, 2] = math.sqrt(ffx_tot * ffx_tot + ffy_tot * ffy_tot)
    return err[0], err[1], err[2]


# ----------------------------------------------------------------------------- public model

def _sub_segment_layout(ski: Ski, n_sub: int):
    """Sub-segment constants in the ski's own frame (DESIGN 4.1-4.2), sub-segments j = i n_sub + k
    front to tail: ``geo`` (4, 19 n_sub) with fields G_T (curve parameter), G_LEN (length),
    G_WIDTH (base width), G_DW (d width / d forward distance), and ``runs`` (n_runs, 3): per
    running-surface row (surface.point_layout) the range of j on it (row, first j, end j)."""
    l = ski.length
    n = len(l)
    xs = 0.5 * l[:, None] - (np.arange(n_sub)[None, :] + 0.5) * l[:, None] / n_sub
    row, tpar = point_layout(l, np.repeat(np.arange(n)[:, None], n_sub, axis=1), xs)
    frac = (0.5 * l[:, None] - xs) / l[:, None]             # 0 at the front end, 1 at the rear end
    width = ski.width_front[:, None] + (ski.width_rear - ski.width_front)[:, None] * frac
    dw_fwd = np.repeat(((ski.width_front - ski.width_rear) / l)[:, None], n_sub, axis=1)
    sub_len = np.repeat((l / n_sub)[:, None], n_sub, axis=1)
    geo = np.stack([tpar, sub_len, width, dw_fwd]).reshape(4, n * n_sub)     # fields G_*
    row = row.ravel()
    first = np.flatnonzero(np.r_[True, row[1:] != row[:-1]])
    assert len(set(row[first])) == len(first), "the points of a curve row must be consecutive"
    runs = np.column_stack([row[first], first, np.r_[first[1:], row.size]])
    return geo, runs


class ContactModel:
    """The contact model for one or more skis on a flat snow surface z = 0.

    >>> model = ContactModel([load_ski("WC"), load_ski("WC")], Snow(H=4.0e8, p_star=1.4e5))
    >>> out = model.evaluate(pos, quat, vel, omega)        # doctest: +SKIP

    In a stepping loop, ``res = model.new_result()`` once and then
    ``model.evaluate_into(pos, quat, vel, omega, res)`` each step reuses the buffers.

    Snow varying along the slope (model extensions of ``ski_fmu.effects``; off by default, and
    then the results are bit-identical to a model without them): H and p* of a sub-segment are
    multiplied by a factor of its lower edge point's y in S,
    ``max(0.1, 1 + snow_gradient (y - snow_y0) / 10 m)`` (``snow_gradient``: relative change per
    10 m down the fall line), times ``1 + rel S(y)`` for ``hardness_step=(rel, y_m)``, S a smooth
    (C1) step from 0 to 1 over STEP_WIDTH = 0.5 m centred on y_m. ``set_mu`` changes the
    friction coefficient between evaluations (no allocation).

    ``forms``: alternative readings of DESIGN 4 for the model-form study (names of
    CONTACT_FORMS): ``"centroid"`` applies the normal force and friction at the centroid of the
    penetrated area, ``"shear_mid"`` the shear at the centre of the penetrated width. None by
    default (the centre of pressure, the edge point).
    """

    def __init__(self, skis, snow: Snow, law: str = "hypoplastic", n_sub: int = 16, *,
                 snow_gradient: float = 0.0, snow_y0: float = 0.0, hardness_step=None,
                 forms=()):
        if law not in LAWS:
            raise ValueError(f"unknown contact law {law!r}: use one of {', '.join(LAWS)}")
        if isinstance(n_sub, bool) or not isinstance(n_sub, (int, np.integer)) or n_sub < 1:
            raise ValueError(f"n_sub must be a positive integer, got {n_sub!r}")
        if not isinstance(snow, Snow):
            raise TypeError("snow must be a Snow instance")
        self.skis = [load_ski(s) for s in skis]
        if not self.skis:
            raise ValueError("ContactModel needs at least one ski")
        self.snow = snow
        self.law = law
        self.n_sub = int(n_sub)
        layouts = [_sub_segment_layout(s, self.n_sub) for s in self.skis]
        self._geo = np.ascontiguousarray(np.stack([g for g, _ in layouts]))
        self._runs = np.ascontiguousarray(np.stack([r for _, r in layouts]))
        for name, v in (("snow_gradient", snow_gradient), ("snow_y0", snow_y0)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        step_rel, step_y = 0.0, 0.0
        if hardness_step is not None:
            try:
                step_rel, step_y = (float(v) for v in hardness_step)
            except (TypeError, ValueError):
                raise ValueError(f"hardness_step must be (rel, y_m), got {hardness_step!r}") from None
            if not (math.isfinite(step_rel) and math.isfinite(step_y) and step_rel > -1.0):
                raise ValueError(f"hardness_step (rel, y_m) needs finite values and rel > -1, "
                                 f"got {hardness_step!r}")
        self.snow_gradient = float(snow_gradient)
        self.snow_y0 = float(snow_y0)
        self.hardness_step = None if hardness_step is None else (step_rel, step_y)
        vary = self.snow_gradient != 0.0 or step_rel != 0.0
        sn = snow
        self._par = np.zeros(N_PAR)
        self._par[:P_VARY] = [sn.H, sn.p_star, sn.mu, sn.v_star, sn.v_mu, sn.e1_ratio, sn.e2_ratio,
                              sn.c_n, 1.0 if law == "hypoplastic" else 0.0]
        unknown = [f for f in forms if f not in CONTACT_FORMS]
        if unknown:
            raise ValueError(f"unknown contact form {unknown[0]!r}: use {', '.join(CONTACT_FORMS)}")
        self.forms = tuple(sorted(set(forms)))
        self._par[P_VARY:] = [1.0 if vary else 0.0, self.snow_gradient / 10.0, self.snow_y0,
                              step_rel, step_y, 1.0 / STEP_WIDTH,
                              float(sum(CONTACT_FORMS[f] for f in self.forms))]
        n = self.n_skis
        self._shapes = ((n, N_SEGMENTS, 3), (n, N_SEGMENTS, 4))

    @property
    def n_skis(self) -> int:
        return len(self.skis)

    @property
    def mu(self) -> float:
        """The friction coefficient the next evaluation uses (``snow.mu`` unless ``set_mu``)."""
        return float(self._par[P_MU])

    def set_mu(self, mu: float) -> None:
        """Set the friction coefficient of the next evaluations (e.g. speed-dependent friction,
        updated every step; writes one entry of the parameter vector, no checks beyond Snow's)."""
        self._par[P_MU] = mu

    def snow_factor(self, y) -> np.ndarray:
        """The factor on H and p* at points y (m, in S) of the snow varying along the slope."""
        y = np.asarray(y, dtype=float)
        p = self._par
        if p[P_VARY] == 0.0:
            return np.ones_like(y)
        f = np.vectorize(lambda v: _snow_factor.py_func(v, p[P_GRAD], p[P_Y0], p[P_STEP_REL],
                                                        p[P_STEP_Y], p[P_STEP_INV_W]))
        return f(y).astype(float)

    def new_result(self) -> ContactResult:
        """A ContactResult with fresh (uninitialised) buffers, to be filled by ``evaluate_into``."""
        n, ns = self.n_skis, self.n_sub
        return ContactResult(np.empty((n, N_SEGMENTS, 7)), np.empty((n, 3)),
                             np.empty((n, N_SEGMENTS, ns, N_FIELDS)))

    def evaluate(self, pos, quat, vel, omega) -> ContactResult:
        """Contact forces for segment poses and velocities in S, in a new ContactResult.

        pos (n_skis, 19, 3) m, origin of each segment (centre of its base rectangle);
        quat (n_skis, 19, 4) unit quaternions (w, x, y, z), segment-to-S;
        vel (n_skis, 19, 3) m/s of the segment origin; omega (n_skis, 19, 3) rad/s, in S.
        """
        return self.evaluate_into(pos, quat, vel, omega, self.new_result())

    def evaluate_into(self, pos, quat, vel, omega, result: ContactResult) -> ContactResult:
        """``evaluate`` writing into the buffers of ``result`` (from ``new_result``) and returning
        it: no allocation, for loops that step the model. On a ValueError the contents of
        ``result`` are unspecified."""
        asc = np.ascontiguousarray
        pos = asc(pos, dtype=np.float64)
        quat = asc(quat, dtype=np.float64)
        vel = asc(vel, dtype=np.float64)
        omega = asc(omega, dtype=np.float64)
        s3, s4 = self._shapes
        if pos.shape != s3 or quat.shape != s4 or vel.shape != s3 or omega.shape != s3:
            self._raise_shape(pos, quat, vel, omega)
        seg, tot, sub = result._seg, result._tot, result._sub
        if sub.shape != (s3[0], N_SEGMENTS, self.n_sub, N_FIELDS):
            raise ValueError("result does not belong to this model: make it with new_result()")
        code, s, i = _contact_kernel(pos, quat, vel, omega, self._geo, self._runs, self._par,
                                     seg, tot, sub)
        if code:
            self._raise(code, s, i, quat)
        return result

    def _raise_shape(self, pos, quat, vel, omega):
        for name, a, shape in (("pos", pos, self._shapes[0]), ("quat", quat, self._shapes[1]),
                               ("vel", vel, self._shapes[0]), ("omega", omega, self._shapes[0])):
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")

    def _raise(self, code, s, i, quat):
        code, s, i = int(code), int(s), int(i)
        what = ERR_QUANTITY[code]
        ski = f"ski[{s + 1}] ({self.skis[s].name})"
        if code == ERR_QUAT_NORM:
            norm = float(np.linalg.norm(quat[s, i]))
            raise ValueError(f"{ski}.seg[{i}]: {what} has length {norm:.6g}, not 1 "
                             f"(tolerance {QUAT_NORM_TOL:g})")
        raise ValueError(f"{ski}.seg[{i}]: {what} is not finite (NaN or Inf)")
