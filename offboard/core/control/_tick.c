/*
 * offboard.control._tick -- the MPC's per-tick arithmetic, compiled.
 *
 * mpc.py builds every matrix of the condensed MPC once per configuration. What is left per
 * tick is a few matrix-vector products and element-wise steps; through numpy each costs
 * about 1 us of call overhead, together several times DAQP's own solve. Here they are one
 * call each. Nothing in this file allocates after construction, and nothing touches a
 * clock, a socket or a file: it is pure arithmetic on numbers the caller hands over.
 *
 * Tick(k, bound_map, lower0, upper0, output_state, yaw_state, yaw_output, u_min, u_max,
 *      v, x_prev, f, lower, upper)
 *   prepare(state, preview) -> int   (PREPARE_OK, or a BAD_* / NOT_FINITE_* code)
 *     v = [u(k-1) (p) | Delta x (n) | y (q) | R (N q)], v[:p] written by the caller
 *     Delta x = x(k) - x(k-1), its yaw entry wrapped to [-pi, pi)
 *     y       = x(k)[output_state]
 *     R       = preview (N x q), its yaw column moved by whole turns towards x(k)'s yaw
 *     f       = K v[p:]
 *     lower   = lower0 - L v[:p+n+q],   upper = upper0 - L v[:p+n+q]
 *     x(k-1) <- x(k)
 *   The inputs are checked before anything is written: after a non-zero code nothing changed.
 *   v, x_prev, f, lower and upper are the caller's arrays, held (and kept alive) from
 *   construction; K, L, lower0 and upper0 are copied.
 *
 *   commit(du)
 *     u(k) = clip(u(k-1) + du[:p], u_min, u_max), written over v[:p]; du must be finite
 *     (qp.py's residual check refuses any other solution before it gets here)
 *
 * observe(out, state, x_prev, observer_in, observer_t, gain) -> out
 *   The MPC's increment observer (MPC.observed_state), for observer_t of m x t:
 *     out = state;  out[:t] = g state[:t] + observer_in @ observer_t + (1 - g) x_prev[:t]
 *   in numpy's order, term by term: (g s_i + sum_j in_j T_ji) + x_prev_i (1 - g), the sum
 *   over j in index order (numpy's BLAS may sum it otherwise: equal to a few ulps). out and
 *   state have one size n >= t; out may be state. A non-finite state passes through.
 *
 * record(observer_in, dx, u, u_prev)
 *   observer_in = [dx[:n] | u - u_prev], n = len(observer_in) - len(u): the increment and
 *   the move a tick leaves to the next one's observer.
 *
 * Residual(a).max_violation(x, lower, upper) -> float
 *   max(0, max_i max(lower_i - (a x)_i, (a x)_i - upper_i)); +inf when x is not finite,
 *   NaN when a bound is NaN.
 *
 * Matrices are stored transposed, so every product is a run of axpy updates over one
 * contiguous column, which compilers vectorise without reassociating a reduction.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define PI 3.14159265358979323846 /* rounds to the double math.pi */

enum {
    PREPARE_OK = 0,
    BAD_STATE = 1,
    BAD_PREVIEW = 2,
    NOT_FINITE_STATE = 3,
    NOT_FINITE_PREVIEW = 4,
};

#define ANY (-1)

/* Python's (angle + pi) % (2 pi) - pi, bit for bit (float_rem in Objects/floatobject.c). */
static double wrap_pi(double angle)
{
    const double two_pi = 2.0 * PI;
    double mod = fmod(angle + PI, two_pi);
    if (mod != 0.0) {
        if (mod < 0.0) {
            mod += two_pi;
        }
    }
    else {
        mod = copysign(0.0, two_pi);
    }
    return mod - PI;
}

/* Whether buffer `view` is float64 with `ndim` dimensions of sizes d0 (and d1), ANY for any. */
static int is_f64(const Py_buffer *view, int ndim, Py_ssize_t d0, Py_ssize_t d1)
{
    return view->itemsize == 8 && view->format != NULL && strcmp(view->format, "d") == 0 &&
           view->ndim == ndim && (d0 == ANY || view->shape[0] == d0) &&
           (ndim == 1 || d1 == ANY || view->shape[1] == d1);
}

