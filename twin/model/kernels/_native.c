/* twin.model.kernels._native: the compiled sixth-order Magnus integrator of the intrinsic shape, its
 * exact tangent map (twin/model/magnus.py states the scheme; this is its one implementation),
 * the closed-form helix of one-rate arms (_helix_core.h, helix_rows below), the loaded statics
 * (_statics_core.h) and the twin's rest geometry, for the
 * CPython C API and the buffer protocol only (no numpy headers).
 *
 *   magnus(coef, ub, zs, h, rec, r, D, du, dz, ew, ev, K, n, row0, row1, variant)
 *
 * computes rows [row0, row1) of a batch of Fourier coefficients coef (B, K) with the GIL
 * released, so several threads can run disjoint row ranges of one batch at once. Inputs (all
 * C-contiguous float64 except rec):
 *   ub (S, 3, 3, K)  u_hat of the unit coefficients at the 3 Gauss nodes of each of S steps
 *   zs (S, 3, K)     zeta_hat - 1 of the unit coefficients at the nodes (zeta = 1 + zs . c)
 *   h  (S,)          step lengths
 *   rec (nout,)      int64, non-decreasing: output k is the pose after rec[k] steps
 *   du (S, 3, 3, n), dz (S, 3, n): the same along the n tangent directions (or None)
 * Outputs: r (B, nout, 3), D (B, nout, 3, 3), and with du: ew, ev (B, nout, 3, n), the
 * spatial tangents eta_w, eta_v. variant 0 picks the fastest instruction set the CPU has,
 * 1 the portable build (the results are bitwise the same: tests/model/test_native_kernels.py).
 *
 * Work layout: WL activations ("lanes") advance in lockstep through the steps, every
 * per-lane quantity stored lane-contiguous, so the compiler vectorises each step across the
 * lanes; the tangent loops over the directions (vectorised across them). The per-step work is
 * straight-line code: no trig below a rotation of 1 rad per step (series, _magnus_core.h).
 *
 * This file only computes: twin/model/kernels/__init__.py checks every argument (shapes,
 * float64 / int64, C-contiguity, writable outputs) before calling in, and holds the numpy
 * backend that computes the same things (TWIN_KERNELS=numpy). The checks below are a second,
 * memory-safety line: each buffer must have exactly the expected number of dimensions and
 * shape (sizes are read from the shapes, never from byte lengths), so a transposed or
 * reshaped array of the right size is refused here too.
 *
 * SIMD dispatch: the Magnus rows (_magnus_core.h) and the helix rows (_helix_core.h) are
 * compiled twice on x86-64 with GCC or clang, once portable (SSE2, the x86-64 baseline) and
 * once with the AVX2 instruction set (GCC: #pragma GCC target, clang: #pragma clang
 * attribute), and PyInit picks the AVX2 copies when the CPU reports it
 * (__builtin_cpu_supports); ISA names the choice. Neither copy may fuse multiply-adds
 * (-ffp-contract=off; the "avx2" target does not enable FMA), so both give the same bits
 * (tests/model/test_native_kernels.py, tests/model/test_batch_strains.py). MSVC, other
 * architectures (aarch64, whose baseline already has NEON) and other compilers build the
 * portable copy only.
 *
 * Free threading: no mutable global state (best_rows / best_helix / best_name are written
 * once, at module execution, with the same values by every interpreter), every entry works
 * on its own buffers and workspace, so the module declares Py_MOD_GIL_NOT_USED where the slot
 * exists (CPython >= 3.13 built without the limited API; the abi3 wheels target 3.11, which
 * has no such slot and no free-threaded build).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define WL 32 /* lanes per block */
#define RESTRICT __restrict

#if defined(__GNUC__) && !defined(__clang__)
#define IVDEP _Pragma("GCC ivdep") /* the directions of a step are independent */
#else
#define IVDEP
#endif

typedef struct {
    Py_ssize_t K, S, nout, n;
    const double *ub, *zs, *h, *du, *dz;
    const int64_t *rec;
} plan_t;

/* the one-rate helix's call (_helix_core.h) */
typedef struct {
    Py_ssize_t B, n, nZ;
    int frames;
    const double *x, *U0, *dz, *Z, *ck, *sk;
    double k;
    double *r, *D, *z, *u0, *co, *Je3, *uZ;
} helix_t;

typedef void (*rows_fn)(const plan_t *, const double *, Py_ssize_t, Py_ssize_t, double *,
                        double *, double *, double *, double *);

#define SFX(name) name##_generic
#include "_magnus_core.h"
#include "_helix_core.h"
#undef SFX

#include "_statics_core.h"

#if defined(__x86_64__) && defined(__clang__)
/* The same code for AVX2 (chosen at run time when the CPU has it): vectors of 4 lanes. */
#define HAVE_AVX2 1
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#define SFX(name) name##_avx2
#include "_magnus_core.h"
#include "_helix_core.h"
#undef SFX
#pragma clang attribute pop
#elif defined(__x86_64__) && defined(__GNUC__)
#define HAVE_AVX2 1
#pragma GCC push_options
#pragma GCC target("avx2")
#define SFX(name) name##_avx2
#include "_magnus_core.h"
#include "_helix_core.h"
#undef SFX
#pragma GCC pop_options
#endif

typedef Py_ssize_t (*helix_fn)(const helix_t *, Py_ssize_t, Py_ssize_t);
static rows_fn best_rows = magnus_rows_generic;
static helix_fn best_helix = helix_rows_generic;
static const char *best_name = "generic";

/* ---------------------------------------------------------------------------------------- */
/* buffers */

/* The buffer of obj as ndim dimensions of the given shape (-1: any extent, read back from
 * view->shape), C-contiguous float64 (int64 when integer), writable when asked: 0, or -1 with
 * a ValueError naming the argument and nothing held. A NULL view->format means unsigned bytes
 * (the buffer protocol's default), so it is refused as 'B'. */
