/*
 * DC motor, FMI 2.0 co-simulation and model exchange (one source, both interfaces).
 *
 * States: angle (rad), velocity (rad/s) and, with use_inductance = true, the
 * armature current (A). Input: the armature voltage u (V), held constant over
 * each communication step (zero-order hold). Equations (models/README.md):
 *
 *   d angle / dt    = velocity
 *   d velocity / dt = (K i - b velocity) / J
 *   d i / dt        = (u - R i - K velocity) / L        (use_inductance = true)
 *   i               = (u - K velocity) / R              (use_inductance = false)
 *
 * Each fmi2DoStep integrates the linear dynamics exactly under the
 * zero-order hold: x(t + h) = Phi x(t) + Gamma u with
 * [[Phi, Gamma], [0, 1]] = expm(h [[A, B], [0, 0]]), the matrix exponential
 * computed by scaling and squaring of a Taylor series (order 18 on a matrix of
 * 1-norm <= 1/2, truncation below 1e-20). Phi and Gamma are cached per step
 * size h. The parameter `fault` makes fmi2DoStep fail (1) or return NaN
 * outputs (2) from the time `fault_time` on; it exists to test error handling.
 *
 * Model exchange: the continuous state vector is always (angle, velocity,
 * current), so its size is fixed as FMI requires; without use_inductance the
 * third component is inert (derivative 0) and the `current` output is the
 * algebraic (u - K velocity) / R. fmi2GetDerivatives evaluates the equations
 * above; there are no event indicators and no time events. The fault
 * injection acts on fmi2GetDerivatives (1: fmi2Error, 2: a NaN derivative of
 * the angle) from fault_time on.
 *
 * The FMI headers are fmpy's copies of the Modelica Association's
 * (2-clause BSD); `lqrl fmu build` compiles this file with them.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_GUID "{7fe25409-b333-4c97-a037-a2dc9f5c516d}"

/* Value references (one numbering for all types, as in modelDescription.xml). */
enum {
    VR_ANGLE = 0, VR_VELOCITY = 1, VR_CURRENT = 2, VR_U = 3,
    VR_J = 4, VR_B = 5, VR_K = 6, VR_R = 7, VR_L = 8, VR_FAULT_TIME = 9,
    N_REAL = 10,
    VR_USE_INDUCTANCE = 10,
    VR_FAULT = 11,
    VR_DER_ANGLE = 12, VR_DER_VELOCITY = 13, VR_DER_CURRENT = 14 /* model exchange */
};

#define NX 3 /* continuous states of the model-exchange interface */

static const char *const REAL_NAMES[N_REAL] = {
    "angle", "velocity", "current", "u", "J", "b", "K", "R", "L", "fault_time"
};

/* ST_STEP: co-simulation step mode; ST_EVENT / ST_CONT: model-exchange event and
 * continuous-time modes. */
typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_EVENT, ST_CONT, ST_TERMINATED,
               ST_ERROR } Mode;

#define NMAX 4 /* augmented matrix size: 3 states + 1 input */

/* Everything an FMU state (fmi2GetFMUstate) has to capture. */
typedef struct {
    fmi2Real r[N_REAL];
    fmi2Boolean use_inductance;
    fmi2Integer fault;
    fmi2Real time;
    Mode mode;
    int cache_valid;
    fmi2Real cache_h;
    double phi[3][3];
    double gam[3];
} Data;

typedef struct {
    Data d;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
    int logging_on;
    fmi2Type type;
} Model;

static void set_defaults(Data *d) {
    memset(d, 0, sizeof(*d));
    d->r[VR_J] = 3.24e-5;
    d->r[VR_B] = 3.0e-6;
    d->r[VR_K] = 53.6e-3;
    d->r[VR_R] = 9.50;
    d->r[VR_L] = 0.84e-3;
    d->use_inductance = fmi2False;
    d->fault = 0;
    d->mode = ST_INSTANTIATED;
}

/* Log a message; OK-level messages only with debug logging on. The message is
 * formatted here and handed over without arguments, with '%' replaced, so an
 * environment that formats it again (or not at all) shows the same text. */
static void log_msg(Model *m, fmi2Status status, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    char *p;
    if (m == NULL || m->logger == NULL || (status == fmi2OK && !m->logging_on)) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof(buf), fmt, ap);
    va_end(ap);
    for (p = buf; *p; ++p) {
        if (*p == '%') *p = ' ';
    }
    m->logger(m->env, m->name, status, status == fmi2OK ? "logAll" : "logStatusError", buf);
}