/* Acquire a float64 C-contiguous buffer of the given shape, or set ValueError. */
static int get_f64(PyObject *obj, Py_buffer *view, int writable, int ndim, Py_ssize_t d0,
                   Py_ssize_t d1, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        return -1;
    }
    if (!is_f64(view, ndim, d0, d1)) {
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous float64 %d-D array of %s",
                     name, ndim, "the configured size");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static void *alloc_doubles(Py_ssize_t count)
{
    void *out = PyMem_Malloc(sizeof(double) * (size_t)(count > 0 ? count : 1));
    if (out == NULL) {
        PyErr_NoMemory();
    }
    return out;
}

/*
 * Matrix-vector products go to the BLAS that SciPy ships (OpenBLAS, with kernels chosen for
 * the CPU at load time), through the function pointers scipy.linalg.cython_blas publishes
 * for compiled callers. A matrix stored transposed (cols x rows, row-major) is the matrix
 * in column-major order with leading dimension `rows`, as Fortran's dgemv expects.
 */
typedef void (*dgemv_t)(char *trans, int *m, int *n, double *alpha, double *a, int *lda,
                        double *x, int *incx, double *beta, double *y, int *incy);
static dgemv_t blas_dgemv = NULL;

static int load_blas(void)
{
    if (blas_dgemv != NULL) {
        return 0;
    }
    PyObject *module = PyImport_ImportModule("scipy.linalg.cython_blas");
    if (module == NULL) {
        return -1;
    }
    PyObject *capi = PyObject_GetAttrString(module, "__pyx_capi__");
    Py_DECREF(module);
    if (capi == NULL) {
        return -1;
    }
    PyObject *capsule = PyMapping_GetItemString(capi, "dgemv");
    Py_DECREF(capi);
    if (capsule == NULL) {
        return -1;
    }
    const char *name = PyCapsule_GetName(capsule);
    void *pointer = name == NULL && PyErr_Occurred() ? NULL : PyCapsule_GetPointer(capsule, name);
    Py_DECREF(capsule);
    if (pointer == NULL) {
        return -1;
    }
    blas_dgemv = (dgemv_t)pointer;
    return 0;
}

/* y = A x for A given transposed (cols x rows, row-major), i.e. column-major A. */
static void matvec_t(const double *a_t, Py_ssize_t rows, Py_ssize_t cols, const double *x,
                     double *y)
{
    if (rows == 0) {
        return;
    }
    if (cols == 0) {
        memset(y, 0, sizeof(double) * (size_t)rows);
        return;
    }
    char trans = 'N';
    int m = (int)rows, n = (int)cols, lda = (int)rows, inc = 1;
    double one = 1.0, zero = 0.0;
    blas_dgemv(&trans, &m, &n, &one, (double *)a_t, &lda, (double *)x, &inc, &zero, y, &inc);
}

/*
 * A fixed matrix A times a vector, with A's all-zero columns dropped once at construction
 * (the MPC's maps have many: outputs with zero weight, states a bound does not depend on).
 * Exact for finite x: a dropped column adds 0 * x_j = 0.
 */
typedef struct {
    double *a_t;       /* kept columns of A, transposed: n_kept x rows */
    Py_ssize_t *kept;  /* A's column of each kept column */
    double *gathered;  /* x at the kept columns, scratch */
    Py_ssize_t rows, cols, n_kept;
} Product;

static void product_free(Product *prod)
{
    PyMem_Free(prod->a_t);
    PyMem_Free(prod->kept);
    PyMem_Free(prod->gathered);
    prod->a_t = prod->gathered = NULL;
    prod->kept = NULL;
}