static int get_buffer(PyObject *obj, Py_buffer *view, int writable, int integer, int ndim,
                      const Py_ssize_t *shape, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    view->obj = NULL;
    if (PyObject_GetBuffer(obj, view, flags) < 0) { /* e.g. "ndarray is not C-contiguous" */
        view->obj = NULL;
        return -1;
    }
    const char *fmt = view->format ? view->format : "B";
    const char *f = fmt;
    if (*f == '<' || *f == '=' || *f == '@')
        f++;
    int ok = view->itemsize == 8 && f[0] != '\0' && f[1] == '\0'
             && (integer ? (f[0] == 'q' || f[0] == 'l') : f[0] == 'd');
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s: expected %s, got format '%s'", name,
                     integer ? "int64" : "float64", fmt);
        goto fail;
    }
    if (view->ndim != ndim || (ndim > 0 && view->shape == NULL)) {
        PyErr_Format(PyExc_ValueError, "%s: expected %d dimensions, got %d", name, ndim,
                     view->ndim);
        goto fail;
    }
    for (int i = 0; i < ndim; i++)
        if (shape[i] >= 0 && view->shape[i] != shape[i]) {
            PyErr_Format(PyExc_ValueError, "%s: dimension %d is %zd, expected %zd", name, i,
                         view->shape[i], shape[i]);
            goto fail;
        }
    return 0;
fail:
    PyBuffer_Release(view);
    view->obj = NULL;
    return -1;
}

#define SHAPE(...) ((const Py_ssize_t[]){__VA_ARGS__})
#define ANY (-1)

#define NBUF 11

static PyObject *py_magnus(PyObject *self, PyObject *args)
{
    PyObject *o[NBUF];
    Py_ssize_t K, n, row0, row1;
    int variant;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOnnnni", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &o[10], &K, &n, &row0, &row1, &variant))
        return NULL;
    const int tan = o[7] != Py_None;
    Py_buffer v[NBUF];
    memset(v, 0, sizeof v);
    PyObject *result = NULL;
    double *work = NULL;
    /* the sizes are read from the shapes of coef (B, K), h (S,) and rec (nout,) */
    if (K < 1 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "K >= 1 and n >= 0 required");
        return NULL;
    }
    static const char *names[NBUF] = {"coef", "ub", "zs", "h", "rec", "r", "D", "du", "dz",
                                      "ew", "ev"};
    if (get_buffer(o[0], &v[0], 0, 0, 2, SHAPE(ANY, K), names[0]) < 0
        || get_buffer(o[3], &v[3], 0, 0, 1, SHAPE(ANY), names[3]) < 0
        || get_buffer(o[4], &v[4], 0, 1, 1, SHAPE(ANY), names[4]) < 0)
        goto done;
    const Py_ssize_t B = v[0].shape[0], S = v[3].shape[0], nout = v[4].shape[0];
    const Py_ssize_t shapes[NBUF][4] = {{B, K}, {S, 3, 3, K}, {S, 3, K}, {S}, {nout},
                                        {B, nout, 3}, {B, nout, 3, 3}, {S, 3, 3, n},
                                        {S, 3, n}, {B, nout, 3, n}, {B, nout, 3, n}};
    static const int ndims[NBUF] = {2, 4, 3, 1, 1, 3, 4, 4, 3, 4, 4};
    for (int i = 0; i < NBUF; i++) {
        if ((i >= 7 && !tan) || i == 0 || i == 3 || i == 4)
            continue;
        if (get_buffer(o[i], &v[i], i == 5 || i == 6 || i >= 9, 0, ndims[i], shapes[i],
                       names[i]) < 0)
            goto done;
    }
    if (row0 < 0 || row1 > B || row0 > row1) {
        PyErr_SetString(PyExc_ValueError, "rows out of range");
        goto done;
    }
    const int64_t *rec = (const int64_t *)v[4].buf;
    for (Py_ssize_t k = 0; k < nout; k++)
        if (rec[k] < 0 || rec[k] > S || (k && rec[k] < rec[k - 1])) {
            PyErr_SetString(PyExc_ValueError, "rec must be non-decreasing steps in [0, S]");
            goto done;
        }
    plan_t P = {K, S, nout, tan ? n : 0, v[1].buf, v[2].buf, v[3].buf,
                tan ? v[7].buf : NULL, tan ? v[8].buf : NULL, rec};
    work = malloc((size_t)(K * WL + 6 * (tan ? n : 0) * WL + 1) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    rows_fn fn = variant == 1 ? magnus_rows_generic : best_rows;
    Py_BEGIN_ALLOW_THREADS
    fn(&P, v[0].buf, row0, row1, v[5].buf, v[6].buf, tan ? v[9].buf : NULL,
       tan ? v[10].buf : NULL, work);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    free(work);
    for (int i = 0; i < NBUF; i++)
        if (v[i].obj)
            PyBuffer_Release(&v[i]);
    return result;
}

#define HBUF 13

/* helix_rows(x, U0, dzeta, k, Z, ck, sk, r, D, z, u0, co, Je3, uZ, row0, row1, frames,
 * variant): the closed-form helix of a uniform one-rate arm (_helix_core.h) for rows
 * [row0, row1) of x (B, n), GIL released. Writes r (B, nZ, 3), D (B, nZ, 3, 3) (or d3
 * (B, nZ, 3) when frames = 0), zeta (B,); when u0 is given (the derivatives) u0 (B, 3),
 * co (5, B, nZ) = a, b, c, d, e and J e3 (B, nZ, 3), all three or none; when uZ is given the
 * strains u_hat (B, nZ, 3). Returns how many of the rows have !(zeta > 0). variant 0 the
 * fastest instruction set, 1 the portable build (the same bits). */