/* Log an error, put the instance into its error mode and return fmi2Error. */
static fmi2Status fail(Model *m, const char *function, const char *what) {
    log_msg(m, fmi2Error, "%s: %s", function, what);
    m->d.mode = ST_ERROR;
    return fmi2Error;
}

static int nstates(const Data *d) { return d->use_inductance ? 3 : 2; }

/* Continuous-time A (n x n) and B (n x 1) of the active model. */
static void continuous_model(const Data *d, double a[3][3], double b[3]) {
    const double J = d->r[VR_J], bf = d->r[VR_B], K = d->r[VR_K];
    const double R = d->r[VR_R], L = d->r[VR_L];
    memset(a, 0, 9 * sizeof(double));
    memset(b, 0, 3 * sizeof(double));
    a[0][1] = 1.0;
    if (d->use_inductance) {
        a[1][1] = -bf / J;
        a[1][2] = K / J;
        a[2][1] = -K / L;
        a[2][2] = -R / L;
        b[2] = 1.0 / L;
    } else {
        a[1][1] = -(bf / J + K * K / (R * J));
        b[1] = K / (R * J);
    }
}

static void matmul(int n, double x[NMAX][NMAX], double y[NMAX][NMAX], double out[NMAX][NMAX]) {
    double t[NMAX][NMAX];
    int i, j, k;
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            double s = 0.0;
            for (k = 0; k < n; ++k) s += x[i][k] * y[k][j];
            t[i][j] = s;
        }
    }
    memcpy(out, t, sizeof(t));
}

/* Zero-order-hold discretisation over h: expm(h [[A, B], [0, 0]]). */
static void discretise(Data *d, double h) {
    double a[3][3], b[3], m[NMAX][NMAX], e[NMAX][NMAX];
    const int n = nstates(d), dim = n + 1;
    double norm = 0.0;
    int i, j, k, squarings = 0;
    continuous_model(d, a, b);
    memset(m, 0, sizeof(m));
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) m[i][j] = h * a[i][j];
        m[i][n] = h * b[i];
    }
    for (j = 0; j < dim; ++j) {
        double col = 0.0;
        for (i = 0; i < dim; ++i) col += fabs(m[i][j]);
        if (col > norm) norm = col;
    }
    while (norm > 0.5) {
        norm *= 0.5;
        ++squarings;
    }
    for (i = 0; i < dim; ++i) {
        for (j = 0; j < dim; ++j) m[i][j] = ldexp(m[i][j], -squarings);
    }
    /* Horner form of the Taylor series: E = I + M/1 (I + M/2 (I + ... (I + M/18))). */
    memset(e, 0, sizeof(e));
    for (i = 0; i < dim; ++i) e[i][i] = 1.0;
    for (k = 18; k >= 1; --k) {
        matmul(dim, m, e, e);
        for (i = 0; i < dim; ++i) {
            for (j = 0; j < dim; ++j) e[i][j] /= k;
            e[i][i] += 1.0;
        }
    }
    for (k = 0; k < squarings; ++k) matmul(dim, e, e, e);
    memset(d->phi, 0, sizeof(d->phi));
    memset(d->gam, 0, sizeof(d->gam));
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) d->phi[i][j] = e[i][j];
        d->gam[i] = e[i][n];
    }
    d->cache_h = h;
    d->cache_valid = 1;
}

/* Initialised: co-simulation step mode or a model-exchange mode. */
static int running(const Data *d) {
    return d->mode == ST_STEP || d->mode == ST_EVENT || d->mode == ST_CONT;
}

/* Time derivatives of (angle, velocity, current); the last is 0 without inductance. */
static void derivatives(const Data *d, double dx[NX]);

static double current(const Data *d) {
    if (d->use_inductance) return d->r[VR_CURRENT];
    return (d->r[VR_U] - d->r[VR_K] * d->r[VR_VELOCITY]) / d->r[VR_R];
}

