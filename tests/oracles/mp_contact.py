"""The contact model in high precision: the reference of the accuracy test (tests/test_accuracy.py).

The physics of the numba oracle (numba_contact, numba_surface; DESIGN.md 4, the paper's Eq. 1-7)
evaluated with 40 significant digits (``DIGITS``) from the double inputs converted exactly: the
quaternion's rotation, the running surface (Hermite cubic with tangent length chord /
cos^2(theta/4), straight extensions), the sub-segment layout (the oracle's doubles,
``Oracle.geo``), the cross direction by Gram-Schmidt, the lower edge, sin(beta), the edge tangent
with the sidecut slope, the edge depth, the hypoplastic frontal maximum with DEPTH_TOL, the
pressure law through the paper's closed forms G, M (Eq. 3-5) -- not reformulated: 40 digits
absorb their cancellation on a nearly flat base (at sin(beta) = 1e-12 they lose some 10 digits)
-- with the flat-base formula only where sin(beta) is exactly 0, cos(beta), the normal damping,
shear (Eq. 6), friction (Eq. 7), the snow factor and the form flags; the sums per segment and per
ski. Results are doubles rounded from the exact ones (``RefResult``).

``Reference.derivatives`` gives the directional derivatives of the outputs by a central difference
at ``FD_DIGITS`` = 60 digits with step ``FD_STEP`` = 1e-25 (truncation ~ h^2 f''' / f', below
1e-26 even where sin(beta) = 1e-12 sets the scale; round-off ~ 1e-60 times the closed forms'
cancellation, 1e10 at most, over h: ~ 1e-25), in the C tangent's convention: the quaternion
direction acts through the normalisation q / |q| (its part along q drops out).

Arithmetic: gmpy2's mpfr where gmpy2 is installed (some four times faster than mpmath's mpf with
gmpy2 as its backend; a few ms an evaluation of 38 sub-segments), mpmath otherwise
(``backend_name="mpmath"``): the same operations in the same precision; test_accuracy checks that
the two agree. The closed forms need w sin(beta) / e_bar >= 1e-20 (they lose log10 of its
inverse in digits; the reference refuses less). Branches are taken on the high-precision
values, so the reference is the exact model's value at the given doubles (where a pose sits
within round-off of a branch boundary the C kernel may take the other side: ``RefResult.kink``
says how far each sub-segment is from its nearest one).
"""
from __future__ import annotations

import math

import numpy as np

from ski_fmu.contact import FORM_CENTROID, FORM_SHEAR_MID
from ski_fmu.ski import N_SEGMENTS

from .numba_contact import DEPTH_TOL, G_DW, G_LEN, G_T, G_WIDTH, Oracle

DIGITS = 40            # significant digits of an evaluation
FD_DIGITS = 60         # of the central differences
FD_STEP = 1e-25        # their step, in units of the direction
SNOW_FACTOR_MIN = 0.1  # the snow factor's floor (numba_contact.snow_factor)

# per-sub-segment contributions (RefResult.sub, last axis): force (3), torque about the segment
# origin (3), N, N m; and the fields of RefResult.info
(I_EZ, I_EB, I_EMAX, I_DRAW, I_D, I_SB, I_W, I_SIGMAX, I_U1, I_U2, I_ULO, I_FP, I_FNRAW, I_XS,
 I_XF, I_CAP, I_GAP, I_FAC) = range(18)
N_INFO = 18
# the branch boundaries RefResult.kink measures the distance to (its names, by index)
KINKS = ("edge entering the snow", "base fully penetrated", "DEPTH_TOL", "tie of the frontal maximum",
         "e_bar = u1", "e_bar = u2", "u_lo = u1", "u_lo = u2", "Fn clipped to 0", "|x_shear| = 1",
         "|x_friction| = 1", "snow factor floor")


class _Gmpy2:
    name = "gmpy2"

    def __init__(self):
        import gmpy2
        zero = gmpy2.mpfr(0)
        # a double or int exactly, rounded to the context's precision (which it fits): ten
        # times faster than gmpy2.mpfr(x)
        self.num = zero.__add__
        self.sqrt, self._g = gmpy2.sqrt, gmpy2

    def precision(self, digits):
        # bits for ``digits`` significant decimal digits and a few guard bits
        return self._g.context(precision=int(math.ceil(digits * math.log2(10))) + 8)