static PyObject *py_helix_rows(PyObject *self, PyObject *args)
{
    PyObject *o[HBUF];
    double k;
    Py_ssize_t row0, row1;
    int frames, variant;
    if (!PyArg_ParseTuple(args, "OOOdOOOOOOOOOOnnpi", &o[0], &o[1], &o[2], &k, &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &row0,
                          &row1, &frames, &variant))
        return NULL;
    Py_buffer v[HBUF];
    memset(v, 0, sizeof v);
    PyObject *result = NULL;
    static const char *names[HBUF] = {"x", "U0", "dzeta", "Z", "ck", "sk", "r", "D", "z", "u0",
                                      "co", "Je3", "u"};
    const int jac = o[9] != Py_None, strains = o[12] != Py_None;
    if ((o[10] != Py_None) != jac || (o[11] != Py_None) != jac) {
        PyErr_SetString(PyExc_ValueError, "u0, co and Je3: all None or all given");
        return NULL;
    }
    /* the sizes are read from the shapes of x (B, n) and Z (nZ,); frames: D (B, nZ, 3, 3),
     * else only d3, D (B, nZ, 3) */
    if (get_buffer(o[0], &v[0], 0, 0, 2, SHAPE(ANY, ANY), names[0]) < 0
        || get_buffer(o[3], &v[3], 0, 0, 1, SHAPE(ANY), names[3]) < 0)
        goto done;
    const Py_ssize_t B = v[0].shape[0], n = v[0].shape[1], nZ = v[3].shape[0];
    const Py_ssize_t shapes[HBUF][4] = {{B, n}, {3, n}, {n}, {nZ}, {nZ}, {nZ}, {B, nZ, 3},
                                        {B, nZ, 3, 3}, {B}, {B, 3}, {5, B, nZ}, {B, nZ, 3},
                                        {B, nZ, 3}};
    const int ndims[HBUF] = {2, 2, 1, 1, 1, 1, 3, frames ? 4 : 3, 1, 2, 3, 3, 3};
    for (int i = 1; i < HBUF; i++) {
        if ((i >= 9 && i <= 11 && !jac) || (i == 12 && !strains) || i == 3)
            continue;
        if (get_buffer(o[i], &v[i], i >= 6, 0, ndims[i], shapes[i], names[i]) < 0)
            goto done;
    }
    if (n < 1 || row0 < 0 || row1 > B || row0 > row1) {
        PyErr_SetString(PyExc_ValueError, "n >= 1 inputs and rows in range required");
        goto done;
    }
    const helix_t H = {B, n, nZ, frames, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf,
                       v[5].buf, k, v[6].buf, v[7].buf, v[8].buf, jac ? v[9].buf : NULL,
                       jac ? v[10].buf : NULL, jac ? v[11].buf : NULL,
                       strains ? v[12].buf : NULL};
    helix_fn fn = variant == 1 ? helix_rows_generic : best_helix;
    Py_ssize_t bad;
    Py_BEGIN_ALLOW_THREADS
    bad = fn(&H, row0, row1);
    Py_END_ALLOW_THREADS
    result = PyLong_FromSsize_t(bad);
done:
    for (int i = 0; i < HBUF; i++)
        if (v[i].obj)
            PyBuffer_Release(&v[i]);
    return result;
}

/* affine_rows(x, basis, start, out, row0, row1): out[i, p] = start[p] + sum_j basis[p, j]
 * x[i, j] for rows [row0, row1) of x (B, K), basis (P, K), start (P,), out (B, P), summed j = 0,
 * 1, ... from start (the numpy backend's order), GIL released: the strains of a batch from
 * their affine maps (twin/model/magnus.py batch_strains). */
