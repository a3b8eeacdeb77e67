/*
 * ski_kernel.inc -- the contact kernel of ski_contact.c: running surface, sub-segment geometry,
 * pressure laws and forces (DESIGN 4; paper Eq. 1-7). Included by ski_contact.c, not compiled on
 * its own.
 *
 * Why a separate file: the planned forward-mode tangent (skc_evaluate_tangent, see
 * ski_contact.h) is to be generated from this same source, included a second time with
 * SKC_TANGENT defined, SKC_KNAME giving the functions a second name and the tangent statements
 * switched on next to the statements they differentiate. For now it is included once, plain.
 * Every branch decides on primal values only, so a tangent can follow the same branches.
 *
 * It is a line-by-line port of the numba kernel (ski_fmu/_numba_oracle.py: frames,
 * surface_point, _edges, _contact_kernel), in the same order of floating-point operations, so
 * that the two agree to the last bit where the compilers do (no FMA contraction: compile with
 * -ffp-contract=off where the target has FMA).
 *
 * Per ski: frames() checks the inputs and sets up the running surface (rows of `curve`);
 * pass 1, edges(), finds the lower edge, edging angle and edge tangent of every sub-segment,
 * independently of each other (a loop the compiler may vectorise); pass 2, ski_forces(), runs
 * front to tail (the frontal maximum of Eq. 4 needs the sub-segments in front): edge depth,
 * pressure law, forces and the sums per segment.
 */

#ifndef SKC_KNAME
#error "ski_kernel.inc is included by ski_contact.c, which defines SKC_KNAME"
#endif

/* Rotation matrices R[i] (row-major 3 x 3, columns x_s, y_s, z_s in S) of one ski and its
 * running-surface rows curve[f] (fields K_*); pos, quat, vel, omega point at the ski's block.
 * Checks the inputs in the oracle's order (per segment: pos, vel, omega component by
 * component, then quat) and returns 0, or the status with *seg_bad and *value set. */
