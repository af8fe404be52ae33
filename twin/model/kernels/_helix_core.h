/* The closed-form helix of a uniform one-rate arm (twin/model/helix.py states it), included by
 * _native.c once per instruction set after _magnus_core.h (whose series and closed forms of
 * the coefficients it uses): every function is named SFX(name), static, without state.
 *
 * Rows [row0, row1) of inputs x (B, n), entry by entry: zeta = 1 + dzeta . x, u0 = U0 x
 * (U0 (3, n)), w = zeta u0 + k e3, and at each Z (t^2 = Z^2 |w|^2, a, b, c (d, e) its Rodrigues
 * and left-Jacobian coefficients)
 *     J e3 = e3 + b Z W e3 + c Z^2 W^2 e3,   r = zeta Z J e3,
 *     D = (I + a Z W + b Z^2 W^2) R_e3(-k Z),
 * with W e3 = w x e3 = (w1, -w0, 0) and W^2 = w w^T - |w|^2 I (its diagonal -(w_j^2 + w_k^2),
 * without the cancellation of w_i^2 - |w|^2). The coefficients are the Magnus kernel's: its
 * series up to t^2 = SERIES_BELOW (a = 2 cos(t/2) sin(t/2)/t, b = 2 (sin(t/2)/t)^2), the closed
 * forms above. Optionally the strains at every Z (docs/physics.md Eqs. 3-6): the rings share one
 * helix rate k, so the bending strains turn rigidly with the fiber phase k Z,
 *     u_hat(Z) = (ck u0_1 - sk u0_2, sk u0_1 + ck u0_2, u0_3),   ck, sk = cos, sin (k Z),
 * and zeta_hat(Z) = zeta.
 *
 * Work layout (as the Magnus rows): WL rows ("lanes") at a time, per-lane quantities stored
 * lane-contiguous, so that the compiler vectorises each output point's arithmetic across the
 * lanes; sin and cos (libm) are called lane by lane, only for the lanes above the series. The
 * series and the closed forms are both evaluated for every lane and one of them is selected,
 * which changes no bit of the selected one. Each row is its own sequence of IEEE operations
 * (the same expressions as the scalar loop this replaced, no contraction), so a row's values
 * depend neither on the batch, its split, the lanes beside it, the instruction set nor the
 * outputs asked for. */

/* helix_t (_native.c): the sizes, inputs and outputs of one call. */

