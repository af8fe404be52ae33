/* The loaded statics of twin's compiled kernel (included once by _kernels.c): the RKMK4
 * multiple-shooting residual, its interval transfer matrices, the condensed Newton step, Newton
 * with backtracking, the Jacobi conjugate-point count and the load continuation, for ONE solve
 * per call (docs/physics.md Sec. 8.4-8.5; twin/model/statics/ states the method, and
 * tests/reference.py keeps the numpy formulation it was checked against). Everything here is
 * reentrant: the state of a solve lives in its own workspace (st_ws), no global is written,
 * so a batch of solves can run on several threads at once with the GIL released.
 *
 * Layout of one solve's grid (C-contiguous float64):
 *   stage (n, 3, ST_W): per interval k and stage j (start, midpoint, end) the values
 *       zeta_hat, u_hat[3], 1/K1, 1/K2, 1/K3, 1/K0, n_w[3] (internal force at full load).
 *   D (n+1, 3, 3) frames (columns d1 d2 d3), m (n+1, 3) internal moments (world).
 */

#define ST_W 11
#define ST_PI 3.14159265358979323846
#define ST_NEUTRAL 1.0 /* stability.py _NEUTRAL: a crossing within h^2 / L of the clamp is neutral */
#define ST_ZH 0
#define ST_UH 1
#define ST_IK 4
#define ST_IK0 7
#define ST_NW 8

typedef struct {
    Py_ssize_t n;     /* intervals */
    const double *stage;
    double h, m_ref, L;
    double m_tip[3];
    int extensible;
} st_grid;

/* One state of the Newton iteration: nodes, their defects and the RK4 sums. */
typedef struct {
    double *D, *m;   /* (n+1, 9), (n+1, 3) */
    double *mid;     /* (n, 12): midpoint (second-stage) D, m of each interval */
    double *c;       /* (n, 6) defects */
    double *dr, *de; /* (n, 3), (n,) */
    double tip[3];
    double residual, merit;
} st_state;

typedef struct {
    Py_ssize_t n;
    st_state s[2];      /* current and trial */
    st_state acc;       /* last accepted state of the continuation */
    double *T;          /* (n, 36) transfer matrices of the current state */
    double *Tacc;       /* (n, 36) of the accepted state */
    double *P;          /* (n, 24) condensation: x_(k+1) = P_k (mu_0, 1) */
    double *x;          /* (n+1, 6) Newton correction */
    double *DA, *mA, *DB, *mB; /* continuation history */
    double *Y;          /* (n+1, 18) Jacobi frames (raw), then scaled */
    double *phase;      /* (n+1, 3) */
    double *K;          /* (n+1, 3) K1, K2, K3 at the nodes */
    int *forward;       /* (n, 3) */
    double *block;      /* the one allocation */
} st_ws;

static void st_ws_free(st_ws *w)
{
    free(w->block);
    free(w->forward);
    w->block = NULL;
    w->forward = NULL;
}

/* 0 on success, -1 when out of memory. */
static int st_ws_alloc(st_ws *w, Py_ssize_t n)
{
    const size_t n1 = (size_t)n + 1, ns = (size_t)n;
    const size_t per_state = n1 * 12 + ns * (12 + 6 + 3 + 1);
    const size_t total = 3 * per_state + 2 * ns * 36 + ns * 24 + n1 * 6 + 4 * n1 * 12
                         + n1 * 18 + n1 * 3 + n1 * 3;
    memset(w, 0, sizeof *w);
    w->n = n;
    w->block = malloc(total * sizeof(double));
    w->forward = malloc(3 * ns * sizeof(int) + sizeof(int));
    if (!w->block || !w->forward) {
        st_ws_free(w);
        return -1;
    }
    double *p = w->block;
    st_state *all[3] = {&w->s[0], &w->s[1], &w->acc};
    for (int i = 0; i < 3; i++) {
        st_state *s = all[i];
        s->D = p; p += n1 * 9;
        s->m = p; p += n1 * 3;
        s->mid = p; p += ns * 12;
        s->c = p; p += ns * 6;
        s->dr = p; p += ns * 3;
        s->de = p; p += ns;
    }
    w->T = p; p += ns * 36;
    w->Tacc = p; p += ns * 36;
    w->P = p; p += ns * 24;
    w->x = p; p += n1 * 6;
    w->DA = p; p += n1 * 9;
    w->mA = p; p += n1 * 3;
    w->DB = p; p += n1 * 9;
    w->mB = p; p += n1 * 3;
    w->Y = p; p += n1 * 18;
    w->phase = p; p += n1 * 3;
    w->K = p;
    return 0;
}

static void st_copy_state(st_state *dst, const st_state *src, Py_ssize_t n)
{
    memcpy(dst->D, src->D, (size_t)(n + 1) * 9 * sizeof(double));
    memcpy(dst->m, src->m, (size_t)(n + 1) * 3 * sizeof(double));
    memcpy(dst->mid, src->mid, (size_t)n * 12 * sizeof(double));
    memcpy(dst->c, src->c, (size_t)n * 6 * sizeof(double));
    memcpy(dst->dr, src->dr, (size_t)n * 3 * sizeof(double));
    memcpy(dst->de, src->de, (size_t)n * sizeof(double));
    memcpy(dst->tip, src->tip, sizeof dst->tip);
    dst->residual = src->residual;
    dst->merit = src->merit;
}

/* ---------------------------------------------------------------------------------------- */
/* SO(3) */