/* Build from a rows x cols row-major buffer; -1 with MemoryError set on failure. */
static int product_init(Product *prod, const Py_buffer *m)
{
    const Py_ssize_t rows = m->shape[0], cols = m->shape[1];
    const double *src = m->buf;
    product_free(prod);
    if (rows > INT_MAX || cols > INT_MAX) {
        PyErr_SetString(PyExc_ValueError, "matrix too large for BLAS (int dimensions)");
        return -1;
    }
    prod->rows = rows;
    prod->cols = cols;
    prod->kept = PyMem_Malloc(sizeof(Py_ssize_t) * (size_t)(cols > 0 ? cols : 1));
    prod->a_t = alloc_doubles(rows * cols);
    prod->gathered = alloc_doubles(cols);
    if (prod->kept == NULL || prod->a_t == NULL || prod->gathered == NULL) {
        product_free(prod);
        if (!PyErr_Occurred()) {
            PyErr_NoMemory();
        }
        return -1;
    }
    Py_ssize_t n_kept = 0;
    for (Py_ssize_t j = 0; j < cols; j++) {
        int nonzero = 0;
        for (Py_ssize_t i = 0; i < rows && !nonzero; i++) {
            nonzero = src[i * cols + j] != 0.0;
        }
        if (nonzero) {
            for (Py_ssize_t i = 0; i < rows; i++) {
                prod->a_t[n_kept * rows + i] = src[i * cols + j];
            }
            prod->kept[n_kept++] = j;
        }
    }
    prod->n_kept = n_kept;
    return 0;
}

/* y = A x (y has `rows` elements, x has `cols`). */
static void product_apply(const Product *prod, const double *x, double *y)
{
    for (Py_ssize_t j = 0; j < prod->n_kept; j++) {
        prod->gathered[j] = x[prod->kept[j]];
    }
    matvec_t(prod->a_t, prod->rows, prod->n_kept, prod->gathered, y);
}

/* 1 when every element is finite: no element has the all-ones exponent of inf and NaN. */
static int all_finite(const double *x, Py_ssize_t count)
{
    const uint64_t exponent = 0x7ff0000000000000ULL;
    uint64_t bad = 0;
    for (Py_ssize_t i = 0; i < count; i++) {
        uint64_t bits;
        memcpy(&bits, &x[i], sizeof bits);
        bad |= (uint64_t)((bits & exponent) == exponent);
    }
    return bad == 0;
}

/* ---------------------------------- Tick ------------------------------------------- */

typedef struct {
    PyObject_HEAD
    Product k;                /* nu x (n + q + N q) */
    Product bound_map;        /* nb x (p + n + q) */
    double *lower0;           /* nb */
    double *upper0;           /* nb */
    double *shift;            /* nb, scratch */
    double *u_min, *u_max;    /* p */
    Py_ssize_t *output_state; /* q state indices */
    Py_buffer v, x_prev, f, lower, upper; /* the caller's arrays (obj == NULL: not held) */
    Py_ssize_t n, p, q, horizon, nu, nb;
    Py_ssize_t yaw_state, yaw_output;
    int ready;
} Tick;

static void Tick_release(Tick *self)
{
    /* PyBuffer_Release is a no-op on a view that holds nothing (obj == NULL). */
    PyBuffer_Release(&self->v);
    PyBuffer_Release(&self->x_prev);
    PyBuffer_Release(&self->f);
    PyBuffer_Release(&self->lower);
    PyBuffer_Release(&self->upper);
    product_free(&self->k);
    product_free(&self->bound_map);
    PyMem_Free(self->lower0);
    PyMem_Free(self->upper0);
    PyMem_Free(self->shift);
    PyMem_Free(self->u_min);
    PyMem_Free(self->u_max);
    PyMem_Free(self->output_state);
    self->lower0 = self->upper0 = self->shift = NULL;
    self->u_min = self->u_max = NULL;
    self->output_state = NULL;
    self->ready = 0;
}

