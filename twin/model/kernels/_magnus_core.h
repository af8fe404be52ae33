/* The per-activation work of twin's compiled kernel (included by _kernels.c once per
 * instruction set: every function here is named SFX(name), static, and has no state).
 *
 * The sixth-order Magnus step, its exponential and its tangent map exactly as stated in
 * twin/model/magnus.py's module docstring. Every
 * activation ("lane") is an independent sequence of IEEE operations (no reassociation, no
 * contraction: the build passes -ffp-contract=off), so a lane's result depends neither on the
 * other lanes of its block, nor on the instruction set the block is vectorised with, nor on
 * how a batch is split across threads.
 */

/* ---------------------------------------------------------------------------------------- */
/* small vector helpers (inlined into the lane loops, which the compiler vectorises over lanes) */

static inline void SFX(cross)(const double *a, const double *b, double *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* [p, q] of the right-invariant form g' = g xi: (q_w x p_w, q_w x p_v - p_w x q_v). */
static inline void SFX(bracket)(const double *p, const double *q, double *o)
{
    double s[3], t[3];
    SFX(cross)(q, p, o);
    SFX(cross)(q, p + 3, s);
    SFX(cross)(p, q + 3, t);
    o[3] = s[0] - t[0];
    o[4] = s[1] - t[1];
    o[5] = s[2] - t[2];
}

/* The bracket when both translations are along e3 (p_v = (0, 0, pz), q_v = (0, 0, qz)):
 * q_w x p_v - p_w x q_v = (q_y pz - p_y qz, p_x qz - q_x pz, 0). */
static inline void SFX(bracket_e3)(const double *p, const double *q, double *o)
{
    SFX(cross)(q, p, o);
    o[3] = q[1] * p[5] - p[1] * q[5];
    o[4] = p[0] * q[5] - q[0] * p[5];
    o[5] = 0.0;
}

/* Series of the exponential's coefficients in x = t^2 (t = |Omega_w|), for x <= SERIES_BELOW:
 *   ch = cos(t/2),  s = sin(t/2)/t,  c = (t - sin t)/t^3,  d = (t^2/2 + cos t - 1)/t^4,
 *   e  = (2t - 3 sin t + t cos t)/(2 t^5),   and b = (1 - cos t)/t^2 = 2 s^2 exactly.
 * Why this is accurate: with y = x/4, ch = sum_j (-y)^j/(2j)!, s = sum_j (-y)^j/(2 (2j+1)!),
 * c = sum_j (-x)^j/(2j+3)!, d = sum_j (-x)^j/(2j+4)!, e = sum_j (-x)^j (j+1)/(2j+5)!: each is
 * alternating with terms decreasing in magnitude for x <= 1 (ratios below 1/12), so the error
 * of a truncated sum is below its first omitted term. Kept: ch, s, d, e j <= 7, c j <= 8; the
 * first omitted terms at x = 1, relative to the coefficient there, are ch 8e-19, s 4e-20,
 * c 1.2e-19, d 1.0e-17, e 2.2e-17 (and smaller for smaller x): all below half an ulp
 * (1.1e-16), so the series are exact up to their Horner rounding (a few ulp; checked against
 * 40-digit mpmath in tests/model/test_native_kernels.py). No trig call, no branch: a default
 * step rotates by at most ~0.15 rad (x ~ 0.02); larger steps fall back to the closed forms. */
#define SERIES_BELOW 1.0
static inline double SFX(series_ch)(double x)
{
    const double y = 0.25 * x;
    return 1.0 + y * (-1.0 / 2 + y * (1.0 / 24 + y * (-1.0 / 720 + y * (1.0 / 40320
        + y * (-1.0 / 3628800 + y * (1.0 / 479001600 + y * (-1.0 / 87178291200.0)))))));
}
static inline double SFX(series_s)(double x)
{
    const double y = 0.25 * x;
    return 0.5 * (1.0 + y * (-1.0 / 6 + y * (1.0 / 120 + y * (-1.0 / 5040 + y * (1.0 / 362880
        + y * (-1.0 / 39916800 + y * (1.0 / 6227020800.0 + y * (-1.0 / 1307674368000.0))))))));
}
static inline double SFX(series_c)(double x)
{
    return 1.0 / 6 + x * (-1.0 / 120 + x * (1.0 / 5040 + x * (-1.0 / 362880
        + x * (1.0 / 39916800 + x * (-1.0 / 6227020800.0 + x * (1.0 / 1307674368000.0
        + x * (-1.0 / 355687428096000.0 + x * (1.0 / 121645100408832000.0))))))));
}
static inline double SFX(series_d)(double x)
{
    return 1.0 / 24 + x * (-1.0 / 720 + x * (1.0 / 40320 + x * (-1.0 / 3628800
        + x * (1.0 / 479001600 + x * (-1.0 / 87178291200.0 + x * (1.0 / 20922789888000.0
        + x * (-1.0 / 6402373705728000.0)))))));
}
static inline double SFX(series_e)(double x)
{
    return 1.0 / 120 + x * (-2.0 / 5040 + x * (3.0 / 362880 + x * (-4.0 / 39916800
        + x * (5.0 / 6227020800.0 + x * (-6.0 / 1307674368000.0
        + x * (7.0 / 355687428096000.0 + x * (-8.0 / 121645100408832000.0)))))));
}

/* The closed forms of c, d and e above the series, from t = sqrt(x), sin t and cos t (d and e
 * only when asked for: d NULL), for the Magnus kernel and the one-rate helix alike. */
static inline void SFX(closed_cde)(double x, double t, double st, double ct, double *c,
                                   double *d, double *e)
{
    *c = (t - st) / (x * t);
    if (d) {
        *d = (0.5 - (1.0 - ct) / x) / x;
        *e = (2.0 * t - 3.0 * st + t * ct) / (2.0 * x * x * t);
    }
}

/* The same coefficients for any x: the series up to SERIES_BELOW, the closed forms above it
 * (where they lose at most ~300 ulp to cancellation, as twin.lie.jl_coefficients does). */
static void SFX(coefficients)(double x, double *co)
{
    if (x <= SERIES_BELOW) {
        co[0] = SFX(series_ch)(x);
        co[1] = SFX(series_s)(x);
        co[3] = SFX(series_c)(x);
        co[4] = SFX(series_d)(x);
        co[5] = SFX(series_e)(x);
    } else {
        const double t = sqrt(x), st = sin(t), ct = cos(t);
        co[0] = cos(0.5 * t);
        co[1] = sin(0.5 * t) / t;
        SFX(closed_cde)(x, t, st, ct, &co[3], &co[4], &co[5]);
    }
    co[2] = 2.0 * co[1] * co[1];
}

/* ---------------------------------------------------------------------------------------- */
/* Magnus: one block of up to WL activations, advanced in lockstep step by step */

#define R15_3 1.2909944487358056 /* sqrt(15)/3 */
#define TEN_3 (10.0 / 3.0)

/* Twists at the three Gauss nodes of step s for the lanes: A[g][0..2] = zeta u (rotation),
 * A[g][5] = zeta (translation zeta e3); u[g][c] and zt[g] are kept for the tangent map. The
 * strains are affine in the coefficients: u = U c, zeta = 1 + z . c with the per-node bases. */
static inline void SFX(node_twists)(const plan_t *P, Py_ssize_t s, const double *C, int nl,
                                    double u[3][3][WL], double zt[3][WL], double A[3][6][WL])
{
    const Py_ssize_t K = P->K;
    for (int g = 0; g < 3; g++) {
        const double *U = P->ub + (s * 3 + g) * 3 * K, *Zs = P->zs + (s * 3 + g) * K;
        double *u0 = u[g][0], *u1 = u[g][1], *u2 = u[g][2], *z = zt[g];
        for (int l = 0; l < nl; l++) {
            u0[l] = U[0] * C[l];
            u1[l] = U[K] * C[l];
            u2[l] = U[2 * K] * C[l];
            z[l] = Zs[0] * C[l];
        }
        for (Py_ssize_t j = 1; j < K; j++) {
            const double b0 = U[j], b1 = U[K + j], b2 = U[2 * K + j], bz = Zs[j];
            const double *cj = C + j * WL;
            for (int l = 0; l < nl; l++) {
                u0[l] += b0 * cj[l];
                u1[l] += b1 * cj[l];
                u2[l] += b2 * cj[l];
                z[l] += bz * cj[l];
            }
        }
        for (int l = 0; l < nl; l++) {
            const double zl = 1.0 + z[l];
            z[l] = zl;
            A[g][0][l] = zl * u0[l];
            A[g][1][l] = zl * u1[l];
            A[g][2][l] = zl * u2[l];
            A[g][3][l] = 0.0;
            A[g][4][l] = 0.0;
            A[g][5][l] = zl;
        }
    }
}

/* The exponent (magnus.py docstring) of one lane from its node twists X[g][0..5]; a[0..5] are
 * a1, a2, a3, c1, P = -20 a1 - a3 + c1, Q = a2 + c2 (the tangent map needs them), om Omega.
 * The translations of the node twists, of a1, a2, a3 and of their derivatives lie along e3. */
static inline void SFX(exponent)(const double X[3][6], double h, double a[6][6], double *om)
{
    double t[6], c2[6], pq[6];
    const double g1 = R15_3 * h, g2 = TEN_3 * h;
    for (int i = 0; i < 6; i++) {
        a[0][i] = h * X[1][i];
        a[1][i] = g1 * (X[2][i] - X[0][i]);
        a[2][i] = g2 * (X[2][i] - 2.0 * X[1][i] + X[0][i]);
    }
    SFX(bracket_e3)(a[0], a[1], a[3]);
    for (int i = 0; i < 6; i++)
        t[i] = 2.0 * a[2][i] + a[3][i];
    SFX(bracket)(a[0], t, c2);
    for (int i = 0; i < 6; i++) {
        a[4][i] = -20.0 * a[0][i] - a[2][i] + a[3][i];
        a[5][i] = a[1][i] - c2[i] * (1.0 / 60);
    }
    SFX(bracket)(a[4], a[5], pq);
    for (int i = 0; i < 6; i++)
        om[i] = a[0][i] + a[2][i] * (1.0 / 12) + pq[i] * (1.0 / 240);
}

/* exp(Omega) as a unit quaternion qS and a translation pS = v + b w x v + c w x (w x v)
 * from the coefficients co (ch, s, b, c). */
static inline void SFX(exp_from)(const double *om, const double *co, double *qS, double *pS)
{
    double wv[3], wwv[3];
    qS[0] = co[0];
    qS[1] = co[1] * om[0];
    qS[2] = co[1] * om[1];
    qS[3] = co[1] * om[2];
    SFX(cross)(om, om + 3, wv);
    SFX(cross)(om, wv, wwv);
    for (int i = 0; i < 3; i++)
        pS[i] = om[3 + i] + co[2] * wv[i] + co[3] * wwv[i];
}

/* (q, p) <- (q, p) (qS, pS): rotation q qS, translation p + R(q) pS. */
static inline void SFX(compose)(double *q, double *p, const double *qS, const double *pS)
{
    double t[3], ut[3];
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    SFX(cross)(q + 1, pS, t);
    t[0] *= 2.0;
    t[1] *= 2.0;
    t[2] *= 2.0;
    SFX(cross)(q + 1, t, ut);
    for (int i = 0; i < 3; i++)
        p[i] = p[i] + pS[i] + w * t[i] + ut[i];
    q[0] = w * qS[0] - x * qS[1] - y * qS[2] - z * qS[3];
    q[1] = w * qS[1] + x * qS[0] + y * qS[3] - z * qS[2];
    q[2] = w * qS[2] - x * qS[3] + y * qS[0] + z * qS[1];
    q[3] = w * qS[3] + x * qS[2] - y * qS[1] + z * qS[0];
}

static inline void SFX(quat_matrix)(const double *q, double *R)
{
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    R[0] = 1 - 2 * (y * y + z * z);
    R[1] = 2 * (x * y - w * z);
    R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z);
    R[4] = 1 - 2 * (x * x + z * z);
    R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y);
    R[7] = 2 * (y * z + w * x);
    R[8] = 1 - 2 * (x * x + y * y);
}

