/*
 * A mass on a line against a hard end stop: FMI 2.0 model exchange with a state
 * event (the impact), a time event (a force switched on), step events and
 * termination requests. Written to test importers; the physics is exact, so a
 * reference trajectory needs no integrator (tests/fmus/README.md).
 *
 * States: position x and velocity v of a mass m; input: the force u. The stop
 * is at x = wall, the free side is x > wall. With a = (u + f) / m, where
 * f = f_switch from the time event at t_switch on (if t_switch > 0) and 0
 * before it,
 *
 *   dx/dt = v,  dv/dt = a                              (free flight)
 *   dx/dt = 0,  dv/dt = 0    if x <= wall, v == 0 and a <= 0   (resting on the stop)
 *
 * Impact: the event indicator z = x - wall crosses zero (detection = 0), or,
 * with detection = 1, fmi2CompletedIntegratorStep asks for an event once the
 * mass is at or behind the stop moving into it (the indicator is then the
 * constant 1). In event mode, x <= wall and v < 0 is an impact: x := wall,
 * v := -restitution v, and v := 0 (resting) if that is below v_min. The same
 * rule applies in the event iteration right after initialisation, so an
 * initial state on the stop moving into it bounces at once.
 *
 * Termination: fmi2NewDiscreteStates sets terminateSimulation at the impact
 * number terminate_at (if > 0); fmi2CompletedIntegratorStep sets it from
 * stop_time on (if > 0). Fault injection for tests (fault, from fault_time
 * on): 1 fmi2GetDerivatives, 2 fmi2GetEventIndicators, 3 fmi2NewDiscreteStates
 * return fmi2Error.
 *
 * The FMI headers are fmpy's copies of the Modelica Association's
 * (2-clause BSD); lqrl.plants.fmu_build.build_fmu compiles this file with them.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_GUID "{3c1f0b6e-52a4-4d8e-9f0a-6f2e1d7b9a41}"

/* Value references (one numbering for all types, as in modelDescription.xml). */
enum {
    VR_X = 0, VR_V = 1, VR_U = 2, VR_MASS = 3, VR_WALL = 4, VR_E = 5, VR_VMIN = 6,
    VR_T_SWITCH = 7, VR_F_SWITCH = 8, VR_STOP_TIME = 9, VR_FAULT_TIME = 10,
    N_REAL = 11,
    VR_DER_X = 11, VR_DER_V = 12,
    VR_TERMINATE_AT = 13, VR_DETECTION = 14, VR_FAULT = 15, VR_IMPACTS = 16
};

#define NX 2 /* continuous states */
#define NZ 1 /* event indicators */

static const char *const REAL_NAMES[N_REAL] = {
    "position", "velocity", "force", "mass", "wall", "restitution", "v_min", "t_switch",
    "f_switch", "stop_time", "fault_time"
};

typedef enum { ST_INSTANTIATED, ST_INIT, ST_EVENT, ST_CONT, ST_TERMINATED, ST_ERROR } Mode;

/* Everything an FMU state (fmi2GetFMUstate) has to capture. */
typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer terminate_at, detection, fault, impacts;
    int switched;
    fmi2Real time;
    Mode mode;
} Data;

typedef struct {
    Data d;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
    int logging_on;
} Model;

static void set_defaults(Data *d) {
    memset(d, 0, sizeof(*d));
    d->r[VR_X] = 0.5;
    d->r[VR_MASS] = 1.0;
    d->r[VR_E] = 0.8;
    d->r[VR_VMIN] = 1e-3;
    d->mode = ST_INSTANTIATED;
}

/* Log a message; OK-level messages only with debug logging on ('%' replaced, so an
 * environment that formats the message again shows the same text). */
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

static int running(const Data *d) { return d->mode == ST_EVENT || d->mode == ST_CONT; }

static int faulty(const Data *d, int fault) {
    return d->fault == fault && d->time >= d->r[VR_FAULT_TIME];
}

static double acceleration(const Data *d) {
    return (d->r[VR_U] + (d->switched ? d->r[VR_F_SWITCH] : 0.0)) / d->r[VR_MASS];
}

static int resting(const Data *d) {
    return d->r[VR_X] <= d->r[VR_WALL] && d->r[VR_V] == 0.0 && acceleration(d) <= 0.0;
}