static inline void st_cross(const double *a, const double *b, double *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

/* exp([x]_x) = c I + a [x]_x + b x x^T by Rodrigues (twin.lie.exp_so3): a = sin t / t,
 * b = (1 - cos t) / t^2, c = cos t. Below t = 1/4 (every step of a sane grid) by their
 * Taylor series in t^2, alternating with decreasing terms: the first omitted terms, t^16/17!
 * and t^16/18! relative to a and b, are below 1e-24, far below an ulp. */
static inline void st_exp(const double *x, double *R)
{
    const double t2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    double a, b, c;
    if (t2 < 0.0625) {
        a = 1.0 + t2 * (-1.0 / 6 + t2 * (1.0 / 120 + t2 * (-1.0 / 5040 + t2 * (1.0 / 362880
            + t2 * (-1.0 / 39916800 + t2 * (1.0 / 6227020800.0 + t2 * (-1.0 / 1307674368000.0)))))));
        b = 0.5 + t2 * (-1.0 / 24 + t2 * (1.0 / 720 + t2 * (-1.0 / 40320 + t2 * (1.0 / 3628800
            + t2 * (-1.0 / 479001600 + t2 * (1.0 / 87178291200.0 + t2 * (-1.0 / 20922789888000.0)))))));
        c = 1.0 - b * t2;
    } else if (t2 != 0.0) {
        const double t = sqrt(t2);
        c = cos(t);
        a = sin(t) / t;
        b = (1.0 - c) / t2;
    } else {
        c = 1.0;
        a = 0.0;
        b = 0.0;
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            R[3 * i + j] = (b * x[i]) * x[j];
    R[1] -= a * x[2];
    R[3] += a * x[2];
    R[2] += a * x[1];
    R[6] -= a * x[1];
    R[5] -= a * x[0];
    R[7] += a * x[0];
    R[0] += c;
    R[4] += c;
    R[8] += c;
}

/* Rotation vector of R (twin.lie.log_so3). */
static inline void st_log(const double *R, double *w)
{
    w[0] = 0.5 * (R[7] - R[5]);
    w[1] = 0.5 * (R[2] - R[6]);
    w[2] = 0.5 * (R[3] - R[1]);
    const double s = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    const double c = 0.5 * (R[0] + R[4] + R[8] - 1.0);
    const double th = atan2(s, c);
    const double f = s < 1e-6 ? 1.0 + th * th / 6.0 : th / s;
    w[0] *= f;
    w[1] *= f;
    w[2] *= f;
}

static inline void st_mul33(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

/* C = A^T B */
static inline void st_mul33t(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
}

/* D <- D exp([x]_x) */
static inline void st_rotate(const double *D, const double *x, double *out)
{
    double E[9];
    st_exp(x, E);
    st_mul33(D, E, out);
}

/* w + x cross w / 2 + x cross (x cross w) / 12 (truncated inverse dexp, Eq. 8.9). */
static inline void st_dexpinv(const double *x, const double *w, double *o)
{
    double xw[3], xxw[3];
    st_cross(x, w, xw);
    st_cross(x, xw, xxw);
    for (int i = 0; i < 3; i++)
        o[i] = w[i] + 0.5 * xw[i] + xxw[i] / 12.0;
}

/* ---------------------------------------------------------------------------------------- */
/* the RKMK4 map (Eqs. 8.3-8.9) */

/* Right-hand side at one stage: body rate omega, r', m', energy density. */
static inline void st_rhs(const double *D, const double *m, const double *s, double lam,
                          int ext, double *om, double *rp, double *mp, double *e)
{
    double mb[3], nw[3], d3[3] = {D[2], D[5], D[8]};
    for (int i = 0; i < 3; i++) {
        mb[i] = D[i] * m[0] + D[3 + i] * m[1] + D[6 + i] * m[2];
        nw[i] = s[ST_NW + i] * lam;
    }
    const double zh = s[ST_ZH];
    double psi2 = 0.0, zeta = zh;
    for (int i = 0; i < 3; i++) {
        om[i] = zh * (s[ST_UH + i] + mb[i] * s[ST_IK + i]);
        psi2 += (mb[i] * s[ST_IK + i]) * mb[i];
    }
    if (ext) {
        const double tension = nw[0] * d3[0] + nw[1] * d3[1] + nw[2] * d3[2];
        zeta = zh * (1.0 + tension * s[ST_IK0]);
        psi2 = psi2 + tension * tension * s[ST_IK0];
    }
    for (int i = 0; i < 3; i++)
        rp[i] = zeta * d3[i];
    st_cross(nw, rp, mp);
    *e = 0.5 * zh * psi2;
}

/* One RKMK4 step of interval k from (D, m): end state, r and energy increments, midpoint. */
static void st_step(const st_grid *g, Py_ssize_t k, double lam, const double *D, const double *m,
                    double *De, double *me, double *dr, double *de, double *mid)
{
    const double *s0 = g->stage + k * 3 * ST_W, *s1 = s0 + ST_W, *s2 = s1 + ST_W;
    const double h = g->h;
    double w[3], rp[4][3], mp[4][3], e[4], k1[3], k2[3], k3[3], k4[3], x[3], Ds[9], ms[3];
    st_rhs(D, m, s0, lam, g->extensible, w, rp[0], mp[0], &e[0]);
    for (int i = 0; i < 3; i++) {
        k1[i] = h * w[i];
        x[i] = 0.5 * k1[i];
        ms[i] = m[i] + (0.5 * h) * mp[0][i];
    }
    st_rotate(D, x, Ds);
    memcpy(mid, Ds, 9 * sizeof(double));
    memcpy(mid + 9, ms, 3 * sizeof(double));
    st_rhs(Ds, ms, s1, lam, g->extensible, w, rp[1], mp[1], &e[1]);
    st_dexpinv(x, w, k2);
    for (int i = 0; i < 3; i++) {
        k2[i] *= h;
        x[i] = 0.5 * k2[i];
        ms[i] = m[i] + (0.5 * h) * mp[1][i];
    }
    st_rotate(D, x, Ds);
    st_rhs(Ds, ms, s1, lam, g->extensible, w, rp[2], mp[2], &e[2]);
    st_dexpinv(x, w, k3);
    for (int i = 0; i < 3; i++) {
        k3[i] *= h;
        ms[i] = m[i] + h * mp[2][i];
    }
    st_rotate(D, k3, Ds);
    st_rhs(Ds, ms, s2, lam, g->extensible, w, rp[3], mp[3], &e[3]);
    st_dexpinv(k3, w, k4);
    for (int i = 0; i < 3; i++) {
        k4[i] *= h;
        x[i] = (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) / 6.0;
        me[i] = m[i] + (h / 6.0) * (mp[0][i] + 2.0 * (mp[1][i] + mp[2][i]) + mp[3][i]);
        dr[i] = (h / 6.0) * (rp[0][i] + 2.0 * (rp[1][i] + rp[2][i]) + rp[3][i]);
    }
    st_rotate(D, x, De);
    *de = (h / 6.0) * (e[0] + 2.0 * (e[1] + e[2]) + e[3]);
}

/* The residual of state s at load factor lam: defects, tip error, scaled residual and merit
 * (solve.py's Evaluation; non-finite merit -> both infinite). */
static void st_evaluate(const st_grid *g, double lam, st_state *s)
{
    const Py_ssize_t n = g->n;
    double sum[6] = {0, 0, 0, 0, 0, 0}, merit = 0.0;
    for (Py_ssize_t k = 0; k < n; k++) {
        double De[9], me[3], R[9];
        st_step(g, k, lam, s->D + 9 * k, s->m + 3 * k, De, me, s->dr + 3 * k, s->de + k,
                s->mid + 12 * k);
        st_mul33t(s->D + 9 * (k + 1), De, R);
        double *c = s->c + 6 * k;
        st_log(R, c);
        for (int i = 0; i < 3; i++)
            c[3 + i] = me[i] - s->m[3 * (k + 1) + i];
        for (int i = 0; i < 6; i++) {
            const double v = i < 3 ? c[i] : c[i] / g->m_ref;
            sum[i] += fabs(v);
            merit += v * v;
        }
    }
    double res = 0.0;
    for (int i = 0; i < 6; i++)
        res = sum[i] > res || isnan(sum[i]) ? sum[i] : res;
    for (int i = 0; i < 3; i++) {
        s->tip[i] = lam * g->m_tip[i] - s->m[3 * n + i];
        const double v = s->tip[i] / g->m_ref;
        res = fabs(v) > res || isnan(v) ? fabs(v) : res;
        merit += v * v;
    }
    if (!isfinite(merit))
        res = merit = INFINITY;
    s->residual = res;
    s->merit = merit;
}

static inline void st_mul66(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) {
            double t = 0.0;
            for (int l = 0; l < 6; l++)
                t += A[6 * i + l] * B[6 * l + j];
            C[6 * i + j] = t;
        }
}

/* Transfer matrix exp(h A) (cubic Taylor) of interval k at its midpoint state (Eq. 8.10). */
static void st_transfer(const st_grid *g, Py_ssize_t k, double lam, const double *mid,
                        double *T)
{
    const double *s = g->stage + (k * 3 + 1) * ST_W, *D = mid, *m = mid + 9;
    const double zh = s[ST_ZH], h = g->h;
    double mb[3], om[3], zk[3], nw[3], A[36], B[9], hA2[36], hA3[36];
    for (int i = 0; i < 3; i++) {
        mb[i] = D[i] * m[0] + D[3 + i] * m[1] + D[6 + i] * m[2];
        nw[i] = s[ST_NW + i] * lam;
    }
    for (int i = 0; i < 3; i++) {
        om[i] = zh * (s[ST_UH + i] + mb[i] * s[ST_IK + i]);
        zk[i] = zh * s[ST_IK + i];
    }
    memset(A, 0, sizeof A);
    /* [:3, :3] = zk * [mb]_x - [omega]_x; [:3, 3:] = zk * D^T */
    const double hm[9] = {0, -mb[2], mb[1], mb[2], 0, -mb[0], -mb[1], mb[0], 0};
    const double ho[9] = {0, -om[2], om[1], om[2], 0, -om[0], -om[1], om[0], 0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            A[6 * i + j] = zk[i] * hm[3 * i + j] - ho[3 * i + j];
            A[6 * i + 3 + j] = zk[i] * D[3 * j + i];
        }
    const double d1[3] = {D[0], D[3], D[6]}, d2[3] = {D[1], D[4], D[7]},
                 d3[3] = {D[2], D[5], D[8]};
    if (g->extensible) {
        const double tension = nw[0] * d3[0] + nw[1] * d3[1] + nw[2] * d3[2];
        const double zeta = zh * (1.0 + tension * s[ST_IK0]), c = zh * s[ST_IK0];
        const double n2 = nw[0] * d2[0] + nw[1] * d2[1] + nw[2] * d2[2];
        const double n1 = nw[0] * d1[0] + nw[1] * d1[1] + nw[2] * d1[2];
        for (int i = 0; i < 3; i++) {
            B[3 * i] = -zeta * d2[i] - (c * n2) * d3[i];
            B[3 * i + 1] = zeta * d1[i] + (c * n1) * d3[i];
            B[3 * i + 2] = 0.0;
        }
    } else {
        for (int i = 0; i < 3; i++) {
            B[3 * i] = -zh * d2[i];
            B[3 * i + 1] = zh * d1[i];
            B[3 * i + 2] = 0.0;
        }
    }
    const double hn[9] = {0, -nw[2], nw[1], nw[2], 0, -nw[0], -nw[1], nw[0], 0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            A[6 * (3 + i) + j] = hn[3 * i] * B[j] + hn[3 * i + 1] * B[3 + j]
                                 + hn[3 * i + 2] * B[6 + j];
    for (int i = 0; i < 36; i++)
        A[i] *= h;
    st_mul66(A, A, hA2);
    st_mul66(hA2, A, hA3);
    for (int i = 0; i < 36; i++)
        T[i] = A[i] + 0.5 * hA2[i] + hA3[i] / 6.0;
    for (int i = 0; i < 6; i++)
        T[7 * i] += 1.0;
}

static void st_transfers(const st_grid *g, double lam, const st_state *s, double *T)
{
    for (Py_ssize_t k = 0; k < g->n; k++)
        st_transfer(g, k, lam, s->mid + 12 * k, T + 36 * k);
}

/* Solve the r x r system A x = b in place (partial pivoting; A row-major r x r, b r x q).
 * Returns -1 when a pivot is zero or not finite. */
static int st_gauss(double *A, double *b, int r, int q)
{
    for (int c = 0; c < r; c++) {
        int p = c;
        for (int i = c + 1; i < r; i++)
            if (fabs(A[r * i + c]) > fabs(A[r * p + c]))
                p = i;
        if (!(A[r * p + c] != 0.0) || !isfinite(A[r * p + c]))
            return -1;
        if (p != c) {
            for (int j = 0; j < r; j++) {
                const double t = A[r * c + j];
                A[r * c + j] = A[r * p + j];
                A[r * p + j] = t;
            }
            for (int j = 0; j < q; j++) {
                const double t = b[q * c + j];
                b[q * c + j] = b[q * p + j];
                b[q * p + j] = t;
            }
        }
        for (int i = c + 1; i < r; i++) {
            const double f = A[r * i + c] / A[r * c + c];
            for (int j = c; j < r; j++)
                A[r * i + j] -= f * A[r * c + j];
            for (int j = 0; j < q; j++)
                b[q * i + j] -= f * b[q * c + j];
        }
    }
    for (int c = r - 1; c >= 0; c--)
        for (int j = 0; j < q; j++) {
            double t = b[q * c + j];
            for (int l = c + 1; l < r; l++)
                t -= A[r * c + l] * b[q * l + j];
            b[q * c + j] = t / A[r * c + c];
        }
    return 0;
}

/* The condensed linear multiple-shooting system (solve.py's condense): corrections
 * x (n+1, 6, q) with x_(k+1) = T_k x_k + c_k (c (n, 6, q)), xi_0 = 0 (clamped frame) and
 * mu_n = tip (3, q). Every x_k is affine in the 3 shooting unknowns mu_0: x_(k+1) =
 * P_k (mu_0, 1), P (n, 6, 3 + q) by the recursion P_k = T_k P_(k-1) + (0 | c_k); the block of
 * mu_0 in P_(n-1) is the single-shooting Jacobian d m(L) / d m(0). 0 ok, -1 singular or not
 * finite. */
static int st_condense_q(Py_ssize_t n, int q, const double *T, const double *c,
                         const double *tip, double *P, double *x)
{
    const int w = 3 + q;
    double prev[6 * 3 + 6 * 16], G[9], mu[3 * 16];
    if (q < 1 || q > 16)
        return -1;
    /* x_0 = (0, mu_0): P_(-1) = [[0, 0], [I, 0]] */
    memset(prev, 0, sizeof prev);
    prev[w * 3 + 0] = prev[w * 4 + 1] = prev[w * 5 + 2] = 1.0;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *Tk = T + 36 * k, *ck = c + 6 * q * k;
        double *Pk = P + 6 * w * k;
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < w; j++) {
                double t = 0.0;
                for (int l = 0; l < 6; l++)
                    t += Tk[6 * i + l] * prev[w * l + j];
                Pk[w * i + j] = j >= 3 ? t + ck[q * i + j - 3] : t;
            }
        memcpy(prev, Pk, 6 * w * sizeof(double));
    }
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++)
            G[3 * i + j] = prev[w * (3 + i) + j];
        for (int j = 0; j < q; j++)
            mu[q * i + j] = tip[q * i + j] - prev[w * (3 + i) + 3 + j];
    }
    if (st_gauss(G, mu, 3, q) < 0)
        return -1;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < q; j++)
            x[q * i + j] = i < 3 ? 0.0 : mu[q * (i - 3) + j];
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *Pk = P + 6 * w * k;
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < q; j++) {
                const double v = Pk[w * i] * mu[j] + Pk[w * i + 1] * mu[q + j]
                                 + Pk[w * i + 2] * mu[2 * q + j] + Pk[w * i + 3 + j];
                if (!isfinite(v))
                    return -1;
                x[6 * q * (k + 1) + q * i + j] = v;
            }
    }
    return 0;
}