/* One block of nl <= WL rows from b0; returns how many of them have !(zeta > 0). */
static Py_ssize_t SFX(helix_block)(const helix_t *H, Py_ssize_t b0, int nl)
{
    const Py_ssize_t n = H->n, nZ = H->nZ, N = H->B * nZ;
    const int jac = H->co != NULL, frames = H->frames;
    const double k = H->k;
    double zl[WL], u[3][WL], w[3][WL], s[3][WL], n2[WL];
    double t2[WL], tl[WL], st[WL], ct[WL], a[WL], b[WL], c[WL], d[WL], e[WL];
    Py_ssize_t bad = 0;
    for (int l = 0; l < nl; l++) { /* the strains at Z = 0, in the order of the scalar loop */
        const double *xi = H->x + n * (b0 + l);
        double z = 1.0, v[3] = {0.0, 0.0, 0.0};
        for (Py_ssize_t j = 0; j < n; j++) {
            z += H->dz[j] * xi[j];
            for (int q = 0; q < 3; q++)
                v[q] += H->U0[n * q + j] * xi[j];
        }
        zl[l] = z;
        bad += !(z > 0.0);
        for (int q = 0; q < 3; q++)
            u[q][l] = v[q];
    }
    for (int l = 0; l < nl; l++) {
        w[0][l] = zl[l] * u[0][l];
        w[1][l] = zl[l] * u[1][l];
        w[2][l] = zl[l] * u[2][l] + k;
        s[0][l] = w[0][l] * w[0][l];
        s[1][l] = w[1][l] * w[1][l];
        s[2][l] = w[2][l] * w[2][l];
        n2[l] = s[0][l] + s[1][l] + s[2][l];
    }
    for (int l = 0; l < nl; l++) {
        const Py_ssize_t i = b0 + l;
        H->z[i] = zl[l];
        if (H->u0)
            for (int q = 0; q < 3; q++)
                H->u0[3 * i + q] = u[q][l];
    }
    for (Py_ssize_t m = 0; m < nZ; m++) {
        const double Zm = H->Z[m], ckm = H->ck[m], skm = H->sk[m];
        for (int l = 0; l < nl; l++)
            t2[l] = Zm * Zm * n2[l];
        for (int l = 0; l < nl; l++) { /* libm, lane by lane, where the closed forms apply */
            if (t2[l] > SERIES_BELOW) {
                const double t = sqrt(t2[l]);
                tl[l] = t;
                st[l] = sin(t);
                ct[l] = cos(t);
            } else {
                tl[l] = 1.0;
                st[l] = 0.0;
                ct[l] = 1.0;
            }
        }
        int n_small = 0;
        for (int l = 0; l < nl; l++)
            n_small += t2[l] <= SERIES_BELOW;
        if (n_small == 0) /* every lane above the series (a tip of a curled arm): no series */
            for (int l = 0; l < nl; l++) {
                const double x = t2[l], t = tl[l];
                double cc, dc = 0.0, ec = 0.0;
                SFX(closed_cde)(x, t, st[l], ct[l], &cc, jac ? &dc : NULL, &ec);
                a[l] = st[l] / t;
                b[l] = (1.0 - ct[l]) / x;
                c[l] = cc;
                d[l] = dc;
                e[l] = ec;
            }
        else
            for (int l = 0; l < nl; l++) {
                const double x = t2[l], t = tl[l];
                const double h = SFX(series_ch)(x), sr = SFX(series_s)(x);
                double cc, dc = 0.0, ec = 0.0;
                SFX(closed_cde)(x, t, st[l], ct[l], &cc, jac ? &dc : NULL, &ec);
                const int small = x <= SERIES_BELOW;
                a[l] = small ? 2.0 * h * sr : st[l] / t;
                b[l] = small ? 2.0 * sr * sr : (1.0 - ct[l]) / x;
                c[l] = small ? SFX(series_c)(x) : cc;
                d[l] = small && jac ? SFX(series_d)(x) : dc;
                e[l] = small && jac ? SFX(series_e)(x) : ec;
            }
        double R[3][WL], E[9][WL], J[3][WL];
        for (int l = 0; l < nl; l++) {
            const double w0 = w[0][l], w1 = w[1][l], w2 = w[2][l];
            const double s0 = s[0][l], s1 = s[1][l], s2 = s[2][l];
            const double W[3][3] = {{0.0, -w2, w1}, {w2, 0.0, -w0}, {-w1, w0, 0.0}};
            const double V[3][3] = {{-(s1 + s2), w0 * w1, w0 * w2},
                                    {w0 * w1, -(s0 + s2), w1 * w2},
                                    {w0 * w2, w1 * w2, -(s0 + s1)}};
            const double bZ = b[l] * Zm, cZZ = c[l] * Zm * Zm, zZ = zl[l] * Zm;
            const double aZ = a[l] * Zm, bZZ = b[l] * Zm * Zm;
            double j[3], re[3][3];
            for (int q = 0; q < 3; q++)
                j[q] = bZ * W[q][2] + cZZ * V[q][2];
            j[2] += 1.0;
            for (int q = 0; q < 3; q++) {
                R[q][l] = zZ * j[q];
                J[q][l] = j[q];
            }
            for (int q = 0; q < 3; q++)
                for (int p = 0; p < 3; p++)
                    re[q][p] = aZ * W[q][p] + bZZ * V[q][p];
            for (int q = 0; q < 3; q++)
                re[q][q] += 1.0;
            for (int q = 0; q < 3; q++) {
                E[3 * q][l] = re[q][0] * ckm - re[q][1] * skm;
                E[3 * q + 1][l] = re[q][0] * skm + re[q][1] * ckm;
                E[3 * q + 2][l] = re[q][2];
            }
        }
        for (int l = 0; l < nl; l++) { /* the outputs, row-major */
            const Py_ssize_t o = (b0 + l) * nZ + m;
            for (int q = 0; q < 3; q++)
                H->r[3 * o + q] = R[q][l];
            if (frames)
                for (int q = 0; q < 9; q++)
                    H->D[9 * o + q] = E[q][l];
            else
                for (int q = 0; q < 3; q++)
                    H->D[3 * o + q] = E[3 * q + 2][l];
            if (H->uZ) {
                H->uZ[3 * o] = ckm * u[0][l] - skm * u[1][l];
                H->uZ[3 * o + 1] = skm * u[0][l] + ckm * u[1][l];
                H->uZ[3 * o + 2] = u[2][l];
            }
            if (jac) {
                H->co[o] = a[l];
                H->co[N + o] = b[l];
                H->co[2 * N + o] = c[l];
                H->co[3 * N + o] = d[l];
                H->co[4 * N + o] = e[l];
                for (int q = 0; q < 3; q++)
                    H->Je3[3 * o + q] = J[q][l];
            }
        }
    }
    return bad;
}

/* Rows [row0, row1) in blocks of WL; returns the number of rows with !(zeta > 0). */
static Py_ssize_t SFX(helix_rows)(const helix_t *H, Py_ssize_t row0, Py_ssize_t row1)
{
    Py_ssize_t bad = 0;
    for (Py_ssize_t b0 = row0; b0 < row1; b0 += WL)
        bad += SFX(helix_block)(H, b0, (int)(row1 - b0 < WL ? row1 - b0 : WL));
    return bad;
}