static PyObject *py_affine_rows(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    Py_ssize_t row0, row1;
    if (!PyArg_ParseTuple(args, "OOOOnn", &o[0], &o[1], &o[2], &o[3], &row0, &row1))
        return NULL;
    Py_buffer v[4];
    memset(v, 0, sizeof v);
    PyObject *result = NULL;
    if (get_buffer(o[0], &v[0], 0, 0, 2, SHAPE(ANY, ANY), "x") < 0
        || get_buffer(o[1], &v[1], 0, 0, 2, SHAPE(ANY, v[0].shape[1]), "basis") < 0
        || get_buffer(o[2], &v[2], 0, 0, 1, SHAPE(v[1].shape[0]), "start") < 0
        || get_buffer(o[3], &v[3], 1, 0, 2, SHAPE(v[0].shape[0], v[1].shape[0]), "out") < 0)
        goto done;
    const Py_ssize_t B = v[0].shape[0], K = v[0].shape[1], P = v[1].shape[0];
    if (row0 < 0 || row1 > B || row0 > row1) {
        PyErr_SetString(PyExc_ValueError, "rows out of range");
        goto done;
    }
    const double *x = v[0].buf, *b = v[1].buf, *st = v[2].buf;
    double *out = v[3].buf;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = row0; i < row1; i++) {
        const double *xi = x + K * i;
        double *oi = out + P * i;
        for (Py_ssize_t p = 0; p < P; p++) {
            const double *bp = b + K * p;
            double acc = st[p];
            for (Py_ssize_t j = 0; j < K; j++)
                acc += bp[j] * xi[j];
            oi[p] = acc;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    for (int i = 0; i < 4; i++)
        if (v[i].obj)
            PyBuffer_Release(&v[i]);
    return result;
}

/* The exponential's coefficients (ch, s, b, c, d, e) of t^2 as the kernel evaluates them (for
 * the accuracy test against mpmath). */
static PyObject *py_exp_coefficients(PyObject *self, PyObject *arg)
{
    double x = PyFloat_AsDouble(arg), co[6];
    if (x == -1.0 && PyErr_Occurred())
        return NULL;
    if (x < 0) {
        PyErr_SetString(PyExc_ValueError, "t^2 >= 0 required");
        return NULL;
    }
    coefficients_generic(x, co);
    return Py_BuildValue("(dddddd)", co[0], co[1], co[2], co[3], co[4], co[5]);
}

/* ---------------------------------------------------------------------------------------- */
/* the loaded statics (_statics_core.h; twin/model/statics/solve.py prepares the inputs)
 *
 *   params = (n, h, m_ref, L, m_tip (3 floats), extensible)
 *   opts = (load_steps, tol, max_iter, max_halvings, max_load_steps, cuts, conservative)
 *
 *   statics_newton(stage, params, lam, tol, max_iter, D, m, T, c, dr, de)
 *       -> (ok, iterations, best, residual, merit, tip): Newton from (D, m), which are
 *          overwritten with the final state; T (n, 6, 6), c (n, 6), dr (n, 3), de (n,) out.
 *   statics_modes(T, D, m, K (n+1, 3), L, X or None, forward or None) -> (count, neutral):
 *       the scaled Jacobi frames X (n+1, 6, 3) and the counted crossings (n, 3) int64 out.
 *   statics_continuation(stage, params, frame, opts, D, m, T, c, dr, de)
 *       -> (status, unstable, neutral, iterations, accepted, lost, lam, lam_new, best,
 *           last_it, residual, merit, tip)
 *   statics_batch(stage (B, n, 3, ST_W), params, frame, opts, origin, tip_r (B, 3),
 *                 tip_d3 (B, 3), info (B, 5) int64, row0, row1)
 *   statics_condense(T (n, 6, 6), c (n, 6, q), tip (3, q), x (n+1, 6, q) out, q): the
 *       condensed linear system (st_condense_q); ArithmeticError when it is singular
 *   statics_tangents(stage, dstage (P, n, 3, ST_W), params, lam, D, m, J (n, 6, 6 + P),
 *                    R (n, 3, 6 + P)): the exact derivatives of the RKMK4 map of every
 *       interval along the node directions and the P stage perturbations (st_tangents)
 *       rows [row0, row1) of a batch of grids, GIL released; info per solve: status,
 *       unstable modes, iterations, accepted load steps, lost stability. */

static int parse_params(PyObject *p, st_grid *g)
{
    Py_ssize_t n;
    double mt[3];
    int ext;
    if (!PyArg_ParseTuple(p, "nddd(ddd)p", &n, &g->h, &g->m_ref, &g->L, &mt[0], &mt[1], &mt[2],
                          &ext))
        return -1;
    if (n < 1 || !(g->h > 0) || !(g->m_ref > 0) || !(g->L > 0)) {
        PyErr_SetString(PyExc_ValueError, "statics: n >= 1, h, m_ref, L > 0 required");
        return -1;
    }
    g->n = n;
    memcpy(g->m_tip, mt, sizeof mt);
    g->extensible = ext;
    g->stage = NULL;
    return 0;
}

static int parse_opts(PyObject *p, st_opts *o)
{
    if (!PyArg_ParseTuple(p, "idiiiip", &o->load_steps, &o->tol, &o->max_iter, &o->max_halvings,
                          &o->max_load_steps, &o->cuts, &o->conservative))
        return -1;
    if (o->load_steps < 1 || o->max_iter < 0 || o->cuts < 0 || o->cuts > 60
        || !(o->tol > 0)) {
        PyErr_SetString(PyExc_ValueError, "statics: invalid continuation options");
        return -1;
    }
    return 0;
}

#define NST 8

static void release_all(Py_buffer *v, int count)
{
    for (int i = 0; i < count; i++)
        if (v[i].obj)
            PyBuffer_Release(&v[i]);
}

/* The buffers of one statics state (the stage array, read only; D, m, T, c, dr, de, written)
 * checked against the grid's n, and a workspace for it: 0, or -1 with an exception set and
 * nothing held. Shared by the Newton and the continuation entries. */
static int state_buffers(PyObject **o, Py_ssize_t n, Py_ssize_t want[7], Py_buffer v[7],
                         st_ws *w)
{
    static const char *names[7] = {"stage", "D", "m", "T", "c", "dr", "de"};
    const Py_ssize_t sizes[7] = {n * 3 * ST_W, (n + 1) * 9, (n + 1) * 3, n * 36, n * 6, n * 3, n};
    memset(v, 0, 7 * sizeof *v);
    const Py_ssize_t shapes[7][3] = {{n, 3, ST_W}, {n + 1, 3, 3}, {n + 1, 3}, {n, 6, 6}, {n, 6},
                                     {n, 3}, {n}};
    static const int ndims[7] = {3, 3, 2, 3, 2, 2, 1};
    for (int i = 0; i < 7; i++) {
        want[i] = sizes[i];
        if (get_buffer(o[i], &v[i], i >= 1, 0, ndims[i], shapes[i], names[i]) < 0) {
            release_all(v, 7);
            return -1;
        }
    }
    if (st_ws_alloc(w, n) < 0) {
        release_all(v, 7);
        PyErr_NoMemory();
        return -1;
    }
    return 0;
}

/* Copy a solved state into the buffers of state_buffers (D, m, T, c, dr, de); T NULL: the
 * transfer matrices are not valid (a non-finite merit) and are written as NaN. No Python API:
 * called with the GIL released. */
static void write_state(Py_buffer v[7], const Py_ssize_t want[7], const st_state *s,
                        const double *T)
{
    memcpy(v[1].buf, s->D, (size_t)want[1] * sizeof(double));
    memcpy(v[2].buf, s->m, (size_t)want[2] * sizeof(double));
    if (T)
        memcpy(v[3].buf, T, (size_t)want[3] * sizeof(double));
    else
        for (Py_ssize_t i = 0; i < want[3]; i++)
            ((double *)v[3].buf)[i] = NAN;
    memcpy(v[4].buf, s->c, (size_t)want[4] * sizeof(double));
    memcpy(v[5].buf, s->dr, (size_t)want[5] * sizeof(double));
    memcpy(v[6].buf, s->de, (size_t)want[6] * sizeof(double));
}

static PyObject *py_statics_newton(PyObject *self, PyObject *args)
{
    PyObject *o[NST], *par;
    double lam, tol;
    int max_iter;
    if (!PyArg_ParseTuple(args, "OOddiOOOOOO", &o[0], &par, &lam, &tol, &max_iter, &o[1],
                          &o[2], &o[3], &o[4], &o[5], &o[6]))
        return NULL;
    st_grid g;
    if (parse_params(par, &g) < 0)
        return NULL;
    if (max_iter < 0) {
        PyErr_SetString(PyExc_ValueError, "max_iter >= 0 required");
        return NULL;
    }
    const Py_ssize_t n = g.n;
    Py_ssize_t want[7];
    Py_buffer v[7];
    st_ws w;
    if (state_buffers(o, n, want, v, &w) < 0)
        return NULL;
    g.stage = v[0].buf;
    int cur = 0;
    st_newton_out r;
    Py_BEGIN_ALLOW_THREADS
    memcpy(w.s[0].D, v[1].buf, (size_t)want[1] * sizeof(double));
    memcpy(w.s[0].m, v[2].buf, (size_t)want[2] * sizeof(double));
    r = st_newton(&g, &w, &cur, lam, tol, max_iter);
    write_state(v, want, &w.s[cur], isfinite(w.s[cur].merit) ? w.T : NULL);
    Py_END_ALLOW_THREADS
    const st_state *s = &w.s[cur];
    PyObject *res = Py_BuildValue("(Oidd d(ddd))", r.ok ? Py_True : Py_False, r.it, r.best,
                                  s->residual, s->merit, s->tip[0], s->tip[1], s->tip[2]);
    st_ws_free(&w);
    release_all(v, 7);
    return res;
}

static PyObject *py_statics_modes(PyObject *self, PyObject *args)
{
    PyObject *o[6];
    double L;
    if (!PyArg_ParseTuple(args, "OOOOdOO", &o[0], &o[1], &o[2], &o[3], &L, &o[4], &o[5]))
        return NULL;
    static const char *names[5] = {"T", "D", "m", "K", "X"};
    Py_buffer v[6];
    memset(v, 0, sizeof v);
    if (get_buffer(o[0], &v[0], 0, 0, 3, SHAPE(ANY, 6, 6), names[0]) < 0)
        return NULL;
    const Py_ssize_t n = v[0].shape[0];
    if (n < 1 || !(L > 0)) {
        release_all(v, 6);
        PyErr_SetString(PyExc_ValueError, "statics_modes: n >= 1 intervals and L > 0 required");
        return NULL;
    }
    const Py_ssize_t want[5] = {n * 36, (n + 1) * 9, (n + 1) * 3, (n + 1) * 3, (n + 1) * 18};
    const Py_ssize_t shapes[5][3] = {{n, 6, 6}, {n + 1, 3, 3}, {n + 1, 3}, {n + 1, 3},
                                     {n + 1, 6, 3}};
    static const int ndims[5] = {3, 3, 2, 2, 3};
    for (int i = 1; i < 5; i++) {
        if (i == 4 && o[4] == Py_None)
            continue;
        if (get_buffer(o[i], &v[i], i == 4, 0, ndims[i], shapes[i], names[i]) < 0) {
            release_all(v, 6);
            return NULL;
        }
    }
    if (o[5] != Py_None && get_buffer(o[5], &v[5], 1, 1, 2, SHAPE(n, 3), "forward") < 0) {
        release_all(v, 6);
        return NULL;
    }
    const double *K = v[3].buf;
    for (Py_ssize_t i = 0; i < want[3]; i++)
        if (!(K[i] > 0) || !isfinite(K[i])) {
            release_all(v, 6);
            PyErr_SetString(PyExc_ValueError, "statics_modes: K must be positive and finite");
            return NULL;
        }
    st_ws w;
    if (st_ws_alloc(&w, n) < 0) {
        release_all(v, 6);
        return PyErr_NoMemory();
    }
    int count, neutral = 0;
    Py_BEGIN_ALLOW_THREADS
    count = st_modes(n, L, &w, v[0].buf, v[1].buf, v[2].buf, K, &neutral);
    if (count >= 0 && v[4].obj)
        memcpy(v[4].buf, w.Y, (size_t)want[4] * sizeof(double));
    if (count >= 0 && v[5].obj)
        for (Py_ssize_t i = 0; i < 3 * n; i++)
            ((int64_t *)v[5].buf)[i] = w.forward[i];
    Py_END_ALLOW_THREADS
    st_ws_free(&w);
    release_all(v, 6);
    if (count < 0) {
        PyErr_SetString(PyExc_ArithmeticError,
                        "statics_modes: a transfer matrix or a Jacobi frame is singular");
        return NULL;
    }
    return Py_BuildValue("(ii)", count, neutral);
}

static int check_frame(PyObject *obj, double *F)
{
    Py_buffer b;
    if (get_buffer(obj, &b, 0, 0, 2, SHAPE(3, 3), "frame") < 0)
        return -1;
    memcpy(F, b.buf, 9 * sizeof(double));
    PyBuffer_Release(&b);
    return 0;
}

static PyObject *py_statics_continuation(PyObject *self, PyObject *args)
{
    PyObject *o[7], *par, *fr, *op;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &o[0], &par, &fr, &op, &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6]))
        return NULL;
    st_grid g;
    st_opts opt;
    double F[9];
    if (parse_params(par, &g) < 0 || parse_opts(op, &opt) < 0 || check_frame(fr, F) < 0)
        return NULL;
    const Py_ssize_t n = g.n;
    Py_ssize_t want[7];
    Py_buffer v[7];
    st_ws w;
    if (state_buffers(o, n, want, v, &w) < 0)
        return NULL;
    g.stage = v[0].buf;
    st_cont_out r;
    Py_BEGIN_ALLOW_THREADS
    r = st_continuation(&g, &w, F, &opt);
    if (r.status == ST_OK)
        write_state(v, want, &w.acc, w.Tacc);
    Py_END_ALLOW_THREADS
    const st_state *s = &w.acc;
    PyObject *res = Py_BuildValue("(iiiiiidddidd(ddd))", r.status, r.unstable, r.neutral,
                                  r.iterations, r.accepted, r.lost, r.lam, r.lam_new, r.best,
                                  r.last_it, s->residual, s->merit, s->tip[0], s->tip[1],
                                  s->tip[2]);
    st_ws_free(&w);
    release_all(v, 7);
    return res;
}