static void derivatives(const Data *d, double dx[NX]) {
    if (resting(d)) {
        dx[0] = 0.0;
        dx[1] = 0.0;
    } else {
        dx[0] = d->r[VR_V];
        dx[1] = acceleration(d);
    }
}

/* At or behind the stop, moving into it. */
static int hitting(const Data *d) { return d->r[VR_X] <= d->r[VR_WALL] && d->r[VR_V] < 0.0; }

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
    if (instanceName == NULL) instanceName = "end_stop";
    if (fmuType != fmi2ModelExchange || fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError",
                              "fmi2Instantiate: model exchange of this GUID only");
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
    if (!(d->r[VR_MASS] > 0.0)) {
        snprintf(what, sizeof(what), "expected mass > 0, got %g", d->r[VR_MASS]);
        return fail(m, "fmi2ExitInitializationMode", what);
    }
    if (!(d->r[VR_E] > 0.0 && d->r[VR_E] <= 1.0)) {
        snprintf(what, sizeof(what), "expected restitution in (0, 1], got %g", d->r[VR_E]);
        return fail(m, "fmi2ExitInitializationMode", what);
    }
    if (!(d->r[VR_VMIN] >= 0.0)) {
        snprintf(what, sizeof(what), "expected v_min >= 0, got %g", d->r[VR_VMIN]);
        return fail(m, "fmi2ExitInitializationMode", what);
    }
    if (d->detection < 0 || d->detection > 1 || d->fault < 0 || d->fault > 3) {
        snprintf(what, sizeof(what), "expected detection in {0, 1} and fault in {0, 1, 2, 3}, "
                 "got %d and %d", (int)d->detection, (int)d->fault);
        return fail(m, "fmi2ExitInitializationMode", what);
    }
    d->impacts = 0;
    d->switched = 0;
    d->mode = ST_EVENT;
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
    double dx[NX];
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2GetReal", vr, nvr, 0, VR_DER_V)) return fmi2Error;
    derivatives(&m->d, dx);
    for (i = 0; i < nvr; ++i) {
        value[i] = vr[i] >= VR_DER_X ? dx[vr[i] - VR_DER_X] : m->d.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2GetInteger", vr, nvr, VR_TERMINATE_AT, VR_IMPACTS)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        switch (vr[i]) {
        case VR_TERMINATE_AT: value[i] = m->d.terminate_at; break;
        case VR_DETECTION: value[i] = m->d.detection; break;
        case VR_FAULT: value[i] = m->d.fault; break;
        default: value[i] = m->d.impacts; break;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Model *m = (Model *)c;
    (void)vr;
    (void)value;
    if (m == NULL) return fmi2Error;
    if (nvr > 0) return fail(m, "fmi2GetBoolean", "the model has no Boolean variables");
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

/* Before the end of initialisation every Real variable may be set (all have an
 * exact start value or are the input); afterwards only the input force. */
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
            return fail(m, "fmi2SetReal", "the input force is not finite");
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
    if (!check_vrs(m, "fmi2SetInteger", vr, nvr, VR_TERMINATE_AT, VR_FAULT)) return fmi2Error;
    if (nvr > 0 && m->d.mode != ST_INSTANTIATED && m->d.mode != ST_INIT) {
        return fail(m, "fmi2SetInteger", "parameters can only be set before initialisation ends");
    }
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_TERMINATE_AT) m->d.terminate_at = value[i];
        else if (vr[i] == VR_DETECTION) m->d.detection = value[i];
        else m->d.fault = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Model *m = (Model *)c;
    (void)vr;
    (void)value;
    if (m == NULL) return fmi2Error;
    if (nvr > 0) return fail(m, "fmi2SetBoolean", "the model has no Boolean variables");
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