static void Tick_dealloc(Tick *self)
{
    Tick_release(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* The q output-state indices, each in [0, n). */
static Py_ssize_t *index_copy(PyObject *obj, Py_ssize_t *count)
{
    PyObject *seq = PySequence_Tuple(obj); /* a tuple: it cannot change while we read it */
    if (seq == NULL) {
        return NULL;
    }
    Py_ssize_t q = PyTuple_GET_SIZE(seq);
    Py_ssize_t *out = PyMem_Malloc(sizeof(Py_ssize_t) * (size_t)(q > 0 ? q : 1));
    if (out == NULL) {
        PyErr_NoMemory();
        Py_DECREF(seq);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < q; i++) {
        out[i] = PyNumber_AsSsize_t(PyTuple_GET_ITEM(seq, i), PyExc_OverflowError);
        if (out[i] == -1 && PyErr_Occurred()) {
            Py_DECREF(seq);
            PyMem_Free(out);
            return NULL;
        }
    }
    Py_DECREF(seq);
    *count = q;
    return out;
}

static int Tick_init(Tick *self, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"k",      "bound_map",  "lower0", "upper0", "output_state",
                             "yaw_state", "yaw_output", "u_min", "u_max",  "v",
                             "x_prev", "f",          "lower",  "upper",  NULL};
    PyObject *k_obj, *map_obj, *lo_obj, *up_obj, *idx_obj, *umin_obj, *umax_obj, *v_obj,
        *xp_obj, *f_obj, *l_obj, *u_obj;
    Py_ssize_t yaw_state, yaw_output;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOOnnOOOOOOO", kwlist, &k_obj, &map_obj,
                                     &lo_obj, &up_obj, &idx_obj, &yaw_state, &yaw_output,
                                     &umin_obj, &umax_obj, &v_obj, &xp_obj, &f_obj, &l_obj,
                                     &u_obj)) {
        return -1;
    }
    /* Converting output_state may run Python code: do it before touching self. */
    Py_ssize_t q = 0;
    Py_ssize_t *output_state = index_copy(idx_obj, &q);
    if (output_state == NULL) {
        return -1;
    }
    Tick_release(self);
    self->output_state = output_state;

    Py_buffer k = {0}, map = {0}, lo = {0}, up = {0}, umin = {0}, umax = {0};
    int rc = -1;
    if (get_f64(k_obj, &k, 0, 2, ANY, ANY, "k") < 0 ||
        get_f64(map_obj, &map, 0, 2, ANY, ANY, "bound_map") < 0 ||
        get_f64(lo_obj, &lo, 0, 1, map.shape[0], ANY, "lower0") < 0 ||
        get_f64(up_obj, &up, 0, 1, map.shape[0], ANY, "upper0") < 0 ||
        get_f64(xp_obj, &self->x_prev, 1, 1, ANY, ANY, "x_prev") < 0) {
        goto done;
    }
    /* Columns: K acts on [Delta x | y | R] (n + q + N q), L on [u(k-1) | Delta x | y]. */
    Py_ssize_t nu = k.shape[0], nb = map.shape[0], n = self->x_prev.shape[0];
    Py_ssize_t p = map.shape[1] - n - q, rest = k.shape[1] - n - q;
    if (q <= 0 || p < 0 || rest <= 0 || rest % q != 0) {
        PyErr_SetString(PyExc_ValueError, "k, bound_map and x_prev have inconsistent sizes");
        goto done;
    }
    if (nu < p) {
        PyErr_SetString(PyExc_ValueError, "k must have at least p rows (commit reads du[:p])");
        goto done;
    }
    for (Py_ssize_t i = 0; i < q; i++) {
        if (self->output_state[i] < 0 || self->output_state[i] >= n) {
            PyErr_SetString(PyExc_ValueError, "output_state index out of range");
            goto done;
        }
    }
    if (yaw_state < 0 || yaw_state >= n || yaw_output < 0 || yaw_output >= q) {
        PyErr_SetString(PyExc_ValueError, "yaw_state or yaw_output out of range");
        goto done;
    }
    if (get_f64(umin_obj, &umin, 0, 1, p, ANY, "u_min") < 0 ||
        get_f64(umax_obj, &umax, 0, 1, p, ANY, "u_max") < 0 ||
        get_f64(v_obj, &self->v, 1, 1, p + k.shape[1], ANY, "v") < 0 ||
        get_f64(f_obj, &self->f, 1, 1, nu, ANY, "f") < 0 ||
        get_f64(l_obj, &self->lower, 1, 1, nb, ANY, "lower") < 0 ||
        get_f64(u_obj, &self->upper, 1, 1, nb, ANY, "upper") < 0) {
        goto done;
    }
    if (product_init(&self->k, &k) < 0 || product_init(&self->bound_map, &map) < 0) {
        goto done;
    }
    self->lower0 = alloc_doubles(nb);
    self->upper0 = alloc_doubles(nb);
    self->shift = alloc_doubles(nb);
    self->u_min = alloc_doubles(p);
    self->u_max = alloc_doubles(p);
    if (!self->lower0 || !self->upper0 || !self->shift || !self->u_min || !self->u_max) {
        goto done;
    }
    memcpy(self->u_min, umin.buf, sizeof(double) * (size_t)p);
    memcpy(self->u_max, umax.buf, sizeof(double) * (size_t)p);
    memcpy(self->lower0, lo.buf, sizeof(double) * (size_t)nb);
    memcpy(self->upper0, up.buf, sizeof(double) * (size_t)nb);
    self->n = n;
    self->p = p;
    self->q = q;
    self->horizon = rest / q;
    self->nu = nu;
    self->nb = nb;
    self->yaw_state = yaw_state;
    self->yaw_output = yaw_output;
    self->ready = 1;
    rc = 0;