static int st_condense(const st_ws *w, const double *T, const st_state *s)
{
    return st_condense_q(w->n, 1, T, s->c, s->tip, w->P, w->x);
}

/* ---------------------------------------------------------------------------------------- */
/* Newton (solve.py's newton): start from w->s[*cur]; on return *cur indexes the final state
 * and, when it is finite, w->T holds its transfer matrices. Returns ok (1 / 0). */

typedef struct {
    int ok, it;
    double best;
} st_newton_out;

static st_newton_out st_newton(const st_grid *g, st_ws *w, int *cur, double lam, double tol,
                               int max_iter)
{
    const Py_ssize_t n = g->n;
    st_state *s = &w->s[*cur];
    st_evaluate(g, lam, s);
    double hist[64];
    int nh = 0;
    double best = s->residual;
    hist[nh++] = s->residual;
    st_newton_out out = {0, 0, 0.0};
    int it;
    for (it = 0; it <= max_iter; it++) {
        s = &w->s[*cur];
        if (s->residual <= tol) {
            st_transfers(g, lam, s, w->T);
            out.ok = 1;
            out.it = it;
            out.best = s->residual;
            return out;
        }
        const int stalled = it >= 4 && hist[(nh - 1) % 64] > 0.1 * hist[(nh - 5) % 64];
        if (it == max_iter || stalled || !isfinite(s->merit))
            break;
        st_transfers(g, lam, s, w->T);
        if (st_condense(w, w->T, s) < 0)
            break;
        st_state *t = &w->s[1 - *cur];
        double alpha = 1.0;
        int found = 0;
        for (int ls = 0; ls < 6; ls++) {
            for (Py_ssize_t k = 0; k <= n; k++) {
                double xi[3];
                for (int i = 0; i < 3; i++) {
                    xi[i] = alpha * w->x[6 * k + i];
                    t->m[3 * k + i] = s->m[3 * k + i] + alpha * w->x[6 * k + 3 + i];
                }
                st_rotate(s->D + 9 * k, xi, t->D + 9 * k);
            }
            st_evaluate(g, lam, t);
            if (t->merit < s->merit) {
                found = 1;
                break;
            }
            alpha *= 0.5;
        }
        if (!found)
            break;
        *cur = 1 - *cur;
        hist[nh++ % 64] = t->residual;
        if (t->residual < best)
            best = t->residual;
    }
    s = &w->s[*cur];
    if (isfinite(s->merit))
        st_transfers(g, lam, s, w->T);
    out.it = it > max_iter ? max_iter : it;
    out.best = best;
    return out;
}