class _Mpmath:
    name = "mpmath"

    def __init__(self):
        import mpmath
        self.num, self.sqrt, self._m = mpmath.mpf, mpmath.sqrt, mpmath

    def precision(self, digits):
        return self._m.workdps(digits)


def backend(name=None):
    """The arithmetic: "gmpy2", "mpmath", or None (gmpy2 if installed, else mpmath)."""
    if name == "mpmath":
        return _Mpmath()
    if name == "gmpy2":
        return _Gmpy2()
    try:
        return _Gmpy2()
    except ImportError:
        return _Mpmath()


class RefResult:
    """The reference's outputs as doubles (rounded from the high-precision values), the shapes of
    ContactResult's: ``seg`` (n_skis, 19, 7: force, torque, depth), ``totals`` (n_skis, 3: Fn,
    |sum Fs|, |sum Ff|), ``sub`` (n_skis, 19, n_sub, 6: each sub-segment's force and torque,
    the terms of the segment's sums), ``info`` (n_skis, 19, n_sub, N_INFO: I_* fields, the
    quantities the branches decide on) and ``kink`` (n_skis, 19, n_sub, len(KINKS)): the
    relative distance of each sub-segment from each branch boundary (inf where it has none)."""

    def __init__(self, seg, totals, sub, info=None, kink=None):
        self.seg, self.totals, self.sub, self.info, self.kink = seg, totals, sub, info, kink

    force = property(lambda self: self.seg[..., 0:3])
    torque = property(lambda self: self.seg[..., 3:6])
    depth = property(lambda self: self.seg[..., 6])