done:
    PyBuffer_Release(&umax);
    PyBuffer_Release(&umin);
    PyBuffer_Release(&up);
    PyBuffer_Release(&lo);
    PyBuffer_Release(&map);
    PyBuffer_Release(&k);
    if (rc < 0) {
        Tick_release(self);
    }
    return rc;
}

static PyObject *Tick_prepare(Tick *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2) {
        PyErr_SetString(PyExc_TypeError, "prepare(state, preview) takes 2 arguments");
        return NULL;
    }
    if (!self->ready) {
        PyErr_SetString(PyExc_RuntimeError, "Tick is not initialised");
        return NULL;
    }
    Py_buffer xs, rs;
    const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT;
    if (PyObject_GetBuffer(args[0], &xs, flags) < 0) {
        PyErr_Clear();
        return PyLong_FromLong(BAD_STATE);
    }
    if (!is_f64(&xs, 1, self->n, ANY)) {
        PyBuffer_Release(&xs);
        return PyLong_FromLong(BAD_STATE);
    }
    if (PyObject_GetBuffer(args[1], &rs, flags) < 0) {
        PyErr_Clear();
        PyBuffer_Release(&xs);
        return PyLong_FromLong(BAD_PREVIEW);
    }
    long code = PREPARE_OK;
    const Py_ssize_t n = self->n, p = self->p, q = self->q, nr = self->horizon * q;
    const double *xi = xs.buf, *r = rs.buf;
    if (!is_f64(&rs, 2, self->horizon, q)) {
        code = BAD_PREVIEW;
    }
    else if (!all_finite(xi, n)) {
        code = NOT_FINITE_STATE;
    }
    else if (!all_finite(r, nr)) {
        code = NOT_FINITE_PREVIEW;
    }
    if (code != PREPARE_OK) {
        PyBuffer_Release(&rs);
        PyBuffer_Release(&xs);
        return PyLong_FromLong(code);
    }

    double *v = self->v.buf, *x_prev = self->x_prev.buf;
    double *dx = v + p, *y = dx + n, *ref = y + q;
    for (Py_ssize_t i = 0; i < n; i++) {
        dx[i] = xi[i] - x_prev[i];
    }
    /* psi comes wrapped to +-pi: a heading crossing 180 deg is a small increment, not 2 pi. */
    dx[self->yaw_state] = wrap_pi(dx[self->yaw_state]);
    for (Py_ssize_t i = 0; i < q; i++) {
        y[i] = xi[self->output_state[i]];
    }
    memmove(ref, r, sizeof(double) * (size_t)nr); /* memmove: the caller may alias v */
    /* Track the yaw reference the short way round: shift it by whole turns towards psi. */
    const double offset = xi[self->yaw_state] - r[self->yaw_output];
    const double turns = offset - wrap_pi(offset);
    if (turns != 0.0) {
        for (Py_ssize_t t = 0; t < self->horizon; t++) {
            ref[t * q + self->yaw_output] += turns;
        }
    }
    memmove(x_prev, xi, sizeof(double) * (size_t)n);
    PyBuffer_Release(&rs);
    PyBuffer_Release(&xs);

    product_apply(&self->k, dx, self->f.buf);
    double *lower = self->lower.buf, *upper = self->upper.buf, *shift = self->shift;
    product_apply(&self->bound_map, v, shift);
    for (Py_ssize_t i = 0; i < self->nb; i++) {
        lower[i] = self->lower0[i] - shift[i];
        upper[i] = self->upper0[i] - shift[i];
    }
    return PyLong_FromLong(PREPARE_OK);
}