static PyObject *py_statics_batch(PyObject *self, PyObject *args)
{
    PyObject *o[4], *par, *fr, *op, *org;
    Py_ssize_t row0, row1;
    if (!PyArg_ParseTuple(args, "OOOOOOOOnn", &o[0], &par, &fr, &op, &org, &o[1], &o[2], &o[3],
                          &row0, &row1))
        return NULL;
    st_grid g;
    st_opts opt;
    double F[9], origin[3];
    if (parse_params(par, &g) < 0 || parse_opts(op, &opt) < 0 || check_frame(fr, F) < 0)
        return NULL;
    if (!PyArg_ParseTuple(org, "ddd", &origin[0], &origin[1], &origin[2]))
        return NULL;
    const Py_ssize_t n = g.n;
    static const char *names[4] = {"stage", "tip_r", "tip_d3", "info"};
    Py_buffer v[4];
    memset(v, 0, sizeof v);
    if (get_buffer(o[0], &v[0], 0, 0, 4, SHAPE(ANY, n, 3, ST_W), names[0]) < 0)
        return NULL;
    const Py_ssize_t B = v[0].shape[0];
    const Py_ssize_t shapes[4][2] = {{0, 0}, {B, 3}, {B, 3}, {B, 5}};
    for (int i = 1; i < 4; i++)
        if (get_buffer(o[i], &v[i], 1, i == 3, 2, shapes[i], names[i]) < 0) {
            release_all(v, 4);
            return NULL;
        }
    if (row0 < 0 || row1 > B || row0 > row1) {
        release_all(v, 4);
        PyErr_SetString(PyExc_ValueError, "rows out of range");
        return NULL;
    }
    st_ws w;
    if (st_ws_alloc(&w, n) < 0) {
        release_all(v, 4);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t b = row0; b < row1; b++) {
        g.stage = (const double *)v[0].buf + b * n * 3 * ST_W;
        const st_cont_out r = st_continuation(&g, &w, F, &opt);
        double *tr = (double *)v[1].buf + 3 * b, *td = (double *)v[2].buf + 3 * b;
        int64_t *info = (int64_t *)v[3].buf + 5 * b;
        info[0] = r.status;
        info[1] = r.unstable;
        info[2] = r.iterations;
        info[3] = r.accepted;
        info[4] = r.lost;
        if (r.status != ST_OK) {
            for (int i = 0; i < 3; i++)
                tr[i] = td[i] = NAN;
            continue;
        }
        double acc[3] = {origin[0], origin[1], origin[2]};
        for (Py_ssize_t k = 0; k < n; k++)
            for (int i = 0; i < 3; i++)
                acc[i] = acc[i] + w.acc.dr[3 * k + i];
        const double *Dn = w.acc.D + 9 * n;
        for (int i = 0; i < 3; i++) {
            tr[i] = acc[i];
            td[i] = Dn[3 * i + 2];
        }
    }
    Py_END_ALLOW_THREADS
    st_ws_free(&w);
    release_all(v, 4);
    Py_RETURN_NONE;
}