/* The tangent map of one step for one lane (magnus.py docstring): along every direction,
 * dxi at the nodes (dzeta u + zeta du, dzeta e3), dOmega by the product rule, the step's
 * spatial variation J_l(Omega) dOmega, moved to the world by the pose (q, p) before the step
 * and added to eta (6, n). J_l = [[J, 0], [Q, J]] is built once per step in closed form
 * (W = [w]_x, V = [v]_x, sigma = w . v, kappa = w x v; [a]_x [b]_x = b a^T - (a . b) I gives
 * W V W = -sigma W, W W V W = W V W W = -sigma W^2, ...):
 *   J = (1 - c t^2) I + b W + c w w^T,
 *   Q = [v/2 + (d - c) sigma w + d w x kappa]_x + c (v w^T + w v^T) - 2 e sigma w w^T
 *       + 2 sigma (e t^2 - c) I,
 * which is Barfoot & Furgale's Q (twin.lie.se3_left_jacobian) term by term. */
static void SFX(step_tangent)(const plan_t *P, Py_ssize_t s, double h, const double u[3][3],
                              const double zt[3], const double a[6][6], const double *om,
                              const double *co, const double *q, const double *p,
                              double *RESTRICT eta)
{
    const Py_ssize_t n = P->n;
    const double *w = om, *v = om + 3;
    const double b = co[2], c = co[3], d = co[4], e = co[5];
    const double t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    const double sig = w[0] * v[0] + w[1] * v[1] + w[2] * v[2];
    double kap[3], wk[3], gq[3], J[9], Q[9], R[9];
    SFX(cross)(w, v, kap);
    SFX(cross)(w, kap, wk);
    const double jd = 1.0 - c * t2, lam = 2.0 * sig * (e * t2 - c), es = 2.0 * e * sig;
    for (int i = 0; i < 3; i++)
        gq[i] = 0.5 * v[i] + (d - c) * sig * w[i] + d * wk[i];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            J[3 * i + k] = c * w[i] * w[k] + (i == k ? jd : 0.0);
            Q[3 * i + k] = c * (v[i] * w[k] + w[i] * v[k]) - es * w[i] * w[k]
                           + (i == k ? lam : 0.0);
        }
    J[1] -= b * w[2]; J[2] += b * w[1]; J[5] -= b * w[0];
    J[3] += b * w[2]; J[6] -= b * w[1]; J[7] += b * w[0];
    Q[1] -= gq[2]; Q[2] += gq[1]; Q[5] -= gq[0];
    Q[3] += gq[2]; Q[6] -= gq[1]; Q[7] += gq[0];
    SFX(quat_matrix)(q, R);
    const double g1 = R15_3 * h, g2 = TEN_3 * h;
    const double *RESTRICT du = P->du + s * 9 * n, *RESTRICT dz = P->dz + s * 3 * n;
    IVDEP
    for (Py_ssize_t j = 0; j < n; j++) {
        double X[3][6], bk[3][6], dc1[6], s1[6], s2[6], t[6], dc2[6], x[6], y[6], dom[6];
        double ew[3], ev[3], Rw[3], pRw[3];
        for (int g = 0; g < 3; g++) {
            const double dzg = dz[g * n + j];
            for (int k = 0; k < 3; k++)
                X[g][k] = dzg * u[g][k] + zt[g] * du[(g * 3 + k) * n + j];
            X[g][3] = 0.0;
            X[g][4] = 0.0;
            X[g][5] = dzg;
        }
        for (int i = 0; i < 6; i++) {
            bk[0][i] = h * X[1][i];
            bk[1][i] = g1 * (X[2][i] - X[0][i]);
            bk[2][i] = g2 * (X[2][i] - 2.0 * X[1][i] + X[0][i]);
        }
        /* dc1 = [b1, a2] + [a1, b2] */
        SFX(bracket_e3)(bk[0], a[1], s1);
        SFX(bracket_e3)(a[0], bk[1], s2);
        for (int i = 0; i < 6; i++) {
            dc1[i] = s1[i] + s2[i];
            t[i] = 2.0 * a[2][i] + a[3][i];
        }
        /* dc2 = -([b1, 2 a3 + c1] + [a1, 2 b3 + dc1]) / 60 */
        SFX(bracket)(bk[0], t, s1);
        for (int i = 0; i < 6; i++)
            t[i] = 2.0 * bk[2][i] + dc1[i];
        SFX(bracket)(a[0], t, s2);
        for (int i = 0; i < 6; i++) {
            dc2[i] = (s1[i] + s2[i]) * (-1.0 / 60);
            x[i] = -20.0 * bk[0][i] - bk[2][i] + dc1[i];
            y[i] = bk[1][i] + dc2[i];
        }
        /* dOmega = b1 + b3/12 + ([x, Q] + [P, y]) / 240 */
        SFX(bracket)(x, a[5], s1);
        SFX(bracket)(a[4], y, s2);
        for (int i = 0; i < 6; i++)
            dom[i] = bk[0][i] + bk[2][i] * (1.0 / 12) + (s1[i] + s2[i]) * (1.0 / 240);
        for (int i = 0; i < 3; i++) {
            ew[i] = J[3 * i] * dom[0] + J[3 * i + 1] * dom[1] + J[3 * i + 2] * dom[2];
            ev[i] = J[3 * i] * dom[3] + J[3 * i + 1] * dom[4] + J[3 * i + 2] * dom[5]
                    + Q[3 * i] * dom[0] + Q[3 * i + 1] * dom[1] + Q[3 * i + 2] * dom[2];
        }
        for (int i = 0; i < 3; i++)
            Rw[i] = R[3 * i] * ew[0] + R[3 * i + 1] * ew[1] + R[3 * i + 2] * ew[2];
        SFX(cross)(p, Rw, pRw);
        for (int i = 0; i < 3; i++) {
            eta[i * n + j] += Rw[i];
            eta[(3 + i) * n + j] += pRw[i] + R[3 * i] * ev[0] + R[3 * i + 1] * ev[1]
                                    + R[3 * i + 2] * ev[2];
        }
    }
}