static PyObject *Tick_commit(Tick *self, PyObject *du_obj)
{
    if (!self->ready) {
        PyErr_SetString(PyExc_RuntimeError, "Tick is not initialised");
        return NULL;
    }
    Py_buffer du;
    if (get_f64(du_obj, &du, 0, 1, self->nu, ANY, "du") < 0) {
        return NULL;
    }
    const double *d = du.buf;
    double *u = self->v.buf;
    for (Py_ssize_t i = 0; i < self->p; i++) {
        u[i] = fmin(fmax(u[i] + d[i], self->u_min[i]), self->u_max[i]);
    }
    PyBuffer_Release(&du);
    Py_RETURN_NONE;
}

static PyObject *Tick_get_horizon(Tick *self, void *closure)
{
    (void)closure;
    return PyLong_FromSsize_t(self->horizon);
}

static PyMethodDef Tick_methods[] = {
    {"prepare", (PyCFunction)(void (*)(void))Tick_prepare, METH_FASTCALL,
     "prepare(state, preview) -> int\n\nWrite Delta x, y, R into v, then f, lower and upper; "
     "commit x(k) as x(k-1).\nReturns PREPARE_OK or a BAD_*/NOT_FINITE_* code (nothing "
     "written then)."},
    {"commit", (PyCFunction)Tick_commit, METH_O,
     "commit(du)\n\nu(k) = clip(u(k-1) + du[:p], u_min, u_max), written over v[:p]."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Tick_getset[] = {
    {"horizon", (getter)Tick_get_horizon, NULL, "prediction horizon N (rows of preview)", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject TickType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "offboard.control._tick.Tick",
    .tp_basicsize = sizeof(Tick),
    .tp_dealloc = (destructor)Tick_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The MPC's per-tick linear term and bounds (see the module docstring).",
    .tp_methods = Tick_methods,
    .tp_getset = Tick_getset,
    .tp_init = (initproc)Tick_init,
    .tp_new = PyType_GenericNew,
};

/* -------------------------------- Residual ----------------------------------------- */

typedef struct {
    PyObject_HEAD
    Product a;   /* m x n */
    double *ax;  /* m, scratch */
    int ready;
} Residual;

static void Residual_dealloc(Residual *self)
{
    product_free(&self->a);
    PyMem_Free(self->ax);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int Residual_init(Residual *self, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"a", NULL};
    PyObject *a_obj;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O", kwlist, &a_obj)) {
        return -1;
    }
    Py_buffer a;
    if (get_f64(a_obj, &a, 0, 2, ANY, ANY, "a") < 0) {
        return -1;
    }
    self->ready = 0;
    PyMem_Free(self->ax);
    self->ax = alloc_doubles(a.shape[0]);
    int rc = self->ax == NULL ? -1 : product_init(&self->a, &a);
    PyBuffer_Release(&a);
    self->ready = rc == 0;
    return rc;
}

static PyObject *Residual_max_violation(Residual *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_SetString(PyExc_TypeError, "max_violation(x, lower, upper) takes 3 arguments");
        return NULL;
    }
    if (!self->ready) {
        PyErr_SetString(PyExc_RuntimeError, "Residual is not initialised");
        return NULL;
    }
    PyObject *x_obj = args[0], *l_obj = args[1], *u_obj = args[2];
    Py_buffer xb = {0}, lb = {0}, ub = {0};
    PyObject *result = NULL;
    if (get_f64(x_obj, &xb, 0, 1, self->a.cols, ANY, "x") < 0 ||
        get_f64(l_obj, &lb, 0, 1, self->a.rows, ANY, "lower") < 0 ||
        get_f64(u_obj, &ub, 0, 1, self->a.rows, ANY, "upper") < 0) {
        goto done;
    }
    const double *x = xb.buf, *lower = lb.buf, *upper = ub.buf;
    if (!all_finite(x, self->a.cols)) {
        result = PyFloat_FromDouble(INFINITY);
        goto done;
    }
    product_apply(&self->a, x, self->ax);
    double worst = 0.0;
    for (Py_ssize_t i = 0; i < self->a.rows; i++) {
        double below = lower[i] - self->ax[i], above = self->ax[i] - upper[i];
        if (isnan(below) || isnan(above)) {
            worst = NAN; /* a NaN bound: nothing can be said to satisfy it */
            break;
        }
        worst = fmax(worst, fmax(below, above));
    }
    result = PyFloat_FromDouble(worst);

done:
    PyBuffer_Release(&ub);
    PyBuffer_Release(&lb);
    PyBuffer_Release(&xb);
    return result;
}

static PyObject *Residual_get_rows(Residual *self, void *closure)
{
    (void)closure;
    return PyLong_FromSsize_t(self->a.rows);
}

static PyObject *Residual_get_columns(Residual *self, void *closure)
{
    (void)closure;
    return PyLong_FromSsize_t(self->a.cols);
}

static PyGetSetDef Residual_getset[] = {
    {"rows", (getter)Residual_get_rows, NULL, "constraint rows m of A", NULL},
    {"columns", (getter)Residual_get_columns, NULL, "variables n (columns of A)", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyMethodDef Residual_methods[] = {
    {"max_violation", (PyCFunction)(void (*)(void))Residual_max_violation, METH_FASTCALL,
     "max_violation(x, lower, upper) -> float\n\nThe largest amount by which a x leaves "
     "[lower, upper]: 0 inside, inf for a non-finite x, NaN for a NaN bound."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject ResidualType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "offboard.control._tick.Residual",
    .tp_basicsize = sizeof(Residual),
    .tp_dealloc = (destructor)Residual_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Residual(a): the primal residual of solutions of one constraint matrix a.",
    .tp_methods = Residual_methods,
    .tp_getset = Residual_getset,
    .tp_init = (initproc)Residual_init,
    .tp_new = PyType_GenericNew,
};

/* ------------------------------ increment observer --------------------------------- */

static PyObject *module_observe(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError,
                        "observe(out, state, x_prev, observer_in, observer_t, gain) takes 6 "
                        "arguments");
        return NULL;
    }
    const double g = PyFloat_AsDouble(args[5]);
    if (g == -1.0 && PyErr_Occurred()) {
        return NULL;
    }
    Py_buffer ob = {0}, sb = {0}, xb = {0}, ib = {0}, tb = {0};
    PyObject *result = NULL;
    if (get_f64(args[0], &ob, 1, 1, ANY, ANY, "out") < 0 || get_f64(args[1], &sb, 0, 1, ANY, ANY, "state") < 0 ||
        get_f64(args[2], &xb, 0, 1, ANY, ANY, "x_prev") < 0 ||
        get_f64(args[3], &ib, 0, 1, ANY, ANY, "observer_in") < 0 ||
        get_f64(args[4], &tb, 0, 2, ANY, ANY, "observer_t") < 0) {
        goto done;
    }
    const Py_ssize_t n = sb.shape[0], m = tb.shape[0], t = tb.shape[1];
    if (ob.shape[0] != n || ib.shape[0] != m || t > n || t > xb.shape[0]) {
        PyErr_SetString(PyExc_ValueError,
                        "observe: out and state must have one size n, observer_in the rows m "
                        "of observer_t (m x t), and t <= n, t <= len(x_prev)");
        goto done;
    }
    double *out = ob.buf;
    const double *state = sb.buf, *x_prev = xb.buf, *in = ib.buf, *tt = tb.buf;
    const double h = 1.0 - g; /* as Python computes 1.0 - g */
    /* Everything reads one element before writing it: out may be state itself. */
    memmove(out, state, sizeof(double) * (size_t)n);
    for (Py_ssize_t i = 0; i < t; i++) {
        double sum = 0.0; /* (observer_in @ observer_t)[i], summed in index order */
        for (Py_ssize_t j = 0; j < m; j++) {
            sum += in[j] * tt[j * t + i];
        }
        double value = out[i] * g;
        value += sum;
        value += x_prev[i] * h;
        out[i] = value;
    }
    Py_INCREF(args[0]);
    result = args[0];

done:
    PyBuffer_Release(&tb);
    PyBuffer_Release(&ib);
    PyBuffer_Release(&xb);
    PyBuffer_Release(&sb);
    PyBuffer_Release(&ob);
    return result;
}

static PyObject *module_record(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (nargs != 4) {
        PyErr_SetString(PyExc_TypeError, "record(observer_in, dx, u, u_prev) takes 4 arguments");
        return NULL;
    }
    Py_buffer ib = {0}, db = {0}, ub = {0}, pb = {0};
    PyObject *result = NULL;
    if (get_f64(args[0], &ib, 1, 1, ANY, ANY, "observer_in") < 0 ||
        get_f64(args[1], &db, 0, 1, ANY, ANY, "dx") < 0 || get_f64(args[2], &ub, 0, 1, ANY, ANY, "u") < 0 ||
        get_f64(args[3], &pb, 0, 1, ANY, ANY, "u_prev") < 0) {
        goto done;
    }
    const Py_ssize_t p = ub.shape[0], n = ib.shape[0] - p;
    if (n < 0 || db.shape[0] < n || pb.shape[0] != p) {
        PyErr_SetString(PyExc_ValueError,
                        "record: observer_in must be n + p long, dx at least n, u and u_prev p");
        goto done;
    }
    double *in = ib.buf;
    const double *dx = db.buf, *u = ub.buf, *u_prev = pb.buf;
    memmove(in, dx, sizeof(double) * (size_t)n);
    for (Py_ssize_t i = 0; i < p; i++) {
        in[n + i] = u[i] - u_prev[i];
    }
    Py_INCREF(Py_None);
    result = Py_None;

done:
    PyBuffer_Release(&pb);
    PyBuffer_Release(&ub);
    PyBuffer_Release(&db);
    PyBuffer_Release(&ib);
    return result;
}

/* --------------------------------- module ------------------------------------------ */

static PyObject *module_wrap_pi(PyObject *module, PyObject *arg)
{
    (void)module;
    double angle = PyFloat_AsDouble(arg);
    if (angle == -1.0 && PyErr_Occurred()) {
        return NULL;
    }
    return PyFloat_FromDouble(wrap_pi(angle));
}

static PyMethodDef module_methods[] = {
    {"wrap_pi", module_wrap_pi, METH_O,
     "wrap_pi(angle) -> float: the angle wrapped to [-pi, pi), as Tick wraps yaw."},
    {"observe", (PyCFunction)(void (*)(void))module_observe, METH_FASTCALL,
     "observe(out, state, x_prev, observer_in, observer_t, gain) -> out\n\nout = state, "
     "then out[:t] = g state[:t] + observer_in @ observer_t + (1 - g) x_prev[:t]."},
    {"record", (PyCFunction)(void (*)(void))module_record, METH_FASTCALL,
     "record(observer_in, dx, u, u_prev)\n\nobserver_in = [dx[:n], u - u_prev] (n = "
     "len(observer_in) - len(u))."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef tick_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "offboard.control._tick",
    .m_doc = "The MPC's per-tick arithmetic, compiled (see _tick.c).",
    .m_size = -1,
    .m_methods = module_methods,
};

PyMODINIT_FUNC PyInit__tick(void)
{
    if (load_blas() < 0 || PyType_Ready(&TickType) < 0 || PyType_Ready(&ResidualType) < 0) {
        return NULL;
    }
    PyObject *module = PyModule_Create(&tick_module);
    if (module == NULL) {
        return NULL;
    }
    if (PyModule_AddIntConstant(module, "PREPARE_OK", PREPARE_OK) < 0 ||
        PyModule_AddIntConstant(module, "BAD_STATE", BAD_STATE) < 0 ||
        PyModule_AddIntConstant(module, "BAD_PREVIEW", BAD_PREVIEW) < 0 ||
        PyModule_AddIntConstant(module, "NOT_FINITE_STATE", NOT_FINITE_STATE) < 0 ||
        PyModule_AddIntConstant(module, "NOT_FINITE_PREVIEW", NOT_FINITE_PREVIEW) < 0) {
        Py_DECREF(module);
        return NULL;
    }
    Py_INCREF(&TickType);
    if (PyModule_AddObject(module, "Tick", (PyObject *)&TickType) < 0) {
        Py_DECREF(&TickType);
        Py_DECREF(module);
        return NULL;
    }
    Py_INCREF(&ResidualType);
    if (PyModule_AddObject(module, "Residual", (PyObject *)&ResidualType) < 0) {
        Py_DECREF(&ResidualType);
        Py_DECREF(module);
        return NULL;
    }
    return module;
}