/* ---------------------------------------------------------------------------------------- */
/* the Jacobi conjugate-point test (stability.py's conjugate_points; Sec. 8.5) */

typedef struct {
    double re, im;
} st_cplx;

static inline st_cplx c_mk(double re, double im)
{
    st_cplx z = {re, im};
    return z;
}
static inline st_cplx c_add(st_cplx a, st_cplx b) { return c_mk(a.re + b.re, a.im + b.im); }
static inline st_cplx c_sub(st_cplx a, st_cplx b) { return c_mk(a.re - b.re, a.im - b.im); }
static inline st_cplx c_mul(st_cplx a, st_cplx b)
{
    return c_mk(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re);
}
static inline st_cplx c_scale(st_cplx a, double s) { return c_mk(a.re * s, a.im * s); }
static inline st_cplx c_div(st_cplx a, st_cplx b)
{
    const double d = b.re * b.re + b.im * b.im;
    return c_mk((a.re * b.re + a.im * b.im) / d, (a.im * b.re - a.re * b.im) / d);
}
static inline double c_abs(st_cplx a) { return sqrt(a.re * a.re + a.im * a.im); }
static inline st_cplx c_polar(double r, double t) { return c_mk(r * cos(t), r * sin(t)); }
static inline st_cplx c_sqrt(st_cplx a) /* principal root */
{
    const double r = c_abs(a), re = sqrt(0.5 * (r + a.re)), im = sqrt(0.5 * fmax(r - a.re, 0.0));
    return c_mk(re, a.im < 0 ? -im : im);
}
static inline st_cplx c_cbrt(st_cplx a)
{
    return c_polar(cbrt(c_abs(a)), atan2(a.im, a.re) / 3.0);
}

/* Eigenvalues of the 3x3 complex matrix W (Cardano on the characteristic polynomial, then
 * Newton steps on it). W is unitary here, so its eigenvalues lie on the unit circle and only
 * their phases are used; a double eigenvalue (a round section) keeps about half the digits
 * (1e-8 rad), far below the phase motion per interval that the count tracks. */