/* ---------------------------------------------------------------- common */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    ((Model *)c)->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Model *m;
    size_t len;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL;
    }
    if (instanceName == NULL) instanceName = "dc_motor";
    if ((fmuType != fmi2CoSimulation && fmuType != fmi2ModelExchange) || fmuGUID == NULL ||
        strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError",
                              "fmi2Instantiate: not an instance of this GUID");
        }
        return NULL;
    }
    m = (Model *)functions->allocateMemory(1, sizeof(Model));
    if (m == NULL) return NULL;
    len = strlen(instanceName) + 1;
    m->name = (char *)functions->allocateMemory(len, 1);
    if (m->name == NULL) {
        functions->freeMemory(m);
        return NULL;
    }
    memcpy(m->name, instanceName, len);
    m->logger = functions->logger;
    m->allocate = functions->allocateMemory;
    m->release = functions->freeMemory;
    m->env = functions->componentEnvironment;
    m->logging_on = loggingOn ? 1 : 0;
    m->type = fmuType;
    set_defaults(&m->d);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Model *m = (Model *)c;
    fmi2CallbackFreeMemory release;
    if (m == NULL) return;
    release = m->release;
    release(m->name);
    release(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Model *m = (Model *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (m == NULL) return fmi2Error;
    if (m->d.mode != ST_INSTANTIATED) {
        return fail(m, "fmi2SetupExperiment", "only allowed after instantiation or reset");
    }
    if (!isfinite(startTime)) return fail(m, "fmi2SetupExperiment", "startTime is not finite");
    m->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (m->d.mode != ST_INSTANTIATED) {
        return fail(m, "fmi2EnterInitializationMode", "only allowed after instantiation or reset");
    }
    m->d.mode = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = (Model *)c;
    Data *d;
    char what[256];
    int i;
    if (m == NULL) return fmi2Error;
    d = &m->d;
    if (d->mode != ST_INIT) {
        return fail(m, "fmi2ExitInitializationMode", "not in initialization mode");
    }
    for (i = 0; i < N_REAL; ++i) {
        if (!isfinite(d->r[i])) {
            snprintf(what, sizeof(what), "%s = %g is not finite", REAL_NAMES[i], d->r[i]);
            return fail(m, "fmi2ExitInitializationMode", what);
        }
    }
    for (i = VR_J; i <= VR_L; ++i) {
        if (i == VR_B ? d->r[i] < 0.0 : d->r[i] <= 0.0) {
            snprintf(what, sizeof(what), "expected %s %s 0, got %g", REAL_NAMES[i],
                     i == VR_B ? ">=" : ">", d->r[i]);
            return fail(m, "fmi2ExitInitializationMode", what);
        }
    }
    if (d->fault < 0 || d->fault > 2) {
        snprintf(what, sizeof(what), "expected fault in {0, 1, 2}, got %d", (int)d->fault);
        return fail(m, "fmi2ExitInitializationMode", what);
    }
    d->cache_valid = 0;
    d->mode = m->type == fmi2CoSimulation ? ST_STEP : ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!running(&m->d)) return fail(m, "fmi2Terminate", "not initialised");
    m->d.mode = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    set_defaults(&m->d);
    return fmi2OK;
}

/* ------------------------------------------------------ get and set values */

static int check_vrs(Model *m, const char *function, const fmi2ValueReference vr[], size_t nvr,
                     unsigned lo, unsigned hi) {
    size_t i;
    char what[128];
    if (nvr > 0 && vr == NULL) {
        fail(m, function, "vr is NULL");
        return 0;
    }
    for (i = 0; i < nvr; ++i) {
        if (vr[i] < lo || vr[i] > hi) {
            snprintf(what, sizeof(what), "no variable of this type has value reference %u",
                     (unsigned)vr[i]);
            fail(m, function, what);
            return 0;
        }
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    double dx[NX];
    if (!check_vrs(m, "fmi2GetReal", vr, nvr, 0, VR_DER_CURRENT)) return fmi2Error;
    derivatives(&m->d, dx);
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_USE_INDUCTANCE || vr[i] == VR_FAULT) {
            return fail(m, "fmi2GetReal", "value reference of a non-Real variable");
        }
        if (vr[i] >= VR_DER_ANGLE) {
            value[i] = dx[vr[i] - VR_DER_ANGLE];
        } else {
            value[i] = vr[i] == VR_CURRENT ? current(&m->d) : m->d.r[vr[i]];
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2GetInteger", vr, nvr, VR_FAULT, VR_FAULT)) return fmi2Error;
    for (i = 0; i < nvr; ++i) value[i] = m->d.fault;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2GetBoolean", vr, nvr, VR_USE_INDUCTANCE, VR_USE_INDUCTANCE)) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) value[i] = m->d.use_inductance;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Model *m = (Model *)c;
    (void)vr;
    (void)value;
    if (m == NULL) return fmi2Error;
    if (nvr > 0) return fail(m, "fmi2GetString", "the model has no String variables");
    return fmi2OK;
}

/* Before the end of initialisation every variable may be set (all have an
 * exact start value or are the input); in step mode only the input u. */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Model *m = (Model *)c;
    size_t i;
    char what[128];
    if (m == NULL) return fmi2Error;
    if (m->d.mode == ST_ERROR || m->d.mode == ST_TERMINATED) {
        return fail(m, "fmi2SetReal", "the instance is terminated or in error");
    }
    if (!check_vrs(m, "fmi2SetReal", vr, nvr, 0, N_REAL - 1)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (running(&m->d) && vr[i] != VR_U) {
            snprintf(what, sizeof(what), "%s can only be set before initialisation ends",
                     REAL_NAMES[vr[i]]);
            return fail(m, "fmi2SetReal", what);
        }
        if (vr[i] == VR_U && !isfinite(value[i])) {
            return fail(m, "fmi2SetReal", "the input u is not finite");
        }
        m->d.r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2SetInteger", vr, nvr, VR_FAULT, VR_FAULT)) return fmi2Error;
    if (nvr > 0 && m->d.mode != ST_INSTANTIATED && m->d.mode != ST_INIT) {
        return fail(m, "fmi2SetInteger", "fault can only be set before initialisation ends");
    }
    for (i = 0; i < nvr; ++i) m->d.fault = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2SetBoolean", vr, nvr, VR_USE_INDUCTANCE, VR_USE_INDUCTANCE)) {
        return fmi2Error;
    }
    if (nvr > 0 && m->d.mode != ST_INSTANTIATED && m->d.mode != ST_INIT) {
        return fail(m, "fmi2SetBoolean",
                    "use_inductance can only be set before initialisation ends");
    }
    for (i = 0; i < nvr; ++i) m->d.use_inductance = value[i] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Model *m = (Model *)c;
    (void)vr;
    (void)value;
    if (m == NULL) return fmi2Error;
    if (nvr > 0) return fail(m, "fmi2SetString", "the model has no String variables");
    return fmi2OK;
}