static PyObject *py_statics_tangents(PyObject *self, PyObject *args)
{
    PyObject *o[6], *par;
    double lam;
    if (!PyArg_ParseTuple(args, "OOOdOOOO", &o[0], &o[1], &par, &lam, &o[2], &o[3], &o[4],
                          &o[5]))
        return NULL;
    st_grid g;
    if (parse_params(par, &g) < 0)
        return NULL;
    const Py_ssize_t n = g.n;
    static const char *names[6] = {"stage", "dstage", "D", "m", "J", "R"};
    Py_buffer v[6];
    memset(v, 0, sizeof v);
    if (get_buffer(o[1], &v[1], 0, 0, 4, SHAPE(ANY, n, 3, ST_W), names[1]) < 0)
        return NULL;
    const Py_ssize_t P = v[1].shape[0], nb = 6 + P;
    const Py_ssize_t shapes[6][4] = {{n, 3, ST_W}, {P, n, 3, ST_W}, {n + 1, 3, 3}, {n + 1, 3},
                                     {n, 6, nb}, {n, 3, nb}};
    static const int ndims[6] = {3, 4, 3, 2, 3, 3};
    for (int i = 0; i < 6; i++)
        if (i != 1 && get_buffer(o[i], &v[i], i >= 4, 0, ndims[i], shapes[i], names[i]) < 0) {
            release_all(v, 6);
            return NULL;
        }
    g.stage = v[0].buf;
    Py_BEGIN_ALLOW_THREADS
    st_tangents(&g, lam, v[2].buf, v[3].buf, v[1].buf, P, v[4].buf, v[5].buf);
    Py_END_ALLOW_THREADS
    release_all(v, 6);
    Py_RETURN_NONE;
}