static void st_eig3(const st_cplx *W, st_cplx *lam)
{
    /* p(l) = l^3 + a l^2 + b l + c */
    const st_cplx a = c_scale(c_add(c_add(W[0], W[4]), W[8]), -1.0);
    const st_cplx b = c_add(c_add(c_sub(c_mul(W[0], W[4]), c_mul(W[1], W[3])),
                                  c_sub(c_mul(W[0], W[8]), c_mul(W[2], W[6]))),
                            c_sub(c_mul(W[4], W[8]), c_mul(W[5], W[7])));
    const st_cplx det = c_add(c_sub(c_mul(W[0], c_sub(c_mul(W[4], W[8]), c_mul(W[5], W[7]))),
                                    c_mul(W[1], c_sub(c_mul(W[3], W[8]), c_mul(W[5], W[6])))),
                              c_mul(W[2], c_sub(c_mul(W[3], W[7]), c_mul(W[4], W[6]))));
    const st_cplx c = c_scale(det, -1.0);
    const st_cplx a3 = c_scale(a, 1.0 / 3.0);
    /* l = y - a/3: y^3 + p y + q */
    const st_cplx p = c_sub(b, c_mul(a, a3));
    const st_cplx q = c_add(c_sub(c_scale(c_mul(a3, c_mul(a3, a3)), 2.0), c_mul(a3, b)), c);
    const st_cplx hq = c_scale(q, -0.5), p3 = c_scale(p, 1.0 / 3.0);
    const st_cplx disc = c_sqrt(c_add(c_mul(hq, hq), c_mul(p3, c_mul(p3, p3))));
    st_cplx u1 = c_add(hq, disc), u2 = c_sub(hq, disc);
    const st_cplx u = c_cbrt(c_abs(u1) >= c_abs(u2) ? u1 : u2);
    const st_cplx v = c_abs(u) > 0 ? c_div(c_scale(p3, -1.0), u) : c_mk(0.0, 0.0);
    const st_cplx om = c_mk(-0.5, 0.86602540378443864676), om2 = c_mk(-0.5, -0.86602540378443864676);
    st_cplx y[3] = {c_add(u, v), c_add(c_mul(u, om), c_mul(v, om2)),
                    c_add(c_mul(u, om2), c_mul(v, om))};
    for (int r = 0; r < 3; r++) {
        st_cplx l = c_sub(y[r], a3);
        for (int it = 0; it < 3; it++) {
            const st_cplx f = c_add(c_mul(c_add(c_mul(c_add(l, a), l), b), l), c);
            const st_cplx df = c_add(c_mul(c_add(c_scale(l, 3.0), c_scale(a, 2.0)), l), b);
            if (!(c_abs(df) > 1e-6 * (1.0 + c_abs(f))))
                break;
            const st_cplx nl = c_sub(l, c_div(f, df));
            if (!(c_abs(c_sub(nl, l)) < 1e-3))
                break;
            l = nl;
        }
        lam[r] = l;
    }
}

/* d wrapped to [-pi, pi] (numpy's angle(exp(1j d)) up to rounding at the ends) */
static inline double st_wrap(double d)
{
    if (d > ST_PI || d < -ST_PI)
        d -= 2.0 * ST_PI * floor((d + ST_PI) / (2.0 * ST_PI));
    return d;
}

/* The Jacobi test on the accepted state (D, m) with transfer matrices T. Writes the scaled
 * frames (n+1, 6, 3) into w->Y and the counted crossings into w->forward (n, 3). Returns the
 * number of unstable modes (>= 0), or -1 when a transfer matrix is singular. K (n+1, 3):
 * K1, K2, K3 at the nodes, L: the length (the coordinates of the count); *neutral gets the
 * count of neutral (clamp) modes. */
static int st_modes(Py_ssize_t n, double L, st_ws *w, const double *T, const double *D,
                    const double *m, const double *K, int *neutral)
{
    double *Y = w->Y;
    /* Y_n = [I; 0], Y_k = T_k^-1 Y_(k+1) (raw xi, mu) */
    memset(Y + 18 * n, 0, 18 * sizeof(double));
    Y[18 * n + 0] = Y[18 * n + 4] = Y[18 * n + 8] = 1.0;
    for (Py_ssize_t k = n - 1; k >= 0; k--) {
        double A[36];
        memcpy(A, T + 36 * k, sizeof A);
        memcpy(Y + 18 * k, Y + 18 * (k + 1), 18 * sizeof(double));
        if (st_gauss(A, Y + 18 * k, 6, 3) < 0)
            return -1;
    }
    for (Py_ssize_t k = 0; k <= n; k++) {
        const double *Dk = D + 9 * k, *mk = m + 3 * k;
        double *X = Y + 18 * k, mb[3], Xp[9];
        for (int i = 0; i < 3; i++)
            mb[i] = Dk[i] * mk[0] + Dk[3 + i] * mk[1] + Dk[6 + i] * mk[2];
        const double hm[9] = {0, -mb[2], mb[1], mb[2], 0, -mb[0], -mb[1], mb[0], 0};
        /* X_p = [m_b]_x X_q / 2 + D^T Y_p */
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double t = 0.0, u = 0.0;
                for (int l = 0; l < 3; l++) {
                    t += hm[3 * i + l] * X[3 * l + j];
                    u += Dk[3 * l + i] * X[9 + 3 * l + j];
                }
                Xp[3 * i + j] = 0.5 * t + u;
            }
        for (int i = 0; i < 3; i++) {
            const double root = sqrt(K[3 * k + i]);
            for (int j = 0; j < 3; j++) {
                X[3 * i + j] *= root;
                X[9 + 3 * i + j] = Xp[3 * i + j] * (L / root);
            }
        }
        /* orthonormal basis of the columns (modified Gram-Schmidt, twice) */
        double Q[18];
        for (int i = 0; i < 6; i++)
            for (int j = 0; j < 3; j++)
                Q[3 * i + j] = X[3 * i + j];
        for (int j = 0; j < 3; j++)
            for (int pass = 0; pass < 2; pass++) {
                for (int l = 0; l < j; l++) {
                    double d = 0.0;
                    for (int i = 0; i < 6; i++)
                        d += Q[3 * i + l] * Q[3 * i + j];
                    for (int i = 0; i < 6; i++)
                        Q[3 * i + j] -= d * Q[3 * i + l];
                }
                double nn = 0.0;
                for (int i = 0; i < 6; i++)
                    nn += Q[3 * i + j] * Q[3 * i + j];
                nn = sqrt(nn);
                if (!(nn > 0.0) || !isfinite(nn))
                    return -1;
                for (int i = 0; i < 6; i++)
                    Q[3 * i + j] /= nn;
            }
        /* W = U U^T, U = Q_q + i Q_p */
        st_cplx W[9], lam[3];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                st_cplx t = c_mk(0.0, 0.0);
                for (int l = 0; l < 3; l++)
                    t = c_add(t, c_mul(c_mk(Q[3 * i + l], Q[9 + 3 * i + l]),
                                       c_mk(Q[3 * j + l], Q[9 + 3 * j + l])));
                W[3 * i + j] = t;
            }
        st_eig3(W, lam);
        double *ph = w->phase + 3 * k;
        for (int i = 0; i < 3; i++)
            ph[i] = atan2(lam[i].im, lam[i].re);
        for (int i = 1; i < 3; i++) /* sort */
            for (int j = i; j > 0 && ph[j] < ph[j - 1]; j--) {
                const double t = ph[j];
                ph[j] = ph[j - 1];
                ph[j - 1] = t;
            }
    }
    int count = 0;
    *neutral = 0;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *old = w->phase + 3 * (k + 1), *nw = w->phase + 3 * k;
        double best = INFINITY, move[3] = {0, 0, 0};
        for (int shift = 0; shift < 3; shift++) {
            double d[3], cost = 0.0;
            for (int j = 0; j < 3; j++) {
                d[j] = st_wrap(nw[(j - shift + 3) % 3] - old[j]);
                cost += fabs(d[j]);
            }
            if (cost < best) {
                best = cost;
                memcpy(move, d, sizeof move);
            }
        }
        for (int j = 0; j < 3; j++) {
            const double end = old[j] + move[j];
            int fw = end > ST_PI;
            if (end <= -ST_PI)
                count--;
            if (k == 0 && fw && end - ST_PI < (ST_NEUTRAL / (double)n) * fabs(move[j])) {
                fw = 0;
                (*neutral)++;
            }
            count += fw;
            w->forward[3 * k + j] = fw;
        }
    }
    return count > 0 ? count : 0;
}

