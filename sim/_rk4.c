/*
 * sim._rk4 -- one RK4 substep of the plant, compiled: the batched plant's
 * (sim/campaign/batch_plant.py) and, as a batch of one, the scalar plant's (sim/plant.py).
 *
 * Through numpy a substep is about 150 array operations over the batch: at a campaign's
 * 500 flights each costs its call overhead plus a pass over memory, together about half of
 * a campaign's time. Here the four stages of every flight run in registers, flight by
 * flight. The arithmetic is batch_plant.batch_dynamics's and BatchPlant._substep's term by
 * term, in the same order (built with -ffp-contract=off: no fused multiply-add), with the C
 * library's sin and cos (math.sin / math.cos, as sim.plant's scalar model uses), so a
 * flight's result does not depend on the batch it is in, nor on its place in it. The scalar
 * plant's numpy RK4 (offboard.core.model.dynamics) gives the same bits
 * (tests/test_plant.py); the emulator's plant runs here, 40x faster than through numpy.
 *
 * substep(x0, w0, command, lag, tau, params, dt, accel, alpha, x_out, w_out) -> None
 *   x0      (12, B)  states, state-major (one row per state component), model frame, SI
 *   w0      (4, B)   rotor speeds at the substep's start, rad/s
 *   command (4, B)   the commands in force, rad/s
 *   lag     (B,)     nonzero where the flight has a motor lag (None: no flight has one)
 *   tau     (B,)     motor time constants, s (any nonzero value where lag is zero)
 *   params  (10, B)  thrust coefficient b, mass, gravity, ixx, iyy, izz, arm * b, drag
 *                    coefficient, iyy - izz, izz - ixx (SI)
 *   dt      float    substep, s
 *   accel   (3, B)   disturbance acceleration on xd, yd, zd, m/s^2 (None: none)
 *   alpha   (3, B)   disturbance angular acceleration on phid, thetad, psid, rad/s^2
 *                    (None: none; given together with accel)
 *   x_out   (12, B)  written: the states after the substep
 *   w_out   (4, B)   written: the rotor speeds after the substep
 *
 * substeps(x0, w0, targets, lag, tau, params, dt, x_out, w_out) -> None
 *   S substeps of flights without disturbances or ground contact, one after the other, as
 *   S calls of substep would make them: substep k flies targets[k] (S, 4, B), rad/s, as its
 *   command; a flight without a lag starts each substep with its rotors at that command, one
 *   with a lag from where the previous substep left them (w0 for the first).
 *
 * Every array is C-contiguous float64. Nothing is allocated, nothing touches a clock.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define N_X 12
#define N_W 4
#define N_P 10

enum { X, XD, Y, YD, Z, ZD, PHI, PHID, THETA, THETAD, PSI, PSID };
enum { P_B, P_MASS, P_G, P_IXX, P_IYY, P_IZZ, P_LB, P_D, P_IYY_IZZ, P_IZZ_IXX };

typedef struct {
    double b, mass, g, ixx, iyy, izz, lb, d, iyy_izz, izz_ixx;
} Params;

/* The derivative of one flight: batch_dynamics (+ the disturbance) and the rotor lag. */
static void derivative(const double *x, const double *w, const double *command, int lag,
                       double tau, const Params *p, const double *accel, const double *alpha,
                       double *dx, double *dw)
{
    const double w2_0 = w[0] * w[0], w2_1 = w[1] * w[1], w2_2 = w[2] * w[2],
                 w2_3 = w[3] * w[3];
    const double a = p->b * (w2_0 + w2_1 + w2_2 + w2_3) / p->mass;
    const double cphi = cos(x[PHI]), cth = cos(x[THETA]), cpsi = cos(x[PSI]);
    const double sphi = sin(x[PHI]), sth = sin(x[THETA]), spsi = sin(x[PSI]);
    const double cphi_sth = cphi * sth;
    dx[X] = x[XD];
    dx[Y] = x[YD];
    dx[Z] = x[ZD];
    dx[PHI] = x[PHID];
    dx[THETA] = x[THETAD];
    dx[PSI] = x[PSID];
    dx[XD] = (cphi_sth * cpsi + sphi * spsi) * a;
    dx[YD] = (cphi_sth * spsi - sphi * cpsi) * a;
    dx[ZD] = cphi * cth * a - p->g;
    dx[PHID] = (x[THETAD] * x[PSID] * p->iyy_izz + p->lb * (w2_3 - w2_1)) / p->ixx;
    dx[THETAD] = (x[PHID] * x[PSID] * p->izz_ixx + p->lb * (w2_2 - w2_0)) / p->iyy;
    dx[PSID] = p->d * (w2_0 - w2_1 + w2_2 - w2_3) / p->izz;
    if (accel != NULL) {
        dx[XD] += accel[0];
        dx[YD] += accel[1];
        dx[ZD] += accel[2];
        dx[PHID] += alpha[0];
        dx[THETAD] += alpha[1];
        dx[PSID] += alpha[2];
    }
    for (int i = 0; i < N_W; i++) {
        dw[i] = lag ? (command[i] - w[i]) / tau : 0.0;
    }
}