class Reference:
    """The contact model of a ContactModel (its skis, n_sub, law, snow, forms and snow variation,
    read at construction) in high precision."""

    def __init__(self, model, backend_name=None):
        self.bk = backend(backend_name)
        self.n_skis, self.n_sub = model.n_skis, model.n_sub
        oracle = Oracle(model)                  # the sub-segment layout: the oracle's doubles
        n_j = N_SEGMENTS * self.n_sub
        self.geo = [[[float(v) for v in oracle.geo[s, f, :n_j]] for f in (G_T, G_LEN, G_WIDTH, G_DW)]
                    for s in range(self.n_skis)]
        self.rows = []
        for s in range(self.n_skis):
            row = [0] * n_j
            for r, first, end in oracle.runs[s]:
                for j in range(int(first), int(end)):
                    row[j] = int(r)
            self.rows.append(row)
        p = model.c_params
        self.par = {k: float(getattr(p, k)) for k in ("H", "p_star", "mu", "v_star", "v_mu",
                                                      "e1_ratio", "e2_ratio", "c_n", "grad", "y0",
                                                      "step_rel", "step_y", "step_width")}
        self.hypo = p.law == 2
        self.form = int(p.form)
        self.vary = p.grad != 0.0 or p.step_rel != 0.0

    # ------------------------------------------------------------------------- public

    def evaluate(self, pos, quat, vel, omega, digits=DIGITS) -> RefResult:
        """The outputs at a pose (arrays of ContactModel.evaluate's shapes), with info and kink."""
        with self.bk.precision(digits):
            x = self._inputs(pos, quat, vel, omega)
            geo = self._geometry(x[0], x[1])
            seg, tot, sub, info = self._loads(geo, x[0], x[2], x[3])
            out = RefResult(*(_doubles(a) for a in (seg, tot, sub, info)))
        out.kink = self._kinks(out.info)
        return out

    def derivative(self, pos, quat, vel, omega, dpos=None, dquat=None, dvel=None, domega=None,
                   digits=FD_DIGITS, h=FD_STEP) -> RefResult:
        """``derivatives`` along one direction."""
        return self.derivatives(pos, quat, vel, omega, [(dpos, dquat, dvel, domega)], digits, h)[0]

    def derivatives(self, pos, quat, vel, omega, directions, digits=FD_DIGITS, h=FD_STEP):
        """Directional derivatives of ``seg``, ``totals``, ``sub`` and of info's I_XS and I_XF
        (the smooth crossings' arguments; NaN above the snow and in the other fields) along
        each direction (dpos, dquat, dvel, domega) (None: 0) of ``directions``, by central
        differences at ``digits`` with step ``h``; a list of RefResult (no ``kink``). A
        direction with no pose part reuses the pose's geometry (the velocities do not move
        it)."""
        out = []
        with self.bk.precision(digits):
            x = self._inputs(pos, quat, vel, omega)
            hh = self.bk.num(h)
            inv = 1 / (2 * hh)
            geo = None
            for direction in directions:
                d = [None if a is None or not np.any(a) else self._flat(a) for a in direction]

                def shifted(sign):
                    return [xk if dk is None else [a + sign * hh * b for a, b in zip(xk, dk)]
                            for xk, dk in zip(x, d)]

                plus, minus = shifted(1), shifted(-1)
                if d[0] is None and d[1] is None:
                    geo = self._geometry(x[0], x[1]) if geo is None else geo
                    gp = gm = geo
                else:
                    gp, gm = self._geometry(plus[0], plus[1]), self._geometry(minus[0], minus[1])
                fp = self._loads(gp, plus[0], plus[2], plus[3])
                fm = self._loads(gm, minus[0], minus[2], minus[3])
                res = [_central(a, b, inv) for a, b in zip(fp[:3], fm[:3])]
                info = np.full(res[2].shape[:-1] + (N_INFO,), np.nan)
                info[..., [I_XS, I_XF]] = _central([[[[k[I_XS], k[I_XF]] for k in sub] for sub in ski]
                                                    for ski in fp[3]],
                                                   [[[[k[I_XS], k[I_XF]] for k in sub] for sub in ski]
                                                    for ski in fm[3]], inv)
                out.append(RefResult(*res, info))
        return out

    # ------------------------------------------------------------------------- set-up

    def _flat(self, a):
        return list(map(self.bk.num, np.asarray(a, dtype=float).ravel().tolist()))

    def _inputs(self, pos, quat, vel, omega):
        """The inputs as flat lists of high-precision numbers (each double exactly)."""
        shapes = ((self.n_skis, N_SEGMENTS, 3), (self.n_skis, N_SEGMENTS, 4))
        for a, sh in zip((pos, quat, vel, omega), (shapes[0], shapes[1], shapes[0], shapes[0])):
            a = np.asarray(a, dtype=float)
            if a.shape != sh or not np.isfinite(a).all():
                raise ValueError(f"an input of shape {a.shape} (wanted {sh}) or not finite")
        return [self._flat(a) for a in (pos, quat, vel, omega)]

    # ------------------------------------------------------------------------- pass 1

    def _geometry(self, pos, quat):
        """Per ski, per sub-segment j: (ex, ey, ez, upx, upy, sb, cb, gx, gy), the lower edge
        point, the unit vector up the base (x, y; its z is sb), sin and cos of the edging angle
        and the unit edge tangent in the snow plane (DESIGN 4.1-4.2)."""
        sqrt, num = self.bk.sqrt, self.bk.num
        out = []
        half = num(0.5)
        for s in range(self.n_skis):
            xs, ys = [], []                         # x_s and y_s of each segment in S
            for i in range(N_SEGMENTS):
                b = 4 * (s * N_SEGMENTS + i)
                qw, qx, qy, qz = quat[b:b + 4]
                nq = sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
                qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
                xs.append((1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz),
                           2 * (qx * qz - qw * qy)))
                ys.append((2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz),
                           2 * (qy * qz + qw * qx)))
            P = [pos[3 * (s * N_SEGMENTS + i):3 * (s * N_SEGMENTS + i) + 3] for i in range(N_SEGMENTS)]
            # curve rows: (c0, c1, c2, c3, y0, dy), 3 coordinates each; C = c0 + t (c1 + t (c2 +
            # t c3)), T = -dC/dt, Y = y0 + t dy (DESIGN 4.1; ski_fmu.surface)
            rows = []
            for f in range(N_SEGMENTS - 1):
                (p0x, p0y, p0z), (p1x, p1y, p1z) = P[f], P[f + 1]
                dx, dy, dz = p1x - p0x, p1y - p0y, p1z - p0z
                (ax, ay, az), (bx, by, bz) = xs[f], xs[f + 1]
                cth = ax * bx + ay * by + az * bz
                cth = 1 if cth > 1 else (-1 if cth < -1 else cth)
                m = sqrt(dx * dx + dy * dy + dz * dz) / (half * (1 + sqrt(half * (1 + cth))))
                # Hermite data P0, P1, end tangents M0 = -m x_s[f], M1 = -m x_s[f+1]: c1 = M0,
                # c2 = 3 (P1 - P0) - 2 M0 - M1, c3 = -2 (P1 - P0) + M0 + M1
                m0x, m0y, m0z = -m * ax, -m * ay, -m * az
                m1x, m1y, m1z = -m * bx, -m * by, -m * bz
                (y0x, y0y, y0z), (y1x, y1y, y1z) = ys[f], ys[f + 1]
                rows.append((p0x, p0y, p0z, m0x, m0y, m0z,
                             3 * dx - 2 * m0x - m1x, 3 * dy - 2 * m0y - m1y, 3 * dz - 2 * m0z - m1z,
                             -2 * dx + m0x + m1x, -2 * dy + m0y + m1y, -2 * dz + m0z + m1z,
                             y0x, y0y, y0z, y1x - y0x, y1y - y0y, y1z - y0z))
            for i in (0, N_SEGMENTS - 1):           # straight: C = P_i - t x_s, t = -x
                (px, py, pz), (ax, ay, az) = P[i], xs[i]
                rows.append((px, py, pz, -ax, -ay, -az, 0, 0, 0, 0, 0, 0) + ys[i] + (0, 0, 0))
            g_t, _, g_w, g_dw = self.geo[s]
            row_of = self.rows[s]
            ski = []
            for j in range(N_SEGMENTS * self.n_sub):
                (c0x, c0y, c0z, c1x, c1y, c1z, c2x, c2y, c2z, c3x, c3y, c3z,
                 y0x, y0y, y0z, dyx, dyy, dyz) = rows[row_of[j]]
                t = num(g_t[j])
                cx = c0x + t * (c1x + t * (c2x + t * c3x))
                cy = c0y + t * (c1y + t * (c2y + t * c3y))
                cz = c0z + t * (c1z + t * (c2z + t * c3z))
                Tx = -(c1x + t * (2 * c2x + t * 3 * c3x))
                Ty = -(c1y + t * (2 * c2y + t * 3 * c3y))
                Tz = -(c1z + t * (2 * c2z + t * 3 * c3z))
                Yx, Yy, Yz = y0x + t * dyx, y0y + t * dyy, y0z + t * dyz
                a = Tx * Tx + Ty * Ty + Tz * Tz             # Gram-Schmidt: Y orthogonal to T
                k = (Yx * Tx + Yy * Ty + Yz * Tz) / a
                Yx, Yy, Yz = Yx - k * Tx, Yy - k * Ty, Yz - k * Tz
                nT, nY = sqrt(a), sqrt(Yx * Yx + Yy * Yy + Yz * Yz)
                Tx, Ty = Tx / nT, Ty / nT
                Yx, Yy, Yz = Yx / nY, Yy / nY, Yz / nY
                side = -1 if Yz > 0 else 1          # +1: the +y_s (left) edge is the lower one
                hw = side * half * g_w[j]
                sb = abs(Yz)
                sb = 1 if sb > 1 else sb
                hdw = side * half * g_dw[j]        # the edge tangent, with the sidecut slope
                gx, gy = Tx + hdw * Yx, Ty + hdw * Yy
                ng = sqrt(gx * gx + gy * gy)
                gx, gy = (gx / ng, gy / ng) if ng > 0 else (0, 1)
                ski.append((cx + hw * Yx, cy + hw * Yy, cz + hw * Yz, -side * Yx, -side * Yy, sb,
                            sqrt(1 - sb * sb), gx, gy))
            out.append(ski)
        return out

    # ------------------------------------------------------------------------- pass 2

    def _loads(self, geo, pos, vel, omega):
        """Forces and torques (DESIGN 4.2-4.9, Eq. 1-7) from the geometry: per segment
        (force, torque, depth), per ski (Fn, |sum Fs|, |sum Ff|), per sub-segment (force,
        torque) and the quantities of RefResult.info."""
        num, sqrt = self.bk.num, self.bk.sqrt
        pr = {k: num(v) for k, v in self.par.items()}
        H, p_star, mu, c_n = pr["H"], pr["p_star"], pr["mu"], pr["c_n"]
        r1, r2 = pr["e1_ratio"], pr["e2_ratio"]
        k_ramp = r2 / (r2 - r1)
        u1_per_D, u2_per_D = r1 / (1 - r1), r2 / (1 - r2)
        inv_v_star, inv_v_mu = 1 / pr["v_star"], 1 / pr["v_mu"]
        third, half = 1 / num(3), num(0.5)
        at_centroid = bool(self.form & FORM_CENTROID)
        shear_mid = bool(self.form & FORM_SHEAR_MID)
        hypo, vary = self.hypo, self.vary
        grad, y_0, step_rel, step_y = pr["grad"], pr["y0"], pr["step_rel"], pr["step_y"]
        inv_step_w = 1 / pr["step_width"]
        depth_tol = num(DEPTH_TOL)

        def G(u, u1, u2, D):            # int_0^u p~ du (Eq. 3-5; u^2/2 for D = 0)
            if u <= u1:
                return 0
            if D == 0:
                return half * u * u
            b = u if u < u2 else u2
            g = k_ramp * (half * (1 - r1) * (b * b - u1 * u1) - r1 * D * (b - u1))
            return g + half * (u * u - u2 * u2) if u > u2 else g

        def M(u, u1, u2, D):            # int_0^u u p~ du (u^3/3 for D = 0)
            if u <= u1:
                return 0
            if D == 0:
                return u * u * u * third
            b = u if u < u2 else u2
            m = k_ramp * ((1 - r1) * third * (b * b * b - u1 * u1 * u1) - half * r1 * D * (b * b - u1 * u1))
            return m + (u * u * u - u2 * u2 * u2) * third if u > u2 else m

        def smooth_sign(x):
            if x >= 1:
                return 1
            if x <= -1:
                return -1
            return x * (num(1.5) - half * x * x)

        seg_out, tot_out, sub_out, info_out = [], [], [], []
        n_sub = self.n_sub
        for s in range(self.n_skis):
            _, g_len, g_w, _ = self.geo[s]
            emax_run, emax_second = 0, 0        # deepest edge in front (Eq. 4) and the runner-up
            Fn_tot = sfx = sfy = ffx_tot = ffy_tot = 0
            seg_s, sub_s, info_s = [], [], []
            for i in range(N_SEGMENTS):
                b3 = 3 * (s * N_SEGMENTS + i)
                px0, py0, pz0 = pos[b3:b3 + 3]
                vx0, vy0, vz0 = vel[b3:b3 + 3]
                wx, wy, wz = omega[b3:b3 + 3]
                F = [0] * 6
                dmax = 0
                sub_i, info_i = [], []
                for k in range(n_sub):
                    j = i * n_sub + k
                    ex, ey, ez, upx, upy, sb, cb, gx, gy = geo[s][j]
                    eb = -ez if ez < 0 else 0
                    emax = emax_run
                    gap = emax_run - emax_second
                    if eb > dmax:
                        dmax = eb
                    D = 0
                    if hypo and emax_run - eb > depth_tol:
                        D = emax_run - eb
                    if eb > emax_run:
                        emax_run, emax_second = eb, emax_run
                    elif eb > emax_second:
                        emax_second = eb
                    w, L = num(g_w[j]), num(g_len[j])
                    nan = float("nan")
                    row = [ez, eb, emax, emax - eb, D, sb, w] + [nan] * 8 + [0, gap, 1]
                    if eb <= 0:
                        sub_i.append([0] * 6)
                        info_i.append(row)
                        continue
                    Hl, pl, fac = H, p_star, 1
                    if vary:                    # snow varying along y (ski_fmu.effects)
                        fac = 1 + grad * (ey - y_0)
                        row[I_FAC] = fac
                        fac = SNOW_FACTOR_MIN if fac < SNOW_FACTOR_MIN else fac
                        if step_rel != 0:
                            u = (ey - step_y) * inv_step_w + half
                            if u >= 1:
                                fac = fac * (1 + step_rel)
                            elif u > 0:
                                fac = fac * (1 + step_rel * (u * u * (3 - 2 * u)))
                        Hl, pl = H * fac, p_star * fac
                    # ---- pressure law integrated across the width (Eq. 1-5)
                    u1, u2 = u1_per_D * D, u2_per_D * D
                    if sb != 0:                 # inclined base: the closed forms
                        if w * sb < 1e-20 * eb:     # they lose log10(e_bar / (w sb)) digits
                            raise ValueError(f"sin(beta) = {float(sb):.3g}: too few digits left "
                                             "in the closed forms")
                        sig_max = eb / sb if eb / sb < w else w
                        u_lo = eb - sig_max * sb
                        dG = G(eb, u1, u2, D) - G(u_lo, u1, u2, D)
                        Fp = Hl * cb * L * dG / sb                      # Eq. 3 / Eq. 5
                        sig_bar = 0
                        if at_centroid:
                            sig_bar = half * sig_max
                        elif dG > 0:
                            dM = M(eb, u1, u2, D) - M(u_lo, u1, u2, D)
                            sig_bar = (eb * dG - dM) / (sb * dG)
                        sig_c = 0                # loaded (p > 0) width along the base
                        if eb > u1:
                            sig_c = (eb - u1) / sb if (eb - u1) / sb < sig_max else sig_max
                    else:                        # flat base (sin(beta) exactly 0)
                        pt = 0
                        if eb > u2:
                            pt = eb
                        elif eb > u1:
                            pt = k_ramp * ((1 - r1) * eb - r1 * D)
                        Fp = Hl * cb * L * w * pt
                        sig_max, u_lo = w, eb
                        sig_bar = half * w
                        sig_c = w if pt > 0 else 0
                    qx, qy, qz = ex + sig_bar * upx, ey + sig_bar * upy, ez + sig_bar * sb
                    rex, rey, rez = ex - px0, ey - py0, ez - pz0
                    rqx, rqy, rqz = qx - px0, qy - py0, qz - pz0
                    vex = vx0 + wy * rez - wz * rey     # v + omega x r at the edge ...
                    vey = vy0 + wz * rex - wx * rez
                    vez = vz0 + wx * rey - wy * rex
                    vqx = vex + sig_bar * (wy * sb - wz * upy)     # ... and the centre of pressure
                    vqy = vey + sig_bar * (wz * upx - wx * sb)
                    vqz = vez + sig_bar * (wx * upy - wy * upx)
                    Fn_raw = Fp - (c_n * cb * sig_c * L) * vqz     # normal damping (DESIGN 4.9)
                    Fn = Fn_raw if Fn_raw > 0 else 0
                    nx, ny = -gy, gx                # z x g: lateral, in the snow plane
                    if shear_mid:
                        hm = half * sig_max
                        rex, rey, rez = rex + hm * upx, rey + hm * upy, rez + hm * sb
                        vl = (vex + hm * (wy * sb - wz * upy)) * nx + (vey + hm * (wz * upx - wx * sb)) * ny
                    else:
                        vl = vex * nx + vey * ny
                    xs = vl * inv_v_star
                    Fs = -pl * eb * L * smooth_sign(xs)                # Eq. 6
                    sx, sy = Fs * nx, Fs * ny
                    xf = (vqx * gx + vqy * gy) * inv_v_mu
                    Ff = -mu * Fn * smooth_sign(xf)                     # Eq. 7
                    ffx, ffy = Ff * gx, Ff * gy
                    f = [sx + ffx, sy + ffy, Fn, rqy * Fn - rqz * ffy - rez * sy,
                         rqz * ffx - rqx * Fn + rez * sx, rqx * ffy - rqy * ffx + rex * sy - rey * sx]
                    for c in range(6):
                        F[c] += f[c]
                    sub_i.append(f)
                    Fn_tot += Fn
                    sfx, sfy, ffx_tot, ffy_tot = sfx + sx, sfy + sy, ffx_tot + ffx, ffy_tot + ffy
                    row[I_SIGMAX:I_CAP + 1] = [sig_max, u1, u2, u_lo, Fp, Fn_raw, xs, xf, pl * eb * L]
                    info_i.append(row)
                seg_s.append(F + [dmax])
                sub_s.append(sub_i)
                info_s.append(info_i)
            seg_out.append(seg_s)
            sub_out.append(sub_s)
            info_out.append(info_s)
            tot_out.append([Fn_tot, sqrt(sfx * sfx + sfy * sfy), sqrt(ffx_tot * ffx_tot + ffy_tot * ffy_tot)])
        return seg_out, tot_out, sub_out, info_out

    # ------------------------------------------------------------------------- branches

    def _kinks(self, info):
        """Relative distance of each sub-segment from each branch boundary (KINKS), inf where it
        has none: the depth-like ones relative to the sub-segment's edge depth (the edge
        entering the snow: to its width; DEPTH_TOL: to 1 um, so that 1e-9 of it is 1e-15 m, a
        hundred times the round-off of e_max - e_bar; the tie: to max(e_max, 1 mm)), Fn's clip
        relative to the pressure force, the smooth crossings' arguments absolutely."""
        inf = np.inf
        ez, eb, emax, draw, D, sb, w, sig_max, u1, u2, u_lo, Fp, Fn_raw, xs, xf, cap, gap, fac = \
            np.moveaxis(info, -1, 0)
        k = np.full(info.shape[:-1] + (len(KINKS),), inf)
        ins = eb > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(ins, eb, 1.0)
            k[..., 0] = np.abs(ez) / w
            k[..., 1] = np.where(ins & (sb > 0), np.abs(eb - w * sb) / np.maximum(eb, w * sb), inf)
            if self.hypo:
                big = np.maximum(emax, 1e-3)
                k[..., 2] = np.abs(draw - DEPTH_TOL) / 1e-6     # 1e-9 of it: 1e-15 m
                k[..., 3] = np.where(D > 0, gap / big, inf)
                unl = ins & (D > 0)
                for c, (a, b) in enumerate(((eb, u1), (eb, u2), (u_lo, u1), (u_lo, u2))):
                    k[..., 4 + c] = np.where(unl, np.abs(a - b) / scale, inf)
            live = ins & ((Fp != 0) | (Fn_raw != Fp))
            k[..., 8] = np.where(live, np.abs(Fn_raw) / np.maximum(np.abs(Fp), 1e-300), inf)
            k[..., 9] = np.where(ins, np.abs(np.abs(xs) - 1.0), inf)
            k[..., 10] = np.where(ins & (Fn_raw > 0), np.abs(np.abs(xf) - 1.0), inf)
            if self.vary:
                k[..., 11] = np.where(ins, np.abs(fac - SNOW_FACTOR_MIN), inf)
        return k


def _flatten(a):
    """A nested list of numbers (equal lengths at each level) as (flat list, shape)."""
    shape = []
    x = a
    while isinstance(x, list):
        shape.append(len(x))
        x = x[0] if x else None
    for _ in range(len(shape) - 1):
        a = [v for sub in a for v in sub]
    return a, shape


def _doubles(a):
    """A nested list of numbers as a float array (each rounded to the nearest double)."""
    flat, shape = _flatten(a)
    return np.array(list(map(float, flat)), dtype=float).reshape(shape)


def _central(a, b, inv):
    """(a - b) * inv of two nested lists of numbers, as a float array."""
    (fa, shape), (fb, _) = _flatten(a), _flatten(b)
    return np.array([float((x - y) * inv) for x, y in zip(fa, fb)], dtype=float).reshape(shape)