static int SKC_KNAME(frames)(const double *pos, const double *quat, const double *vel,
                             const double *omega, double *R, double *curve, int *seg_bad,
                             double *value)
{
    int i, f, c, j;
    for (i = 0; i < N_SEG; i++) {
        const double *q = quat + 4 * i;
        double qw, qx, qy, qz, nq;
        double *Ri = R + 9 * i;
        for (c = 0; c < 3; c++) {
            if (!isfinite(pos[3 * i + c])) {
                *seg_bad = i;
                return SKC_ERR_POS;
            }
            if (!isfinite(vel[3 * i + c])) {
                *seg_bad = i;
                return SKC_ERR_VEL;
            }
            if (!isfinite(omega[3 * i + c])) {
                *seg_bad = i;
                return SKC_ERR_OMEGA;
            }
        }
        qw = q[0];
        qx = q[1];
        qy = q[2];
        qz = q[3];
        if (!(isfinite(qw) && isfinite(qx) && isfinite(qy) && isfinite(qz))) {
            *seg_bad = i;
            return SKC_ERR_QUAT;
        }
        nq = sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
        if (fabs(nq - 1.0) > QUAT_NORM_TOL) {
            *seg_bad = i;
            *value = nq;
            return SKC_ERR_QUAT_NORM;
        }
        qw /= nq;                   /* slightly off quaternions are normalised */
        qx /= nq;
        qy /= nq;
        qz /= nq;
        Ri[0] = 1.0 - 2.0 * (qy * qy + qz * qz);
        Ri[3] = 2.0 * (qx * qy + qw * qz);
        Ri[6] = 2.0 * (qx * qz - qw * qy);
        Ri[1] = 2.0 * (qx * qy - qw * qz);
        Ri[4] = 1.0 - 2.0 * (qx * qx + qz * qz);
        Ri[7] = 2.0 * (qy * qz + qw * qx);
        Ri[2] = 2.0 * (qx * qz + qw * qy);
        Ri[5] = 2.0 * (qy * qz - qw * qx);
        Ri[8] = 1.0 - 2.0 * (qx * qx + qy * qy);
    }
    for (f = 0; f < N_SEG - 1; f++) {
        const double *R0 = R + 9 * f;
        const double *R1 = R + 9 * (f + 1);
        double *row = curve + N_CURVE * f;
        double dx = pos[3 * (f + 1)] - pos[3 * f];
        double dy = pos[3 * (f + 1) + 1] - pos[3 * f + 1];
        double dz = pos[3 * (f + 1) + 2] - pos[3 * f + 2];
        double chord = sqrt(dx * dx + dy * dy + dz * dz);
        double cth = R0[0] * R1[0] + R0[3] * R1[3] + R0[6] * R1[6];   /* cos(theta), x_s . x_s */
        double m;
        cth = cth > 1.0 ? 1.0 : cth;            /* round-off may leave [-1, 1] */
        cth = cth < -1.0 ? -1.0 : cth;
        /* tangent length chord / cos^2(theta/4): the cubic then follows a circular arc to
         * O(theta^6) (DESIGN 4.1) */
        m = chord / (0.5 * (1.0 + sqrt(0.5 * (1.0 + cth))));
        for (c = 0; c < 3; c++) {
            /* Hermite data: P0 = P_f, P1 = P_f+1, end tangents M0 = -m x_s[f],
             * M1 = -m x_s[f+1] (the curve runs rearward); power basis: c0 = P0, c1 = M0,
             * c2 = 3 (P1 - P0) - 2 M0 - M1, c3 = -2 (P1 - P0) + M0 + M1 */
            double d = pos[3 * (f + 1) + c] - pos[3 * f + c];
            double m0 = -m * R0[3 * c];
            double m1 = -m * R1[3 * c];
            double c2 = 3.0 * d - 2.0 * m0 - m1;
            double c3 = -2.0 * d + m0 + m1;
            row[K_C0 + c] = pos[3 * f + c];
            row[K_C1 + c] = m0;
            row[K_C2 + c] = c2;
            row[K_C3 + c] = c3;
            row[K_D1 + c] = -m0;
            row[K_D2 + c] = -2.0 * c2;
            row[K_D3 + c] = -3.0 * c3;
            row[K_Y0 + c] = R0[3 * c + 1];
            row[K_DY + c] = R1[3 * c + 1] - R0[3 * c + 1];
        }
    }
    /* the straight extensions, C = P_i - t x_s with t = -x: row N_SEG-1 in front of seg[0],
     * row N_SEG behind the last segment */
    for (j = 0; j < 2; j++) {
        int i_seg = j == 0 ? 0 : N_SEG - 1;
        const double *Ri = R + 9 * i_seg;
        double *row = curve + N_CURVE * (N_SEG - 1 + j);
        for (c = 0; c < 3; c++) {
            row[K_C0 + c] = pos[3 * i_seg + c];
            row[K_C1 + c] = -Ri[3 * c];
            row[K_D1 + c] = Ri[3 * c];
            row[K_Y0 + c] = Ri[3 * c + 1];
            row[K_C2 + c] = 0.0;
            row[K_C3 + c] = 0.0;
            row[K_D2 + c] = 0.0;
            row[K_D3 + c] = 0.0;
            row[K_DY + c] = 0.0;
        }
    }
    return SKC_OK;
}

/* Pass 1 (DESIGN 4.1-4.2), one ski: the running surface point, lower edge and edging angle of
 * every sub-segment, into work[W_* * stride + j]. Each run is one curve row and a range of j; the
 * row's coefficients are loaded into locals once, so that the loop over the sub-segments reads
 * no curve memory and its iterations are independent. It runs in blocks of LANES sub-segments
 * (a fixed trip count, which -O2 vectorises: the square roots and divisions are most of the
 * time here); a block may run past the end of its run, into the next run (which overwrites
 * those j again) or, for the last run, into the padding of the geo and work rows. */