static Params load_params(const double *ps, Py_ssize_t n, Py_ssize_t j)
{
    const Params p = {
        ps[P_B * n + j],   ps[P_MASS * n + j], ps[P_G * n + j],  ps[P_IXX * n + j],
        ps[P_IYY * n + j], ps[P_IZZ * n + j],  ps[P_LB * n + j], ps[P_D * n + j],
        ps[P_IYY_IZZ * n + j], ps[P_IZZ_IXX * n + j],
    };
    return p;
}

/* One RK4 substep of one flight, in place: x (12) and w (4) from the substep's start to its
 * end, the command c in force (BatchPlant._substep's arithmetic, in its order). */
static void rk4(double *x, double *w, const double *c, int lag, double tau, const Params *p,
                const double *accel, const double *alpha, double dt)
{
    double xs[N_X], ws[N_W];
    double k1x[N_X], k2x[N_X], k3x[N_X], k4x[N_X], k1w[N_W], k2w[N_W], k3w[N_W], k4w[N_W];
    const double half = 0.5 * dt, sixth = dt / 6.0;
    derivative(x, w, c, lag, tau, p, accel, alpha, k1x, k1w);
    for (int i = 0; i < N_X; i++) {
        xs[i] = x[i] + half * k1x[i];
    }
    for (int i = 0; i < N_W; i++) {
        ws[i] = w[i] + half * k1w[i];
    }
    derivative(xs, ws, c, lag, tau, p, accel, alpha, k2x, k2w);
    for (int i = 0; i < N_X; i++) {
        xs[i] = x[i] + half * k2x[i];
    }
    for (int i = 0; i < N_W; i++) {
        ws[i] = w[i] + half * k2w[i];
    }
    derivative(xs, ws, c, lag, tau, p, accel, alpha, k3x, k3w);
    for (int i = 0; i < N_X; i++) {
        xs[i] = x[i] + dt * k3x[i];
    }
    for (int i = 0; i < N_W; i++) {
        ws[i] = w[i] + dt * k3w[i];
    }
    derivative(xs, ws, c, lag, tau, p, accel, alpha, k4x, k4w);
    for (int i = 0; i < N_X; i++) {
        x[i] = x[i] + sixth * (k1x[i] + 2.0 * k2x[i] + 2.0 * k3x[i] + k4x[i]);
    }
    for (int i = 0; i < N_W; i++) {
        w[i] = w[i] + sixth * (k1w[i] + 2.0 * k2w[i] + 2.0 * k3w[i] + k4w[i]);
    }
}

/* Acquire a C-contiguous float64 buffer of shape (rows, cols) (rows 0: 1-D of cols). */
static int get_f64(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t rows,
                   Py_ssize_t cols, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        return -1;
    }
    int ndim = rows == 0 ? 1 : 2;
    int ok = view->itemsize == 8 && view->format != NULL && strcmp(view->format, "d") == 0 &&
             view->ndim == ndim &&
             (ndim == 1 ? view->shape[0] == cols
                        : view->shape[0] == rows && view->shape[1] == cols);
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous float64 array of shape "
                     "(%zd, %zd) (0: one-dimensional)", name, rows, cols);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

enum { A_X0, A_W0, A_CMD, A_LAG, A_TAU, A_PARAMS, A_DT, A_ACCEL, A_ALPHA, A_XOUT, A_WOUT, N_ARGS };