/* Record output k of the lanes' rows: r, D and (tangent) eta_w, eta_v. */
static void SFX(record)(const plan_t *P, Py_ssize_t row, int nb, Py_ssize_t k,
                        const double q[4][WL], const double p[3][WL], const double *eta,
                        double *r, double *D, double *ew, double *ev)
{
    const Py_ssize_t nout = P->nout, n = P->n;
    for (int l = 0; l < nb; l++) {
        const Py_ssize_t o = (row + l) * nout + k;
        double ql[4] = {q[0][l], q[1][l], q[2][l], q[3][l]};
        for (int i = 0; i < 3; i++)
            r[o * 3 + i] = p[i][l];
        SFX(quat_matrix)(ql, D + o * 9);
        if (ew) {
            const double *el = eta + (Py_ssize_t)l * 6 * n;
            memcpy(ew + o * 3 * n, el, 3 * n * sizeof(double));
            memcpy(ev + o * 3 * n, el + 3 * n, 3 * n * sizeof(double));
        }
    }
}

/* Exponent and exponential (series) of lane l of one step; keep != 0 also stores the
 * exponent's parts for the tangent map. */
static inline void SFX(lane_step)(const double A[3][6][WL], double h, int l, int keep,
                                  double qS[4][WL], double pS[3][WL], double omL[6][WL],
                                  double aL[6][6][WL])
{
    double X[3][6], a[6][6], om[6], co[4], qs[4], ps[3];
    for (int g = 0; g < 3; g++)
        for (int i = 0; i < 6; i++)
            X[g][i] = A[g][i][l];
    SFX(exponent)(X, h, a, om);
    const double x = om[0] * om[0] + om[1] * om[1] + om[2] * om[2];
    co[0] = SFX(series_ch)(x);
    co[1] = SFX(series_s)(x);
    co[2] = 2.0 * co[1] * co[1];
    co[3] = SFX(series_c)(x);
    SFX(exp_from)(om, co, qs, ps);
    for (int i = 0; i < 4; i++)
        qS[i][l] = qs[i];
    for (int i = 0; i < 3; i++)
        pS[i][l] = ps[i];
    for (int i = 0; i < 6; i++)
        omL[i][l] = om[i];
    if (keep)
        for (int m = 0; m < 6; m++)
            for (int i = 0; i < 6; i++)
                aL[m][i][l] = a[m][i];
}