static void SKC_KNAME(edges)(const double *curve, const int *runs, int n_runs,
                             const double *restrict g_t, const double *restrict g_width,
                             const double *restrict g_dw, double *restrict w_ex,
                             double *restrict w_ey, double *restrict w_ez,
                             double *restrict w_upx, double *restrict w_upy,
                             double *restrict w_sb, double *restrict w_gx,
                             double *restrict w_gy, double *restrict w_ng)
{
    /* each row a separate restrict parameter: the compiler then knows they do not overlap and
     * vectorises without run-time alias checks */
    int r;
    for (r = 0; r < n_runs; r++) {
        const double *p = curve + N_CURVE * runs[3 * r];
        const double c0x = p[K_C0], c0y = p[K_C0 + 1], c0z = p[K_C0 + 2];
        const double c1x = p[K_C1], c1y = p[K_C1 + 1], c1z = p[K_C1 + 2];
        const double c2x = p[K_C2], c2y = p[K_C2 + 1], c2z = p[K_C2 + 2];
        const double c3x = p[K_C3], c3y = p[K_C3 + 1], c3z = p[K_C3 + 2];
        const double d1x = p[K_D1], d1y = p[K_D1 + 1], d1z = p[K_D1 + 2];
        const double d2x = p[K_D2], d2y = p[K_D2 + 1], d2z = p[K_D2 + 2];
        const double d3x = p[K_D3], d3y = p[K_D3 + 1], d3z = p[K_D3 + 2];
        const double y0x = p[K_Y0], y0y = p[K_Y0 + 1], y0z = p[K_Y0 + 2];
        const double dyx = p[K_DY], dyy = p[K_DY + 1], dyz = p[K_DY + 2];
        const size_t j_end = (size_t)runs[3 * r + 2];
        size_t j0, l;
        for (j0 = (size_t)runs[3 * r + 1]; j0 < j_end; j0 += LANES) for (l = 0; l < LANES; l++) {
            const size_t j = j0 + l;
            /* ---- running surface point C, forward tangent T, cross direction Y (DESIGN 4.1):
             * C(t) = sum c_k t^k, T ~ -dC/dt, Y ~ y0 + t dy */
            const double t = g_t[j];
            const double cx = c0x + t * (c1x + t * (c2x + t * c3x));
            const double cy = c0y + t * (c1y + t * (c2y + t * c3y));
            const double cz = c0z + t * (c1z + t * (c2z + t * c3z));
            const double Tx = d1x + t * (d2x + t * d3x);
            const double Ty = d1y + t * (d2y + t * d3y);
            const double Tz = d1z + t * (d2z + t * d3z);
            double Yx = y0x + t * dyx;
            double Yy = y0y + t * dyy;
            double Yz = y0z + t * dyz;
            /* orthonormalise with one division: |T|^2 Y - (Y.T) T is orthogonal to T
             * (Gram-Schmidt without normalising T first, so that both square roots can be
             * taken side by side) */
            const double a = Tx * Tx + Ty * Ty + Tz * Tz;
            const double yt = Yx * Tx + Yy * Ty + Yz * Tz;
            double sa, sy, rr, inv_T, inv_Y, ux, uy, vx, vy, vz;
            double side, hw, half_dw, gx, gy, ng, inv_ng;
            Yx = a * Yx - yt * Tx;
            Yy = a * Yy - yt * Ty;
            Yz = a * Yz - yt * Tz;
            sa = sqrt(a);
            sy = sqrt(Yx * Yx + Yy * Yy + Yz * Yz);
            rr = 1.0 / (sa * sy);
            inv_T = sy * rr;
            inv_Y = sa * rr;
            ux = Tx * inv_T;                /* unit forward tangent */
            uy = Ty * inv_T;
            vx = Yx * inv_Y;                /* unit cross direction, towards +y_s */
            vy = Yy * inv_Y;
            vz = Yz * inv_Y;
            /* ---- lower edge, edging angle (DESIGN 4.2): side = +1 if the +y_s (left) edge is
             * the lower one, i.e. unless Y_z > 0; copysign(1, 0 - Y_z) is exactly that (also for
             * Y_z = +-0) without a branch */
            side = copysign(1.0, 0.0 - vz);
            hw = side * 0.5 * g_width[j];
            w_ex[j] = cx + hw * vx;
            w_ey[j] = cy + hw * vy;
            w_ez[j] = cz + hw * vz;
            w_upx[j] = -side * vx;          /* unit vector up the base from the lower edge */
            w_upy[j] = -side * vy;
            w_sb[j] = fabs(vz);             /* sin(beta) = -side Y_z; clipped to 1 in pass 2 */
            /* ---- edge tangent g in the snow plane, with the sidecut slope (Eq. 6 and 7);
             * pass 2 replaces it by (0, 1) where |g| = 0 */
            half_dw = side * 0.5 * g_dw[j];
            gx = ux + half_dw * vx;
            gy = uy + half_dw * vy;
            ng = sqrt(gx * gx + gy * gy);
            inv_ng = 1.0 / ng;
            w_gx[j] = gx * inv_ng;
            w_gy[j] = gy * inv_ng;
            w_ng[j] = ng;
        }
    }
}