static PyObject *py_statics_condense(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    int q;
    if (!PyArg_ParseTuple(args, "OOOOi", &o[0], &o[1], &o[2], &o[3], &q))
        return NULL;
    if (q < 1 || q > 16) {
        PyErr_SetString(PyExc_ValueError, "statics_condense: 1 <= q <= 16 right-hand sides");
        return NULL;
    }
    static const char *names[4] = {"T", "c", "tip", "x"};
    Py_buffer v[4];
    memset(v, 0, sizeof v);
    if (get_buffer(o[0], &v[0], 0, 0, 3, SHAPE(ANY, 6, 6), names[0]) < 0)
        return NULL;
    const Py_ssize_t n = v[0].shape[0];
    const Py_ssize_t shapes[4][3] = {{n, 6, 6}, {n, 6, q}, {3, q}, {n + 1, 6, q}};
    static const int ndims[4] = {3, 3, 2, 3};
    for (int i = 1; i < 4; i++)
        if (get_buffer(o[i], &v[i], i == 3, 0, ndims[i], shapes[i], names[i]) < 0) {
            release_all(v, 4);
            return NULL;
        }
    double *P = malloc((size_t)(n > 0 ? n : 1) * 6 * (3 + q) * sizeof(double));
    if (!P) {
        release_all(v, 4);
        return PyErr_NoMemory();
    }
    int rc;
    Py_BEGIN_ALLOW_THREADS
    rc = st_condense_q(n, q, v[0].buf, v[1].buf, v[2].buf, P, v[3].buf);
    Py_END_ALLOW_THREADS
    free(P);
    release_all(v, 4);
    if (rc < 0) {
        PyErr_SetString(PyExc_ArithmeticError,
                        "statics_condense: the shooting Jacobian is singular (or not finite)");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* ---------------------------------------------------------------------------------------- */
/* the twin's rest geometry (twin/sim/rest.py states it; tests/reference.py holds the numpy
 * version it reproduces bit for bit on this build): two passes around numpy's arctan2, whose
 * vectorised implementation C's atan2 does not reproduce.
 *
 *   rest_frames(nodes (N+1, 3), D (2N+1, 3, 3), lengths (N,), frames (N, 3, 3),
 *               w (N+1, 3), s (N+1,), c (N+1,))
 *       -> the smallest cos(D_mid e3, chord) (align_rotation needs > -1): chords, lengths,
 *       body frames (align_rotation(D_mid e3, chord) D_mid) and of each joint's rest
 *       rotation Q = F_{k-1}^T F_k the log's skew vector w, |w| and cos.
 *   rest_joints(w (N+1, 3), s (N+1,), th (N+1,), phi (N+1, 3), axes (N+1, 3, 3),
 *               slide (N+1, 3), quat (N+1, 4))
 *       phi = log Q, the mid-frame exp(-phi/2) transposed (rows: the joint's axes), its
 *       tangent row, the quaternion of phi.
 * Operation order: every sum written out, left to right ((a0 b0 + a1 b1) + a2 b2 for a 3x3
 * product, (x0^2 + x1^2) + x2^2 for a norm), no fused multiply-add; the numpy backend
 * (twin/model/kernels/_numpy.py, rest_frames / rest_joints) writes the same sums element by
 * element, so no BLAS's order of operations enters either. */

static void mat3_mul(const double *a, const double *b, double *c)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            c[3 * i + j] = (a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j]) + a[3 * i + 2] * b[6 + j];
}