/* The tangent of one step for lane l (its data gathered from the lane arrays). */
static void SFX(lane_tangent)(const plan_t *P, Py_ssize_t s, double h, int l,
                              const double u[3][3][WL], const double zt[3][WL],
                              const double aL[6][6][WL], const double omL[6][WL],
                              const double q[4][WL], const double p[3][WL], double *eta)
{
    double ul[3][3], ztl[3], al[6][6], om[6], co[6], ql[4], pl[3];
    for (int g = 0; g < 3; g++) {
        ztl[g] = zt[g][l];
        for (int i = 0; i < 3; i++)
            ul[g][i] = u[g][i][l];
    }
    for (int m = 0; m < 6; m++)
        for (int i = 0; i < 6; i++)
            al[m][i] = aL[m][i][l];
    for (int i = 0; i < 6; i++)
        om[i] = omL[i][l];
    for (int i = 0; i < 4; i++)
        ql[i] = q[i][l];
    for (int i = 0; i < 3; i++)
        pl[i] = p[i][l];
    /* the same coefficients as lane_step's series (the same expressions of the same t^2) */
    SFX(coefficients)(om[0] * om[0] + om[1] * om[1] + om[2] * om[2], co);
    SFX(step_tangent)(P, s, h, (const double(*)[3])ul, ztl, (const double(*)[6])al, om, co,
                      ql, pl, eta);
}