/* ---------------------------------------------------------------------------------------- */
/* the load continuation (solve.py's _continuation) */

/* The unloaded RKMK4 solution from the clamp frame F: D_(k+1) = D_k E_k. */
static void st_intrinsic(const st_grid *g, const double *F, double *D, double *m)
{
    const double h = g->h;
    memcpy(D, F, 9 * sizeof(double));
    memset(m, 0, (size_t)(g->n + 1) * 3 * sizeof(double));
    for (Py_ssize_t k = 0; k < g->n; k++) {
        const double *s = g->stage + 3 * k * ST_W;
        double w0[3], w1[3], w2[3], k1[3], k2[3], k3[3], k4[3], x[3];
        for (int i = 0; i < 3; i++) {
            w0[i] = s[ST_ZH] * s[ST_UH + i];
            w1[i] = s[ST_W + ST_ZH] * s[ST_W + ST_UH + i];
            w2[i] = s[2 * ST_W + ST_ZH] * s[2 * ST_W + ST_UH + i];
            k1[i] = h * w0[i];
            x[i] = 0.5 * k1[i];
        }
        st_dexpinv(x, w1, k2);
        for (int i = 0; i < 3; i++) {
            k2[i] *= h;
            x[i] = 0.5 * k2[i];
        }
        st_dexpinv(x, w1, k3);
        for (int i = 0; i < 3; i++)
            k3[i] *= h;
        st_dexpinv(k3, w2, k4);
        for (int i = 0; i < 3; i++) {
            k4[i] *= h;
            x[i] = (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) / 6.0;
        }
        st_rotate(D + 9 * k, x, D + 9 * (k + 1));
    }
}

typedef struct {
    int load_steps, max_iter, max_halvings, max_load_steps, cuts, conservative;
    double tol;
} st_opts;

enum { ST_OK = 0, ST_HALVINGS = 1, ST_ATTEMPTS = 2, ST_SINGULAR = 3 };

typedef struct {
    int status;   /* ST_OK or why it failed */
    int unstable; /* unstable modes (-1: not judged) */
    int neutral, iterations, accepted, lost, last_it;
    double lam, lam_new, best;
} st_cont_out;

/* Runs the continuation; on ST_OK the accepted end state is w->acc with w->Tacc. */
static st_cont_out st_continuation(const st_grid *g, st_ws *w, const double *F,
                                   const st_opts *o)
{
    const Py_ssize_t n = g->n, nD = (n + 1) * 9, nm = (n + 1) * 3;
    st_cont_out out = {ST_OK, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0};
    st_intrinsic(g, F, w->DB, w->mB);
    /* node stiffness: interval starts, then the end of the last interval */
    for (Py_ssize_t k = 0; k <= n; k++) {
        const double *ik = k < n ? g->stage + (k * 3) * ST_W + ST_IK
                                 : g->stage + ((n - 1) * 3 + 2) * ST_W + ST_IK;
        for (int i = 0; i < 3; i++)
            w->K[3 * k + i] = 1.0 / ik[i];
    }
    double lamA = 0.0, lamB = 0.0;
    int nhist = 1, unstable = 0, neutral = 0, have = 0;
    double dlam = 1.0 / o->load_steps;
    const double dlam_min = ldexp(dlam, -o->cuts);
    int halvings = 0, attempts = 0;
    double lam = 0.0;
    while (lam < 1.0) {
        attempts++;
        const double lam_new = fmin(1.0, lam + dlam);
        int cur = 0;
        st_state *s = &w->s[0];
        if (nhist < 2) {
            memcpy(s->D, w->DB, nD * sizeof(double));
            memcpy(s->m, w->mB, nm * sizeof(double));
        } else {
            const double sc = (lam_new - lamB) / (lamB - lamA);
            for (Py_ssize_t k = 0; k <= n; k++) {
                double R[9], rel[3];
                st_mul33t(w->DA + 9 * k, w->DB + 9 * k, R);
                st_log(R, rel);
                for (int i = 0; i < 3; i++)
                    rel[i] = sc * rel[i];
                st_rotate(w->DB + 9 * k, rel, s->D + 9 * k);
                for (int i = 0; i < 3; i++)
                    s->m[3 * k + i] = w->mB[3 * k + i]
                                      + sc * (w->mB[3 * k + i] - w->mA[3 * k + i]);
            }
        }
        st_newton_out r = st_newton(g, w, &cur, lam_new, o->tol, o->max_iter);
        out.iterations += r.it;
        if (r.ok) {
            s = &w->s[cur];
            int un = -1, ne = 0;
            if (o->conservative) {
                un = st_modes(n, g->L, w, w->T, s->D, s->m, w->K, &ne);
                if (un < 0) {
                    out.status = ST_SINGULAR;
                    out.lam = lam;
                    out.lam_new = lam_new;
                    out.best = r.best;
                    out.last_it = r.it;
                    return out;
                }
            }
            if (un > 0 && unstable == 0) {
                if (dlam > dlam_min) {
                    dlam *= 0.5;
                    continue;
                }
                out.lost = 1;
            }
            lam = lam_new;
            unstable = un;
            neutral = ne;
            /* history: (A, B) <- (B, new) */
            double *t;
            t = w->DA; w->DA = w->DB; w->DB = t;
            t = w->mA; w->mA = w->mB; w->mB = t;
            memcpy(w->DB, s->D, nD * sizeof(double));
            memcpy(w->mB, s->m, nm * sizeof(double));
            lamA = lamB;
            lamB = lam;
            nhist = nhist < 2 ? nhist + 1 : 2;
            st_copy_state(&w->acc, s, n);
            memcpy(w->Tacc, w->T, (size_t)n * 36 * sizeof(double));
            have = 1;
            out.accepted++;
            halvings = 0;
            if (r.it <= 4)
                dlam = fmin(2.0 * dlam, 1.0);
            continue;
        }
        halvings++;
        if (halvings > o->max_halvings || attempts >= o->max_load_steps) {
            out.status = halvings > o->max_halvings ? ST_HALVINGS : ST_ATTEMPTS;
            out.lam = lam;
            out.lam_new = lam_new;
            out.best = r.best;
            out.last_it = r.it;
            return out;
        }
        dlam *= 0.5;
    }
    (void)have;
    out.unstable = unstable;
    out.neutral = neutral;
    out.lam = 1.0;
    return out;
}