/* Pass 2, one ski, front to tail: edge depth, frontal maximum (Eq. 4), pressure law integrated
 * across the width (Eq. 1-5), normal damping, shear (Eq. 6), friction (Eq. 7), the sums per
 * segment and per ski. pos, vel, omega, seg, totals, sub point at the ski's block; sub may be
 * NULL (no detail rows). */
static void SKC_KNAME(ski_forces)(const kernel_constants *kc, const double *pos,
                                  const double *vel, const double *omega, const double *geo,
                                  const double *work, int n_sub, size_t n_j, double *seg,
                                  double *totals, double *sub)
{
    const double *g_len = geo + G_LEN * n_j;
    const double *g_width = geo + G_WIDTH * n_j;
    double emax_run = 0.0;          /* deepest edge among the sub-segments in front (Eq. 4) */
    double Fn_tot = 0.0, sfx = 0.0, sfy = 0.0, ffx_tot = 0.0, ffy_tot = 0.0;
    int i, k, c;
    for (i = 0; i < N_SEG; i++) {
        double fx = 0.0, fy = 0.0, fz = 0.0, tx = 0.0, ty = 0.0, tz = 0.0, dmax = 0.0;
        const double px0 = pos[3 * i], py0 = pos[3 * i + 1], pz0 = pos[3 * i + 2];
        const double vx0 = vel[3 * i], vy0 = vel[3 * i + 1], vz0 = vel[3 * i + 2];
        const double wx = omega[3 * i], wy = omega[3 * i + 1], wz = omega[3 * i + 2];
        for (k = 0; k < n_sub; k++) {
            const size_t j = (size_t)(i * n_sub + k);
            double *row = sub != NULL ? sub + j * SKC_N_FIELDS : NULL;
            /* ---- edge depth and edging angle (DESIGN 4.2), frontal maximum (Eq. 4) */
            const double ex = work[W_EX * n_j + j];
            const double ey = work[W_EY * n_j + j];
            const double ez = work[W_EZ * n_j + j];
            const double upx = work[W_UPX * n_j + j];
            const double upy = work[W_UPY * n_j + j];
            const double sb_raw = work[W_SIN_BETA * n_j + j];
            const double sb = sb_raw > 1.0 ? 1.0 : sb_raw;  /* clipped (round-off) */
            const double eb = ez < 0.0 ? -ez : 0.0;
            double D, cb, w, L, Hl, pl, u1, u2, Fp, sig_max, sig_bar, sig_c;
            double qx, qy, qz, rex, rey, rez, rqx, rqy, rqz;
            double vex, vey, vez, vqx, vqy, vqz, Fn, gx, gy, nx, ny, vl, Fs, sx, sy, Ff, ffx, ffy;
            if (row != NULL) {
                row[SKC_F_EDGE_DEPTH] = eb;
                row[SKC_F_E_MAX] = emax_run;
                row[SKC_F_SIN_BETA] = sb;
                row[SKC_F_EDGE_POINT] = ex;
                row[SKC_F_EDGE_POINT + 1] = ey;
                row[SKC_F_EDGE_POINT + 2] = ez;
            }
            if (eb > dmax)
                dmax = eb;
            D = 0.0;                    /* e_max - e_bar: > 0 on the unloading branch */
            if (kc->hypo && emax_run - eb > DEPTH_TOL)
                D = emax_run - eb;
            if (eb > emax_run)
                emax_run = eb;
            if (row != NULL)
                row[SKC_F_UNLOADING] = D > 0.0 ? 1.0 : 0.0;
            if (eb <= 0.0) {            /* above the snow: no force */
                if (row != NULL) {
                    for (c = SKC_F_NORMAL; c < SKC_F_POINT; c++)
                        row[c] = 0.0;
                    row[SKC_F_POINT] = ex;
                    row[SKC_F_POINT + 1] = ey;
                    row[SKC_F_POINT + 2] = ez;
                }
                continue;
            }
            cb = sqrt(1.0 - sb * sb);
            w = g_width[j];
            L = g_len[j];
            Hl = kc->H;                 /* local H and p* (snow varying along y) */
            pl = kc->p_star;
            if (kc->vary) {
                const double fac = snow_factor(ey, kc->grad, kc->y0, kc->step_rel, kc->step_y,
                                               kc->inv_step_w);
                Hl = kc->H * fac;
                pl = kc->p_star * fac;
            }
            /* ---- pressure law integrated across the width (Eq. 1-5) */
            u1 = kc->u1_per_D * D;      /* local depth below which p = 0 */
            u2 = kc->u2_per_D * D;      /* local depth above which p = H e */
            if (sb > SIN_BETA_FLAT) {
                const double inv_sb = 1.0 / sb;
                double u_lo, dG;
                /* penetrated width along the base, at most the whole width (trapezoid) */
                sig_max = eb * inv_sb < w ? eb * inv_sb : w;
                u_lo = eb - sig_max * sb;
                dG = G_int(eb, u1, u2, kc->k_ramp, kc->r1, D)
                     - G_int(u_lo, u1, u2, kc->k_ramp, kc->r1, D);
                Fp = Hl * cb * L * dG * inv_sb;                         /* Eq. 1, 3 / Eq. 5 */
                sig_bar = 0.0;          /* centre of pressure, from the lower edge */
                if (kc->at_centroid) {
                    sig_bar = 0.5 * sig_max;
                } else if (dG > 0.0) {
                    const double dM = M_int(eb, u1, u2, kc->k_ramp, kc->r1, D)
                                      - M_int(u_lo, u1, u2, kc->k_ramp, kc->r1, D);
                    sig_bar = (eb * dG - dM) / (sb * dG);
                }
                sig_c = 0.0;            /* loaded (p > 0) width along the base */
                if (eb > u1) {
                    const double s_c = (eb - u1) * inv_sb;
                    sig_c = s_c < sig_max ? s_c : sig_max;
                }
            } else {                    /* flat base: uniform depth across the width */
                double pt = 0.0;
                if (eb > u2)
                    pt = eb;                                            /* Eq. 2 */
                else if (eb > u1)
                    pt = kc->k_ramp * ((1.0 - kc->r1) * eb - kc->r1 * D);   /* Eq. 4 ramp */
                Fp = Hl * cb * L * w * pt;
                sig_max = w;
                sig_bar = 0.5 * w;
                sig_c = pt > 0.0 ? w : 0.0;
            }
            qx = ex + sig_bar * upx;    /* centre of pressure on the base */
            qy = ey + sig_bar * upy;
            qz = ez + sig_bar * sb;
            rex = ex - px0;             /* lower edge and centre of pressure relative to the */
            rey = ey - py0;             /* segment origin */
            rez = ez - pz0;
            rqx = qx - px0;
            rqy = qy - py0;
            rqz = qz - pz0;
            /* velocities: v_e = v + omega x r_e at the edge, v_q = v_e + sig_bar omega x up */
            vex = vx0 + wy * rez - wz * rey;
            vey = vy0 + wz * rex - wx * rez;
            vez = vz0 + wx * rey - wy * rex;
            vqx = vex + sig_bar * (wy * sb - wz * upy);
            vqy = vey + sig_bar * (wz * upx - wx * sb);
            vqz = vez + sig_bar * (wx * upy - wy * upx);
            /* viscous normal pressure c_n * penetration rate over the loaded area (DESIGN 4.9);
             * the snow cannot pull */
            Fn = Fp - (kc->c_n * cb * sig_c * L) * vqz;
            if (Fn < 0.0)
                Fn = 0.0;
            /* ---- shear (Eq. 6) across the edge tangent g in the snow plane, at the lower edge
             * (or, SKC_FORM_SHEAR_MID, at the centre of the penetrated width) */
            gx = 0.0;                   /* no tangent in the snow plane: along y */
            gy = 1.0;
            if (work[W_NG * n_j + j] > 0.0) {
                gx = work[W_GX * n_j + j];
                gy = work[W_GY * n_j + j];
            }
            nx = -gy;                   /* z x g: lateral direction in the snow plane */
            ny = gx;
            if (kc->shear_mid) {
                const double hm = 0.5 * sig_max;
                const double vsx = vex + hm * (wy * sb - wz * upy);
                const double vsy = vey + hm * (wz * upx - wx * sb);
                rex += hm * upx;
                rey += hm * upy;
                rez += hm * sb;
                vl = vsx * nx + vsy * ny;
            } else {
                vl = vex * nx + vey * ny;
            }
            Fs = -pl * eb * L * smooth_sign(vl * kc->inv_v_star);                 /* Eq. 6 */
            sx = Fs * nx;
            sy = Fs * ny;
            /* ---- friction (Eq. 7) along the edge tangent, at the centre of pressure */
            Ff = -kc->mu * Fn * smooth_sign((vqx * gx + vqy * gy) * kc->inv_v_mu);
            ffx = Ff * gx;
            ffy = Ff * gy;
            if (row != NULL) {
                row[SKC_F_NORMAL] = Fn;
                row[SKC_F_V_LAT] = vl;
                row[SKC_F_SHEAR] = sx;
                row[SKC_F_SHEAR + 1] = sy;
                row[SKC_F_SHEAR + 2] = 0.0;
                row[SKC_F_FRICTION] = ffx;
                row[SKC_F_FRICTION + 1] = ffy;
                row[SKC_F_FRICTION + 2] = 0.0;
                row[SKC_F_POINT] = qx;
                row[SKC_F_POINT + 1] = qy;
                row[SKC_F_POINT + 2] = qz;
            }
            /* ---- sum per segment; torque about the segment origin (DESIGN 4.9) */
            fx += sx + ffx;
            fy += sy + ffy;
            fz += Fn;
            tx += rqy * Fn - rqz * ffy - rez * sy;
            ty += rqz * ffx - rqx * Fn + rez * sx;
            tz += rqx * ffy - rqy * ffx + rex * sy - rey * sx;
            Fn_tot += Fn;
            sfx += sx;
            sfy += sy;
            ffx_tot += ffx;
            ffy_tot += ffy;
        }
        seg[SKC_N_SEG_OUT * i] = fx;
        seg[SKC_N_SEG_OUT * i + 1] = fy;
        seg[SKC_N_SEG_OUT * i + 2] = fz;
        seg[SKC_N_SEG_OUT * i + 3] = tx;
        seg[SKC_N_SEG_OUT * i + 4] = ty;
        seg[SKC_N_SEG_OUT * i + 5] = tz;
        seg[SKC_N_SEG_OUT * i + 6] = dmax;
    }
    totals[0] = Fn_tot;
    totals[1] = sqrt(sfx * sfx + sfy * sfy);
    totals[2] = sqrt(ffx_tot * ffx_tot + ffy_tot * ffy_tot);
}