static PyObject *module_substep(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (nargs != N_ARGS) {
        PyErr_SetString(PyExc_TypeError, "substep() takes 11 arguments");
        return NULL;
    }
    const double dt = PyFloat_AsDouble(args[A_DT]);
    if (dt == -1.0 && PyErr_Occurred()) {
        return NULL;
    }
    Py_buffer x0 = {0}, w0 = {0}, cmd = {0}, lag = {0}, tau = {0}, par = {0}, acc = {0},
              alp = {0}, xo = {0}, wo = {0};
    PyObject *result = NULL;
    const int has_lag = args[A_LAG] != Py_None, has_dist = args[A_ACCEL] != Py_None;
    if (PyObject_GetBuffer(args[A_X0], &x0, PyBUF_ND) < 0) {
        return NULL;
    }
    const Py_ssize_t n = x0.ndim == 2 ? x0.shape[1] : -1;
    PyBuffer_Release(&x0);
    if (n < 0) {
        PyErr_SetString(PyExc_ValueError, "x0: expected a (12, B) array");
        return NULL;
    }
    if (get_f64(args[A_X0], &x0, 0, N_X, n, "x0") < 0 ||
        get_f64(args[A_W0], &w0, 0, N_W, n, "w0") < 0 ||
        get_f64(args[A_CMD], &cmd, 0, N_W, n, "command") < 0 ||
        (has_lag && get_f64(args[A_LAG], &lag, 0, 0, n, "lag") < 0) ||
        get_f64(args[A_TAU], &tau, 0, 0, n, "tau") < 0 ||
        get_f64(args[A_PARAMS], &par, 0, N_P, n, "params") < 0 ||
        (has_dist && get_f64(args[A_ACCEL], &acc, 0, 3, n, "accel") < 0) ||
        (has_dist && get_f64(args[A_ALPHA], &alp, 0, 3, n, "alpha") < 0) ||
        get_f64(args[A_XOUT], &xo, 1, N_X, n, "x_out") < 0 ||
        get_f64(args[A_WOUT], &wo, 1, N_W, n, "w_out") < 0) {
        goto done;
    }
    const double *xs = x0.buf, *ws = w0.buf, *cs = cmd.buf, *lags = lag.buf, *taus = tau.buf,
                 *ps = par.buf, *accs = acc.buf, *alps = alp.buf;
    double *xout = xo.buf, *wout = wo.buf;
    for (Py_ssize_t j = 0; j < n; j++) {
        double x[N_X], w[N_W], c[N_W], a[3], al[3];
        const Params p = load_params(ps, n, j);
        const int lag_j = has_lag && lags[j] != 0.0;
        for (int i = 0; i < N_X; i++) {
            x[i] = xs[i * n + j];
        }
        for (int i = 0; i < N_W; i++) {
            w[i] = ws[i * n + j];
            c[i] = cs[i * n + j];
        }
        const double *a_p = NULL, *al_p = NULL;
        if (has_dist) {
            for (int i = 0; i < 3; i++) {
                a[i] = accs[i * n + j];
                al[i] = alps[i * n + j];
            }
            a_p = a;
            al_p = al;
        }
        rk4(x, w, c, lag_j, taus[j], &p, a_p, al_p, dt);
        for (int i = 0; i < N_X; i++) {
            xout[i * n + j] = x[i];
        }
        for (int i = 0; i < N_W; i++) {
            wout[i * n + j] = w[i];
        }
    }
    Py_INCREF(Py_None);
    result = Py_None;

done:
    PyBuffer_Release(&wo);
    PyBuffer_Release(&xo);
    PyBuffer_Release(&alp);
    PyBuffer_Release(&acc);
    PyBuffer_Release(&par);
    PyBuffer_Release(&tau);
    PyBuffer_Release(&lag);
    PyBuffer_Release(&cmd);
    PyBuffer_Release(&w0);
    PyBuffer_Release(&x0);
    return result;
}

enum { S_X0, S_W0, S_TARGETS, S_LAG, S_TAU, S_PARAMS, S_DT, S_XOUT, S_WOUT, S_ARGS };

