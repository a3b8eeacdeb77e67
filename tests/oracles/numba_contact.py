"""The numba contact kernel: the independent test oracle of the C kernel (ski_fmu/csrc).

This is the kernel ``ContactModel`` ran before the C port; the C code (ski_kernel.inc) is a
line-by-line port of it. tests/test_ckernel.py compares the two on random poses, and ``Oracle``
evaluates a ContactModel's set-up with it. The running surface (``frames``, ``surface_point``)
is numba_surface's. Same physics, names and units as the module docstring of ski_fmu.contact.

Why here, under tests/: it is a second implementation of the physics, so it lives with the tests
and nothing on the product path imports it (numba is a test dependency, the ``test`` extra).
The one user outside the tests is ``ski-fmu bench contact``, which times the C kernel beside it:
ski_fmu/bench.py loads it from the source tree and says in one line what is missing (numba, or
these files in an installed copy) instead of failing on import.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from ski_fmu.contact import (F_E_MAX, F_EDGE_DEPTH, F_EDGE_POINT, F_FRICTION, F_NORMAL, F_POINT,
                             F_SHEAR, F_SIN_BETA, F_UNLOADING, F_V_LAT, FORM_CENTROID,
                             FORM_SHEAR_MID, N_FIELDS, ContactResult)
from ski_fmu.ski import N_SEGMENTS, Ski
from ski_fmu.surface import N_CURVE, point_layout

from .numba_surface import curve_piece, frames, surface_point

SIXTH = 1.0 / 6.0
DEPTH_TOL = 1e-12        # m; a frontal groove deeper by less than this is round-off, not unloading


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
def _piece(a, b, pa, pb):
    """int_a^b p and int_a^b sigma p dsigma of p linear from pa at a to pb at b: the trapezoid
    and the exact moment rule (every term >= 0 for the pressures here: no cancellation)."""
    return (0.5 * ((b - a) * (pa + pb)),
            (b - a) * (a * (2.0 * pa + pb) + b * (pa + 2.0 * pb)) * SIXTH)


@numba.njit(cache=True, inline="always", error_model="numpy")
def snow_factor(y, grad, y0, step_rel, step_y, inv_step_w):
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


# fields of the parameter vector ``par`` of the kernel (``Oracle.par``): the snow (Snow's
# fields), the law flag, and the snow varying along the slope (ContactModel's snow_gradient,
# hardness_step); P_VARY is nonzero when either of those is on (else the kernel skips them);
# P_FORM holds the bits of ski_fmu.contact.CONTACT_FORMS
(P_H, P_P_STAR, P_MU, P_V_STAR, P_V_MU, P_E1, P_E2, P_C_N, P_LAW, P_VARY, P_GRAD, P_Y0, P_STEP_REL,
 P_STEP_Y, P_STEP_INV_W, P_FORM) = range(16)
N_PAR = 16

# fields of the sub-segment constants (``geo[s, G_*, j]``, j = i n_sub + k the sub-segment index
# along ski s, front to tail)
G_T, G_LEN, G_WIDTH, G_DW = 0, 1, 2, 3
# fields of the kernel's work rows (``work[W_*, j]``): the geometry handed from pass 1 to pass 2 --
# the lower edge point; the unit vector up the base from the lower edge, whose z is sin(beta);
# the unit edge tangent g in the snow plane (x, y); cos(beta)
W_EX, W_EY, W_EZ, W_UPX, W_UPY, W_SIN_BETA, W_GX, W_GY, W_COS_BETA = range(9)
N_WORK = 9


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
            # cos(beta) from the horizontal components: accurate at every angle
            work[W_COS_BETA, j] = math.sqrt(Yx * Yx + Yy * Yy)
            # ---- edge tangent g in the snow plane, with the sidecut slope (for Eq. 6 and 7)
            half_dw = side * 0.5 * geo[G_DW, j]
            gx = Tx + half_dw * Yx
            gy = Ty + half_dw * Yy
            ng = math.sqrt(gx * gx + gy * gy)
            inv_ng = 1.0 / ng
            work[W_GX, j] = gx * inv_ng if ng > 0.0 else 0.0
            work[W_GY, j] = gy * inv_ng if ng > 0.0 else 1.0


@numba.njit(cache=True, error_model="numpy")
def contact_kernel(pos, quat, vel, omega, geo, runs, par, seg_out, totals, sub_out):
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
    curve = np.empty((n_seg + 1, N_CURVE))   # running-surface rows of one ski (numba_surface)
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
                    f = snow_factor(ey, grad, y0, step_rel, step_y, inv_step_w)
                    Hl = H * f
                    pl = p_star * f
                # ---- pressure law integrated across the width (Eq. 1-5)
                u1 = u1_per_D * D                # local depth below which p = 0
                u2 = u2_per_D * D                # local depth above which p = H e
                # along the base, sigma from the lower edge: depth u = eb - sigma sb down to
                # u_lo at the penetrated width sig_max; p~(u) piecewise linear (u above u2, the
                # ramp k((1-r1)u - r1 D) on (u1, u2], 0 below u1), integrated piece by piece
                # (the paper's closed forms (G(eb) - G(u_lo)) / sb cancel on a nearly flat
                # base; these do not, and give the flat base's uniform depth at sb = 0)
                if eb < w * sb:                     # the upper edge above the snow
                    sig_max = eb / sb
                    u_lo = 0.0
                else:
                    sig_max = w
                    u_lo = eb - w * sb
                if D == 0.0:                        # loading, the elastic law: one piece
                    I, J = _piece(0.0, sig_max, eb, u_lo)
                    sig_c = sig_max
                else:
                    s2, uB = sig_max, u_lo          # where u = u2 (clamped to the width)
                    if eb - u2 <= 0.0:
                        s2, uB = 0.0, eb
                    elif eb - u2 < sig_max * sb:
                        s2, uB = (eb - u2) / sb, u2
                    s1, pB1 = sig_max, k_ramp * ((1.0 - r1) * u_lo - r1 * D)   # where u = u1
                    if eb - u1 <= 0.0:
                        s1 = 0.0
                    elif eb - u1 < sig_max * sb:
                        s1, pB1 = (eb - u1) / sb, 0.0
                    IA, JA = _piece(0.0, s2, eb, uB)
                    IB, JB = _piece(s2, s1, k_ramp * ((1.0 - r1) * uB - r1 * D), pB1)
                    I, J = IA + IB, JA + JB
                    sig_c = s1                      # loaded (p > 0) width along the base
                Fp = Hl * cb * L * I                                             # Eq. 3 / Eq. 5
                sig_bar = 0.0
                if at_centroid:
                    sig_bar = 0.5 * sig_max
                elif I > 0.0:
                    sig_bar = J / I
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



def oracle_par(p) -> np.ndarray:
    """The kernel's parameter vector (P_*) from the C kernel's parameters ``p``
    (ski_fmu._ckernel.Params, ContactModel.c_params)."""
    par = np.zeros(N_PAR)
    par[:P_VARY] = [p.H, p.p_star, p.mu, p.v_star, p.v_mu, p.e1_ratio, p.e2_ratio, p.c_n,
                    1.0 if p.law == 2 else 0.0]
    vary = p.grad != 0.0 or p.step_rel != 0.0
    par[P_VARY:] = [1.0 if vary else 0.0, p.grad, p.y0, p.step_rel, p.step_y, 1.0 / p.step_width,
                    float(p.form)]
    return par


class Oracle:
    """The numba kernel set up like a ContactModel (its skis, n_sub and current parameters,
    read at each evaluation)."""

    def __init__(self, model):
        self.model = model
        layouts = [_sub_segment_layout(s, model.n_sub) for s in model.skis]
        self.geo = np.ascontiguousarray(np.stack([g for g, _ in layouts]))
        self.runs = np.ascontiguousarray(np.stack([r for _, r in layouts]))

    def evaluate(self, pos, quat, vel, omega):
        """(code, ski, segment) of the input check and a ContactResult (its contents unspecified
        if code != 0)."""
        m = self.model
        n = m.n_skis
        res = ContactResult(np.empty((n, N_SEGMENTS, 7)), np.empty((n, 3)),
                            np.empty((n, N_SEGMENTS, m.n_sub, N_FIELDS)))
        asc = np.ascontiguousarray
        code, s, i = contact_kernel(asc(pos, dtype=float), asc(quat, dtype=float),
                                     asc(vel, dtype=float), asc(omega, dtype=float), self.geo,
                                     self.runs, oracle_par(m.c_params), res._seg, res._tot, res._sub)
        return (int(code), int(s), int(i)), res