/* ------------------------------------------------------------ FMU states */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Model *m = (Model *)c;
    if (m == NULL || state == NULL) return fmi2Error;
    if (*state == NULL) {
        *state = m->allocate(1, sizeof(Data));
        if (*state == NULL) return fail(m, "fmi2GetFMUstate", "out of memory");
    }
    memcpy(*state, &m->d, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (state == NULL) return fail(m, "fmi2SetFMUstate", "state is NULL");
    memcpy(&m->d, state, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Model *m = (Model *)c;
    if (m == NULL || state == NULL) return fmi2Error;
    if (*state != NULL) m->release(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)state;
    (void)size;
    return fail((Model *)c, "fmi2SerializedFMUstateSize", "serialisation is not supported");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    (void)state;
    (void)bytes;
    (void)size;
    return fail((Model *)c, "fmi2SerializeFMUstate", "serialisation is not supported");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *state) {
    (void)serializedState;
    (void)size;
    (void)state;
    return fail((Model *)c, "fmi2DeSerializeFMUstate", "serialisation is not supported");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Model *)c, "fmi2GetDirectionalDerivative", "not provided");
}

/* ---------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Model *)c, "fmi2SetRealInputDerivatives", "inputs are held constant");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Model *)c, "fmi2GetRealOutputDerivatives", "not provided");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    Model *m = (Model *)c;
    Data *d;
    double x[3], xn[3];
    const double t = currentCommunicationPoint, h = communicationStepSize;
    char what[160];
    int i, j, n;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (m == NULL) return fmi2Error;
    d = &m->d;
    if (d->mode != ST_STEP) return fail(m, "fmi2DoStep", "not in step mode");
    if (!(h > 0.0) || !isfinite(h)) {
        snprintf(what, sizeof(what), "communicationStepSize must be finite and > 0, got %g", h);
        return fail(m, "fmi2DoStep", what);
    }
    if (fabs(t - d->time) > 1e-9 * (1.0 + fabs(d->time))) {
        snprintf(what, sizeof(what), "currentCommunicationPoint %.17g is not the time %.17g", t,
                 d->time);
        return fail(m, "fmi2DoStep", what);
    }
    if (d->fault == 1 && t >= d->r[VR_FAULT_TIME]) {
        snprintf(what, sizeof(what), "injected fault (fault = 1) at t = %.17g >= fault_time", t);
        return fail(m, "fmi2DoStep", what);
    }
    if (!d->cache_valid || d->cache_h != h) discretise(d, h);
    n = nstates(d);
    x[0] = d->r[VR_ANGLE];
    x[1] = d->r[VR_VELOCITY];
    x[2] = d->r[VR_CURRENT];
    for (i = 0; i < n; ++i) {
        double s = d->gam[i] * d->r[VR_U];
        for (j = 0; j < n; ++j) s += d->phi[i][j] * x[j];
        xn[i] = s;
    }
    if (d->fault == 2 && t >= d->r[VR_FAULT_TIME]) xn[0] = NAN;
    d->r[VR_ANGLE] = xn[0];
    d->r[VR_VELOCITY] = xn[1];
    if (n == 3) d->r[VR_CURRENT] = xn[2];
    d->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail((Model *)c, "fmi2CancelStep", "steps are not asynchronous");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Model *m = (Model *)c;
    if (m == NULL || value == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = m->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (c == NULL || value == NULL) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

/* --------------------------------------------------------- model exchange */