static PyObject *module_substeps(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    (void)module;
    if (nargs != S_ARGS) {
        PyErr_SetString(PyExc_TypeError, "substeps() takes 9 arguments");
        return NULL;
    }
    const double dt = PyFloat_AsDouble(args[S_DT]);
    if (dt == -1.0 && PyErr_Occurred()) {
        return NULL;
    }
    Py_buffer x0 = {0}, w0 = {0}, tg = {0}, lag = {0}, tau = {0}, par = {0}, xo = {0}, wo = {0};
    PyObject *result = NULL;
    const int has_lag = args[S_LAG] != Py_None;
    if (PyObject_GetBuffer(args[S_TARGETS], &tg, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        return NULL;
    }
    if (!(tg.itemsize == 8 && tg.format != NULL && strcmp(tg.format, "d") == 0 &&
          tg.ndim == 3 && tg.shape[1] == N_W)) {
        PyErr_SetString(PyExc_ValueError, "targets: expected a C-contiguous float64 (S, 4, B)");
        PyBuffer_Release(&tg);
        return NULL;
    }
    const Py_ssize_t steps = tg.shape[0], n = tg.shape[2];
    if (get_f64(args[S_X0], &x0, 0, N_X, n, "x0") < 0 ||
        get_f64(args[S_W0], &w0, 0, N_W, n, "w0") < 0 ||
        (has_lag && get_f64(args[S_LAG], &lag, 0, 0, n, "lag") < 0) ||
        get_f64(args[S_TAU], &tau, 0, 0, n, "tau") < 0 ||
        get_f64(args[S_PARAMS], &par, 0, N_P, n, "params") < 0 ||
        get_f64(args[S_XOUT], &xo, 1, N_X, n, "x_out") < 0 ||
        get_f64(args[S_WOUT], &wo, 1, N_W, n, "w_out") < 0) {
        goto done;
    }
    const double *xs = x0.buf, *ws = w0.buf, *ts = tg.buf, *lags = lag.buf, *taus = tau.buf,
                 *ps = par.buf;
    double *xout = xo.buf, *wout = wo.buf;
    for (Py_ssize_t j = 0; j < n; j++) {
        double x[N_X], w[N_W], c[N_W];
        const Params p = load_params(ps, n, j);
        const int lag_j = has_lag && lags[j] != 0.0;
        for (int i = 0; i < N_X; i++) {
            x[i] = xs[i * n + j];
        }
        for (int i = 0; i < N_W; i++) {
            w[i] = ws[i * n + j];
        }
        for (Py_ssize_t k = 0; k < steps; k++) {
            for (int i = 0; i < N_W; i++) {
                c[i] = ts[(k * N_W + i) * n + j];
                if (!lag_j) {
                    w[i] = c[i]; /* without a lag the rotors start each substep at the command */
                }
            }
            rk4(x, w, c, lag_j, taus[j], &p, NULL, NULL, dt);
        }
        for (int i = 0; i < N_X; i++) {
            xout[i * n + j] = x[i];
        }
        for (int i = 0; i < N_W; i++) {
            wout[i * n + j] = w[i];
        }
    }
    Py_INCREF(Py_None);
    result = Py_None;

done:
    PyBuffer_Release(&wo);
    PyBuffer_Release(&xo);
    PyBuffer_Release(&par);
    PyBuffer_Release(&tau);
    PyBuffer_Release(&lag);
    PyBuffer_Release(&tg);
    PyBuffer_Release(&w0);
    PyBuffer_Release(&x0);
    return result;
}

static PyMethodDef module_methods[] = {
    {"substep", (PyCFunction)(void (*)(void))module_substep, METH_FASTCALL,
     "substep(x0, w0, command, lag, tau, params, dt, accel, alpha, x_out, w_out) -> None\n\n"
     "One RK4 substep of every flight of a batch (see _rk4.c)."},
    {"substeps", (PyCFunction)(void (*)(void))module_substeps, METH_FASTCALL,
     "substeps(x0, w0, targets, lag, tau, params, dt, x_out, w_out) -> None\n\n"
     "S undisturbed RK4 substeps of every flight of a batch (see _rk4.c)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef rk4_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "sim._rk4",
    .m_doc = "One RK4 substep of the batched plant, compiled (see _rk4.c).",
    .m_size = -1,
    .m_methods = module_methods,
};

PyMODINIT_FUNC PyInit__rk4(void)
{
    return PyModule_Create(&rk4_module);
}