/* --------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!running(&m->d)) return fail(m, "fmi2EnterEventMode", "not initialised");
    m->d.mode = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Model *m = (Model *)c;
    Data *d;
    char what[160];
    if (m == NULL || info == NULL) return fmi2Error;
    d = &m->d;
    if (d->mode != ST_EVENT) return fail(m, "fmi2NewDiscreteStates", "not in event mode");
    if (faulty(d, 3)) {
        snprintf(what, sizeof(what), "injected fault (fault = 3) at t = %.17g >= fault_time",
                 d->time);
        return fail(m, "fmi2NewDiscreteStates", what);
    }
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if (!d->switched && d->r[VR_T_SWITCH] > 0.0 && d->time >= d->r[VR_T_SWITCH]) {
        d->switched = 1;
    }
    if (hitting(d)) {
        d->impacts += 1;
        d->r[VR_X] = d->r[VR_WALL];
        d->r[VR_V] = -d->r[VR_E] * d->r[VR_V];
        if (d->r[VR_V] < d->r[VR_VMIN]) d->r[VR_V] = 0.0;
        info->valuesOfContinuousStatesChanged = fmi2True;
        if (d->terminate_at > 0 && d->impacts >= d->terminate_at) {
            log_msg(m, fmi2OK, "fmi2NewDiscreteStates: impact %d at t = %.17g, terminating",
                    (int)d->impacts, d->time);
            info->terminateSimulation = fmi2True;
        }
    }
    info->nextEventTimeDefined = !d->switched && d->r[VR_T_SWITCH] > 0.0 ? fmi2True : fmi2False;
    info->nextEventTime = info->nextEventTimeDefined ? d->r[VR_T_SWITCH] : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (m->d.mode != ST_EVENT) return fail(m, "fmi2EnterContinuousTimeMode", "not in event mode");
    m->d.mode = ST_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Model *m = (Model *)c;
    const Data *d;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || enterEventMode == NULL || terminateSimulation == NULL) return fmi2Error;
    d = &m->d;
    if (d->mode != ST_CONT) {
        return fail(m, "fmi2CompletedIntegratorStep", "not in continuous-time mode");
    }
    *enterEventMode = d->detection == 1 && hitting(d) ? fmi2True : fmi2False;
    *terminateSimulation = d->r[VR_STOP_TIME] > 0.0 && d->time >= d->r[VR_STOP_TIME]
        ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!isfinite(time)) return fail(m, "fmi2SetTime", "time is not finite");
    m->d.time = time;
    return fmi2OK;
}

static int check_n(Model *m, const char *function, const void *values, size_t n,
                   size_t expected) {
    char what[96];
    if (values == NULL || n != expected) {
        snprintf(what, sizeof(what), "expected an array of %u values, got %u",
                 (unsigned)expected, (unsigned)n);
        fail(m, function, what);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!check_n(m, "fmi2SetContinuousStates", x, nx, NX)) return fmi2Error;
    if (m->d.mode != ST_CONT) {
        return fail(m, "fmi2SetContinuousStates", "not in continuous-time mode");
    }
    m->d.r[VR_X] = x[0];
    m->d.r[VR_V] = x[1];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Model *m = (Model *)c;
    Data *d;
    char what[160];
    if (m == NULL) return fmi2Error;
    if (!check_n(m, "fmi2GetDerivatives", dx, nx, NX)) return fmi2Error;
    d = &m->d;
    if (!running(d)) return fail(m, "fmi2GetDerivatives", "not initialised");
    if (faulty(d, 1)) {
        snprintf(what, sizeof(what), "injected fault (fault = 1) at t = %.17g >= fault_time",
                 d->time);
        return fail(m, "fmi2GetDerivatives", what);
    }
    derivatives(d, dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    Model *m = (Model *)c;
    Data *d;
    char what[160];
    if (m == NULL) return fmi2Error;
    if (!check_n(m, "fmi2GetEventIndicators", z, nz, NZ)) return fmi2Error;
    d = &m->d;
    if (!running(d)) return fail(m, "fmi2GetEventIndicators", "not initialised");
    if (faulty(d, 2)) {
        snprintf(what, sizeof(what), "injected fault (fault = 2) at t = %.17g >= fault_time",
                 d->time);
        return fail(m, "fmi2GetEventIndicators", what);
    }
    z[0] = d->detection == 1 ? 1.0 : d->r[VR_X] - d->r[VR_WALL];
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!check_n(m, "fmi2GetContinuousStates", x, nx, NX)) return fmi2Error;
    x[0] = m->d.r[VR_X];
    x[1] = m->d.r[VR_V];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                             size_t nx) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    if (!check_n(m, "fmi2GetNominalsOfContinuousStates", x_nominal, nx, NX)) return fmi2Error;
    x_nominal[0] = 1.0;
    x_nominal[1] = 1.0;
    return fmi2OK;
}