static double rest_frames(Py_ssize_t N, const double *nodes, const double *D, double *len,
                          double *F, double *w, double *s, double *c)
{
    double c_min = 1.0;
    for (Py_ssize_t k = 0; k < N; k++) {
        const double *x0 = nodes + 3 * k, *x1 = x0 + 3, *Dm = D + 9 * (2 * k + 1);
        double t[3], a[3] = {Dm[2], Dm[5], Dm[8]}, V[9], VV[9], R[9];
        for (int i = 0; i < 3; i++)
            t[i] = x1[i] - x0[i];
        len[k] = sqrt((t[0] * t[0] + t[1] * t[1]) + t[2] * t[2]);
        for (int i = 0; i < 3; i++)
            t[i] = t[i] / len[k];
        double v0 = a[1] * t[2] - a[2] * t[1], v1 = a[2] * t[0] - a[0] * t[2];
        double v2 = a[0] * t[1] - a[1] * t[0];
        double cc = (a[0] * t[0] + a[1] * t[1]) + a[2] * t[2];
        c_min = cc < c_min ? cc : c_min;
        V[0] = 0.0; V[1] = -v2; V[2] = v1;
        V[3] = v2; V[4] = 0.0; V[5] = -v0;
        V[6] = -v1; V[7] = v0; V[8] = 0.0;
        mat3_mul(V, V, VV);
        double den = 1 + cc;
        for (int i = 0; i < 9; i++)
            R[i] = ((i % 4 == 0 ? 1.0 : 0.0) + V[i]) + VV[i] / den;
        mat3_mul(R, Dm, F + 9 * k);
    }
    static const double eye[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    for (Py_ssize_t k = 0; k <= N; k++) {
        const double *P = k == 0 ? eye : F + 9 * (k - 1);
        const double *C = k == N ? D + 9 * (2 * N) : F + 9 * k;
        double Pt[9], Q[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                Pt[3 * i + j] = P[3 * j + i];
        mat3_mul(Pt, C, Q);
        double *wk = w + 3 * k;
        wk[0] = 0.5 * (Q[7] - Q[5]);
        wk[1] = 0.5 * (Q[2] - Q[6]);
        wk[2] = 0.5 * (Q[3] - Q[1]);
        s[k] = sqrt((wk[0] * wk[0] + wk[1] * wk[1]) + wk[2] * wk[2]);
        c[k] = 0.5 * (((Q[0] + Q[4]) + Q[8]) - 1.0);
    }
    return c_min;
}

static void rest_joints(Py_ssize_t n, const double *w, const double *s, const double *th,
                        double *phi, double *axes, double *slide, double *quat)
{
    for (Py_ssize_t k = 0; k < n; k++) {
        const double *wk = w + 3 * k;
        int small = s[k] < 1e-6;
        double f = small ? 1.0 + th[k] * th[k] / 6.0 : th[k] / s[k];
        double *p = phi + 3 * k, x[3], R[9];
        for (int i = 0; i < 3; i++) {
            p[i] = f * wk[i];
            x[i] = -0.5 * p[i];
        }
        double t2 = (x[0] * x[0] + x[1] * x[1]) + x[2] * x[2];
        int nz = t2 != 0;
        double t = sqrt(t2), co = cos(t);
        double a = sin(t) / (nz ? t : 1.0), b = (1.0 - co) / (nz ? t2 : 1.0);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                R[3 * i + j] = (b * x[i]) * x[j];
        double ax0 = a * x[0], ax1 = a * x[1], ax2 = a * x[2];
        R[1] -= ax2; R[3] += ax2; R[2] += ax1; R[6] -= ax1; R[5] -= ax0; R[7] += ax0;
        R[0] += co; R[4] += co; R[8] += co;
        double *A = axes + 9 * k;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                A[3 * i + j] = R[3 * j + i];
        for (int i = 0; i < 3; i++)
            slide[3 * k + i] = A[6 + i];
        double q2 = (p[0] * p[0] + p[1] * p[1]) + p[2] * p[2];
        int qs = q2 < 1e-8;
        double ts = sqrt(qs ? 1.0 : q2);
        double sh = qs ? 0.5 - q2 / 48 : sin(ts / 2) / ts;
        double *q = quat + 4 * k;
        q[0] = cos(sqrt(q2) / 2);
        for (int i = 0; i < 3; i++)
            q[1 + i] = sh * p[i];
    }
}

static PyObject *py_rest_frames(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    Py_ssize_t N;
    if (!PyArg_ParseTuple(args, "nOOOOOOO", &N, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6]))
        return NULL;
    if (N < 1) {
        PyErr_SetString(PyExc_ValueError, "rest_frames: N >= 1 required");
        return NULL;
    }
    static const char *names[7] = {"nodes", "D", "lengths", "frames", "w", "s", "c"};
    const Py_ssize_t shapes[7][3] = {{N + 1, 3}, {2 * N + 1, 3, 3}, {N}, {N, 3, 3}, {N + 1, 3},
                                     {N + 1}, {N + 1}};
    static const int ndims[7] = {2, 3, 1, 3, 2, 1, 1};
    Py_buffer v[7];
    memset(v, 0, sizeof v);
    for (int i = 0; i < 7; i++)
        if (get_buffer(o[i], &v[i], i >= 2, 0, ndims[i], shapes[i], names[i]) < 0) {
            release_all(v, i);
            return NULL;
        }
    double c_min = rest_frames(N, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, v[5].buf,
                               v[6].buf);
    release_all(v, 7);
    return PyFloat_FromDouble(c_min);
}

static PyObject *py_rest_joints(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "nOOOOOOO", &n, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6]))
        return NULL;
    static const char *names[7] = {"w", "s", "th", "phi", "axes", "slide", "quat"};
    if (n < 0) {
        PyErr_SetString(PyExc_ValueError, "rest_joints: n >= 0 required");
        return NULL;
    }
    const Py_ssize_t shapes[7][3] = {{n, 3}, {n}, {n}, {n, 3}, {n, 3, 3}, {n, 3}, {n, 4}};
    static const int ndims[7] = {2, 1, 1, 2, 3, 2, 2};
    Py_buffer v[7];
    memset(v, 0, sizeof v);
    for (int i = 0; i < 7; i++)
        if (get_buffer(o[i], &v[i], i >= 3, 0, ndims[i], shapes[i], names[i]) < 0) {
            release_all(v, i);
            return NULL;
        }
    rest_joints(n, v[0].buf, v[1].buf, v[2].buf, v[3].buf, v[4].buf, v[5].buf, v[6].buf);
    release_all(v, 7);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"rest_frames", py_rest_frames, METH_VARARGS,
     "The twin's rest frames and joint logs' parts (see rest_frames)."},
    {"rest_joints", py_rest_joints, METH_VARARGS,
     "The twin's joint rotation vectors, axes and quaternions (see rest_joints)."},
    {"magnus", py_magnus, METH_VARARGS, "Rows of the Magnus kernel (module docstring)."},
    {"helix_rows", py_helix_rows, METH_VARARGS,
     "Rows of the closed-form one-rate helix (see helix_rows)."},
    {"affine_rows", py_affine_rows, METH_VARARGS,
     "Rows of an affine map of a batch (see affine_rows)."},
    {"exp_coefficients", py_exp_coefficients, METH_O,
     "(cos(t/2), sin(t/2)/t, b, c, d, e) of t^2 as the kernel evaluates them."},
    {"statics_newton", py_statics_newton, METH_VARARGS, "Newton on one loaded statics grid."},
    {"statics_modes", py_statics_modes, METH_VARARGS, "The Jacobi conjugate-point count."},
    {"statics_continuation", py_statics_continuation, METH_VARARGS,
     "The load continuation of one loaded statics solve."},
    {"statics_condense", py_statics_condense, METH_VARARGS,
     "The condensed multiple-shooting system for q right-hand sides."},
    {"statics_tangents", py_statics_tangents, METH_VARARGS,
     "The exact interval Jacobians of the RKMK4 map (sensitivities)."},
    {"statics_batch", py_statics_batch, METH_VARARGS,
     "Load continuations of rows of a batch of grids (GIL released)."},
    {NULL, NULL, 0, NULL},
};

/* Module execution (multi-phase initialisation): the SIMD variant and the constants. */
static int exec_module(PyObject *m)
{
#ifdef HAVE_AVX2
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx2")) {
        best_rows = magnus_rows_avx2;
        best_helix = helix_rows_avx2;
        best_name = "avx2";
    }
#endif
    if (PyModule_AddStringConstant(m, "ISA", best_name) < 0
        || PyModule_AddIntConstant(m, "LANES", WL) < 0)
        return -1;
    return 0;
}

static PyModuleDef_Slot slots[] = {
    {Py_mod_exec, exec_module},
#ifdef Py_mod_gil
    {Py_mod_gil, Py_MOD_GIL_NOT_USED},
#endif
    {0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_native",
    "twin's compiled kernels (twin/model/kernels: call them through that layer).", 0,
    methods, slots, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__native(void)
{
    return PyModuleDef_Init(&module);
}