/* ---------------------------------------------------------------------------------------- */
/* the tangent of the RKMK4 map (sensitivity.py; Sec. 8.6): the exact derivative of st_step
 * along a direction (dD, dm, d stage fields), forward mode, every primal operation followed
 * by its derivative (what the complex step of the numpy map computed, without its O(h^2)
 * term and its complex arithmetic). Only zeta_hat, u_hat and n_w vary (not the stiffness). */

static inline void st_cross_t(const double *a, const double *da, const double *b,
                              const double *db, double *o, double *d)
{
    double t1[3], t2[3];
    st_cross(a, b, o);
    st_cross(da, b, t1);
    st_cross(a, db, t2);
    for (int i = 0; i < 3; i++)
        d[i] = t1[i] + t2[i];
}

static inline void st_exp_t(const double *x, const double *dx, double *R, double *dR)
{
    const double t2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
    const double dt2 = 2.0 * (x[0] * dx[0] + x[1] * dx[1] + x[2] * dx[2]);
    double a, b, c, da, db, dc;
    if (t2 < 0.0625) {
        a = 1.0 + t2 * (-1.0 / 6 + t2 * (1.0 / 120 + t2 * (-1.0 / 5040 + t2 * (1.0 / 362880
            + t2 * (-1.0 / 39916800 + t2 * (1.0 / 6227020800.0 + t2 * (-1.0 / 1307674368000.0)))))));
        b = 0.5 + t2 * (-1.0 / 24 + t2 * (1.0 / 720 + t2 * (-1.0 / 40320 + t2 * (1.0 / 3628800
            + t2 * (-1.0 / 479001600 + t2 * (1.0 / 87178291200.0 + t2 * (-1.0 / 20922789888000.0)))))));
        const double ap = -1.0 / 6 + t2 * (2.0 / 120 + t2 * (-3.0 / 5040 + t2 * (4.0 / 362880
            + t2 * (-5.0 / 39916800 + t2 * (6.0 / 6227020800.0 + t2 * (-7.0 / 1307674368000.0))))));
        const double bp = -1.0 / 24 + t2 * (2.0 / 720 + t2 * (-3.0 / 40320 + t2 * (4.0 / 3628800
            + t2 * (-5.0 / 479001600 + t2 * (6.0 / 87178291200.0 + t2 * (-7.0 / 20922789888000.0))))));
        c = 1.0 - b * t2;
        da = ap * dt2;
        db = bp * dt2;
        dc = -(db * t2 + b * dt2);
    } else {
        const double t = sqrt(t2);
        c = cos(t);
        a = sin(t) / t;
        b = (1.0 - c) / t2;
        da = (c - a) / (2.0 * t2) * dt2;
        db = (0.5 * a - b) / t2 * dt2;
        dc = -0.5 * a * dt2;
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            R[3 * i + j] = (b * x[i]) * x[j];
            dR[3 * i + j] = db * x[i] * x[j] + b * (dx[i] * x[j] + x[i] * dx[j]);
        }
    const double ax[3] = {a * x[0], a * x[1], a * x[2]};
    const double dax[3] = {da * x[0] + a * dx[0], da * x[1] + a * dx[1], da * x[2] + a * dx[2]};
    R[1] -= ax[2]; dR[1] -= dax[2];
    R[3] += ax[2]; dR[3] += dax[2];
    R[2] += ax[1]; dR[2] += dax[1];
    R[6] -= ax[1]; dR[6] -= dax[1];
    R[5] -= ax[0]; dR[5] -= dax[0];
    R[7] += ax[0]; dR[7] += dax[0];
    for (int i = 0; i < 9; i += 4) {
        R[i] += c;
        dR[i] += dc;
    }
}

static inline void st_rotate_t(const double *D, const double *dD, const double *x,
                               const double *dx, double *out, double *dout)
{
    double E[9], dE[9], t[9];
    st_exp_t(x, dx, E, dE);
    st_mul33(D, E, out);
    st_mul33(dD, E, dout);
    st_mul33(D, dE, t);
    for (int i = 0; i < 9; i++)
        dout[i] += t[i];
}

static inline void st_dexpinv_t(const double *x, const double *dx, const double *w,
                                const double *dw, double *o, double *d)
{
    double xw[3], dxw[3], xxw[3], dxxw[3];
    st_cross_t(x, dx, w, dw, xw, dxw);
    st_cross_t(x, dx, xw, dxw, xxw, dxxw);
    for (int i = 0; i < 3; i++) {
        o[i] = w[i] + 0.5 * xw[i] + xxw[i] / 12.0;
        d[i] = dw[i] + 0.5 * dxw[i] + dxxw[i] / 12.0;
    }
}

/* st_rhs and its derivative; s, ds: the stage's fields and their derivative. */
static inline void st_rhs_t(const double *D, const double *dD, const double *m,
                            const double *dm, const double *s, const double *ds, double lam,
                            int ext, double *om, double *dom, double *rp, double *drp,
                            double *mp, double *dmp)
{
    double mb[3], dmb[3], nw[3], dnw[3];
    const double d3[3] = {D[2], D[5], D[8]}, dd3[3] = {dD[2], dD[5], dD[8]};
    for (int i = 0; i < 3; i++) {
        mb[i] = D[i] * m[0] + D[3 + i] * m[1] + D[6 + i] * m[2];
        dmb[i] = dD[i] * m[0] + dD[3 + i] * m[1] + dD[6 + i] * m[2]
                 + D[i] * dm[0] + D[3 + i] * dm[1] + D[6 + i] * dm[2];
        nw[i] = s[ST_NW + i] * lam;
        dnw[i] = ds[ST_NW + i] * lam;
    }
    const double zh = s[ST_ZH], dzh = ds[ST_ZH];
    for (int i = 0; i < 3; i++) {
        om[i] = zh * (s[ST_UH + i] + mb[i] * s[ST_IK + i]);
        dom[i] = dzh * (s[ST_UH + i] + mb[i] * s[ST_IK + i])
                 + zh * (ds[ST_UH + i] + dmb[i] * s[ST_IK + i]);
    }
    double zeta = zh, dzeta = dzh;
    if (ext) {
        const double t = nw[0] * d3[0] + nw[1] * d3[1] + nw[2] * d3[2];
        const double dt = dnw[0] * d3[0] + dnw[1] * d3[1] + dnw[2] * d3[2]
                          + nw[0] * dd3[0] + nw[1] * dd3[1] + nw[2] * dd3[2];
        zeta = zh * (1.0 + t * s[ST_IK0]);
        dzeta = dzh * (1.0 + t * s[ST_IK0]) + zh * (dt * s[ST_IK0]);
    }
    for (int i = 0; i < 3; i++) {
        rp[i] = zeta * d3[i];
        drp[i] = dzeta * d3[i] + zeta * dd3[i];
    }
    st_cross_t(nw, dnw, rp, drp, mp, dmp);
}