static void derivatives(const Data *d, double dx[NX]) {
    const double J = d->r[VR_J], bf = d->r[VR_B], K = d->r[VR_K];
    const double R = d->r[VR_R], L = d->r[VR_L];
    const double w = d->r[VR_VELOCITY], i = current(d);
    dx[0] = w;
    dx[1] = (K * i - bf * w) / J;
    dx[2] = d->use_inductance ? (d->r[VR_U] - R * i - K * w) / L : 0.0;
}

static int model_exchange(Model *m, const char *function) {
    if (m->type != fmi2ModelExchange) {
        fail(m, function, "only for a model-exchange instance");
        return 0;
    }
    return 1;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!model_exchange(m, "fmi2EnterEventMode")) return fmi2Error;
    if (m->d.mode != ST_EVENT && m->d.mode != ST_CONT) {
        return fail(m, "fmi2EnterEventMode", "not initialised");
    }
    m->d.mode = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Model *m = (Model *)c;
    if (m == NULL || info == NULL) return fmi2Error;
    if (!model_exchange(m, "fmi2NewDiscreteStates")) return fmi2Error;
    if (m->d.mode != ST_EVENT) return fail(m, "fmi2NewDiscreteStates", "not in event mode");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!model_exchange(m, "fmi2EnterContinuousTimeMode")) return fmi2Error;
    if (m->d.mode != ST_EVENT) return fail(m, "fmi2EnterContinuousTimeMode", "not in event mode");
    m->d.mode = ST_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Model *m = (Model *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || enterEventMode == NULL || terminateSimulation == NULL) return fmi2Error;
    if (m->d.mode != ST_CONT) {
        return fail(m, "fmi2CompletedIntegratorStep", "not in continuous-time mode");
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!model_exchange(m, "fmi2SetTime")) return fmi2Error;
    if (!isfinite(time)) return fail(m, "fmi2SetTime", "time is not finite");
    m->d.time = time;
    return fmi2OK;
}

static int check_nx(Model *m, const char *function, const void *values, size_t nx) {
    if (!model_exchange(m, function)) return 0;
    if (values == NULL || nx != NX) {
        fail(m, function, "expected an array of 3 values (angle, velocity, current)");
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!check_nx(m, "fmi2SetContinuousStates", x, nx)) return fmi2Error;
    if (m->d.mode != ST_CONT) {
        return fail(m, "fmi2SetContinuousStates", "not in continuous-time mode");
    }
    m->d.r[VR_ANGLE] = x[0];
    m->d.r[VR_VELOCITY] = x[1];
    m->d.r[VR_CURRENT] = x[2];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Model *m = (Model *)c;
    Data *d;
    char what[160];
    if (m == NULL) return fmi2Error;
    if (!check_nx(m, "fmi2GetDerivatives", dx, nx)) return fmi2Error;
    d = &m->d;
    if (!running(d)) return fail(m, "fmi2GetDerivatives", "not initialised");
    if (d->fault == 1 && d->time >= d->r[VR_FAULT_TIME]) {
        snprintf(what, sizeof(what), "injected fault (fault = 1) at t = %.17g >= fault_time",
                 d->time);
        return fail(m, "fmi2GetDerivatives", what);
    }
    derivatives(d, dx);
    if (d->fault == 2 && d->time >= d->r[VR_FAULT_TIME]) dx[0] = NAN;
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    Model *m = (Model *)c;
    (void)z;
    if (m == NULL) return fmi2Error;
    if (nz != 0) return fail(m, "fmi2GetEventIndicators", "the model has no event indicators");
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!check_nx(m, "fmi2GetContinuousStates", x, nx)) return fmi2Error;
    x[0] = m->d.r[VR_ANGLE];
    x[1] = m->d.r[VR_VELOCITY];
    x[2] = m->d.r[VR_CURRENT];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                             size_t nx) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!check_nx(m, "fmi2GetNominalsOfContinuousStates", x_nominal, nx)) return fmi2Error;
    x_nominal[0] = 1.0;
    x_nominal[1] = 1.0;
    x_nominal[2] = 1.0;
    return fmi2OK;
}