/* One block: rows [b0, b0 + nl), nl <= WL, values and (when P->du is set) the tangent. work
 * holds K WL + 6 n WL doubles. Per step: the node twists of all lanes, their exponents and
 * exponentials (series; vectorised across the lanes), the closed forms for a lane that turns
 * by more than 1 rad, the tangent, then the composition P <- P exp(Omega). */
static void SFX(block)(const plan_t *P, const double *coef, Py_ssize_t b0, const int nl,
                       double *r, double *D, double *ew, double *ev, double *work)
{
    const Py_ssize_t K = P->K, S = P->S, nout = P->nout, n = P->n;
    const int tan = P->du != NULL;
    double *C = work, *eta = work + K * WL;
    double u[3][3][WL], zt[3][WL], A[3][6][WL], aL[6][6][WL], omL[6][WL];
    double q[4][WL], p[3][WL], qS[4][WL], pS[3][WL];
    for (Py_ssize_t j = 0; j < K; j++)
        for (int l = 0; l < WL; l++)
            C[j * WL + l] = l < nl ? coef[(b0 + l) * K + j] : 0.0;
    for (int l = 0; l < WL; l++) {
        q[0][l] = 1.0;
        q[1][l] = q[2][l] = q[3][l] = 0.0;
        p[0][l] = p[1][l] = p[2][l] = 0.0;
    }
    if (tan)
        memset(eta, 0, (size_t)(6 * n * WL) * sizeof(double));
    Py_ssize_t k = 0;
    for (Py_ssize_t s = 0;; s++) {
        for (; k < nout && P->rec[k] == s; k++)
            SFX(record)(P, b0, nl, k, q, p, eta, r, D, ew, ev);
        if (s == S)
            break;
        const double h = P->h[s];
        SFX(node_twists)(P, s, C, nl, u, zt, A);
        if (tan)
            for (int l = 0; l < nl; l++)
                SFX(lane_step)(A, h, l, 1, qS, pS, omL, aL);
        else
            for (int l = 0; l < nl; l++)
                SFX(lane_step)(A, h, l, 0, qS, pS, omL, aL);
        for (int l = 0; l < nl; l++) {
            const double x = omL[0][l] * omL[0][l] + omL[1][l] * omL[1][l]
                             + omL[2][l] * omL[2][l];
            if (x > SERIES_BELOW) { /* a coarse step: the closed forms */
                double om[6], co[6], qs[4], ps[3];
                for (int i = 0; i < 6; i++)
                    om[i] = omL[i][l];
                SFX(coefficients)(x, co);
                SFX(exp_from)(om, co, qs, ps);
                for (int i = 0; i < 4; i++)
                    qS[i][l] = qs[i];
                for (int i = 0; i < 3; i++)
                    pS[i][l] = ps[i];
            }
        }
        if (tan) /* with the pose before the step */
            for (int l = 0; l < nl; l++)
                SFX(lane_tangent)(P, s, h, l, (const double(*)[3][WL])u,
                                  (const double(*)[WL])zt, (const double(*)[6][WL])aL,
                                  (const double(*)[WL])omL, (const double(*)[WL])q,
                                  (const double(*)[WL])p, eta + (Py_ssize_t)l * 6 * n);
        for (int l = 0; l < nl; l++) {
            double ql[4], pl[3], qs[4], ps[3];
            for (int i = 0; i < 4; i++) {
                ql[i] = q[i][l];
                qs[i] = qS[i][l];
            }
            for (int i = 0; i < 3; i++) {
                pl[i] = p[i][l];
                ps[i] = pS[i][l];
            }
            SFX(compose)(ql, pl, qs, ps);
            for (int i = 0; i < 4; i++)
                q[i][l] = ql[i];
            for (int i = 0; i < 3; i++)
                p[i][l] = pl[i];
        }
    }
}

static void SFX(magnus_rows)(const plan_t *P, const double *coef, Py_ssize_t row0,
                             Py_ssize_t row1, double *r, double *D, double *ew, double *ev,
                             double *work)
{
    /* the lane count stays a run-time value: the compiler then vectorises each lane loop
     * (a constant count would have it unroll them instead) */
    for (Py_ssize_t b0 = row0; b0 < row1; b0 += WL)
        SFX(block)(P, coef, b0, (int)(row1 - b0 < WL ? row1 - b0 : WL), r, D, ew, ev, work);
}