/* Derivative of st_step of interval k along (dD, dm, dst = d stage (3, ST_W)): the end
 * frame De, its derivative dDe, dme and d(dr). */
static void st_step_t(const st_grid *g, Py_ssize_t k, double lam, const double *D,
                      const double *dD, const double *m, const double *dm, const double *dst,
                      double *De, double *dDe, double *dme, double *ddr)
{
    const double *s0 = g->stage + k * 3 * ST_W, *s1 = s0 + ST_W, *s2 = s1 + ST_W;
    const double *q0 = dst, *q1 = dst + ST_W, *q2 = dst + 2 * ST_W;
    const double h = g->h;
    const int e = g->extensible;
    double w[3], dw[3], rp[4][3], drp[4][3], mp[4][3], dmp[4][3];
    double k1[3], dk1[3], k2[3], dk2[3], k3[3], dk3[3], k4[3], dk4[3], x[3], dx[3];
    double Ds[9], dDs[9], ms[3], dms[3];
    st_rhs_t(D, dD, m, dm, s0, q0, lam, e, w, dw, rp[0], drp[0], mp[0], dmp[0]);
    for (int i = 0; i < 3; i++) {
        k1[i] = h * w[i];
        dk1[i] = h * dw[i];
        x[i] = 0.5 * k1[i];
        dx[i] = 0.5 * dk1[i];
        ms[i] = m[i] + (0.5 * h) * mp[0][i];
        dms[i] = dm[i] + (0.5 * h) * dmp[0][i];
    }
    st_rotate_t(D, dD, x, dx, Ds, dDs);
    st_rhs_t(Ds, dDs, ms, dms, s1, q1, lam, e, w, dw, rp[1], drp[1], mp[1], dmp[1]);
    st_dexpinv_t(x, dx, w, dw, k2, dk2);
    for (int i = 0; i < 3; i++) {
        k2[i] *= h;
        dk2[i] *= h;
        x[i] = 0.5 * k2[i];
        dx[i] = 0.5 * dk2[i];
        ms[i] = m[i] + (0.5 * h) * mp[1][i];
        dms[i] = dm[i] + (0.5 * h) * dmp[1][i];
    }
    st_rotate_t(D, dD, x, dx, Ds, dDs);
    st_rhs_t(Ds, dDs, ms, dms, s1, q1, lam, e, w, dw, rp[2], drp[2], mp[2], dmp[2]);
    st_dexpinv_t(x, dx, w, dw, k3, dk3);
    for (int i = 0; i < 3; i++) {
        k3[i] *= h;
        dk3[i] *= h;
        ms[i] = m[i] + h * mp[2][i];
        dms[i] = dm[i] + h * dmp[2][i];
    }
    st_rotate_t(D, dD, k3, dk3, Ds, dDs);
    st_rhs_t(Ds, dDs, ms, dms, s2, q2, lam, e, w, dw, rp[3], drp[3], mp[3], dmp[3]);
    st_dexpinv_t(k3, dk3, w, dw, k4, dk4);
    for (int i = 0; i < 3; i++) {
        k4[i] *= h;
        dk4[i] *= h;
        x[i] = (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) / 6.0;
        dx[i] = (dk1[i] + 2.0 * (dk2[i] + dk3[i]) + dk4[i]) / 6.0;
        dme[i] = dm[i] + (h / 6.0) * (dmp[0][i] + 2.0 * (dmp[1][i] + dmp[2][i]) + dmp[3][i]);
        ddr[i] = (h / 6.0) * (drp[0][i] + 2.0 * (drp[1][i] + drp[2][i]) + drp[3][i]);
    }
    st_rotate_t(D, dD, x, dx, De, dDe);
}

/* The interval Jacobians of the map at the nodes (D, m) (n+1 nodes, only the first n used):
 * J (n, 6, 6 + P) (columns: right rotations about e1..e3, moments e1..e3, then the P stage
 * perturbations dstage (P, n, 3, ST_W)), in the rows (eta, dm_end), eta = vee(De^T dDe);
 * R (n, 3, 6 + P) the derivative of the r increment. */
static void st_tangents(const st_grid *g, double lam, const double *D, const double *m,
                        const double *dstage, Py_ssize_t P, double *J, double *R)
{
    static const double zero_stage[3 * ST_W] = {0};
    const Py_ssize_t n = g->n, nb = 6 + P;
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *Dk = D + 9 * k, *mk = m + 3 * k;
        for (Py_ssize_t b = 0; b < nb; b++) {
            double dD[9] = {0}, dm[3] = {0}, De[9], dDe[9], dme[3], ddr[3], S[9];
            const double *dst = zero_stage;
            if (b < 3) { /* D [e_b]_x */
                const int i1 = (int)(b + 1) % 3, i2 = (int)(b + 2) % 3;
                for (int r = 0; r < 3; r++) { /* e_b x e_i1 = e_i2, e_b x e_i2 = -e_i1 */
                    dD[3 * r + i1] = Dk[3 * r + i2];
                    dD[3 * r + i2] = -Dk[3 * r + i1];
                }
            } else if (b < 6) {
                dm[b - 3] = 1.0;
            } else {
                dst = dstage + ((b - 6) * n + k) * 3 * ST_W;
            }
            st_step_t(g, k, lam, Dk, dD, mk, dm, dst, De, dDe, dme, ddr);
            st_mul33t(De, dDe, S);
            const double eta[3] = {0.5 * (S[7] - S[5]), 0.5 * (S[2] - S[6]),
                                   0.5 * (S[3] - S[1])};
            for (int i = 0; i < 3; i++) {
                J[(k * 6 + i) * nb + b] = eta[i];
                J[(k * 6 + 3 + i) * nb + b] = dme[i];
                R[(k * 3 + i) * nb + b] = ddr[i];
            }
        }
    }
}
