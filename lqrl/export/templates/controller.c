/*
 * lqrl controller FMU (FMI 2.0 co-simulation), generated from a template.
 *
 * Inputs (value references 0 .. LQRL_NSTATES - 1): the measured states.
 * Outputs (value references LQRL_NSTATES .. LQRL_NSTATES + LQRL_NINPUTS - 1):
 * the plant inputs u = lqrl_policy(x), a static map with direct feedthrough:
 * fmi2GetReal of an output evaluates the policy at the inputs set last, so a
 * master may set x, read u and step the plant with it in the same
 * communication step. fmi2DoStep only advances the time. See lqrl_policy.h
 * for the policy and its provenance.
 *
 * The FMI headers are fmpy's copies of the Modelica Association's (2-clause
 * BSD); lqrl.plants.fmu_build.build_fmu compiles this file with them.
 */

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "lqrl_policy.h"

#define MODEL_GUID "@GUID@"
#define NVARS (LQRL_NSTATES + LQRL_NINPUTS)

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED } Mode;

typedef struct {
    double x[LQRL_NSTATES];
    double u[LQRL_NINPUTS];
    int dirty;
    double time;
    Mode mode;
} Data;

typedef struct {
    Data d;
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate;
    fmi2CallbackFreeMemory release;
    fmi2ComponentEnvironment env;
    char *name;
} Model;

static void set_defaults(Data *d) {
    int i;
    memset(d, 0, sizeof(*d));
    for (i = 0; i < LQRL_NSTATES; ++i) d->x[i] = 0.0;
    d->dirty = 1;
    d->mode = ST_INSTANTIATED;
}

static fmi2Status fail(Model *m, const char *function, const char *what) {
    if (m != NULL && m->logger != NULL) {
        m->logger(m->env, m->name, fmi2Error, "logStatusError", "%s: %s", function, what);
    }
    return fmi2Error;
}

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
            snprintf(what, sizeof(what), "value reference %u is not in [%u, %u]",
                     (unsigned)vr[i], lo, hi);
            fail(m, function, what);
            return 0;
        }
    }
    return 1;
}

static void update(Data *d) {
    if (d->dirty) {
        lqrl_policy(d->x, d->u);
        d->dirty = 0;
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)loggingOn;
    (void)nCategories;
    (void)categories;
    return c == NULL ? fmi2Error : fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Model *m;
    size_t len;
    (void)fmuResourceLocation;
    (void)visible;
    (void)loggingOn;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL;
    }
    if (instanceName == NULL) instanceName = "lqrl_controller";
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger != NULL) {
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError",
                              "fmi2Instantiate: not a co-simulation instance of this GUID");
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
    if (m == NULL) return fmi2Error;
    if (m->d.mode != ST_INIT) return fail(m, "fmi2ExitInitializationMode", "not initialising");
    m->d.mode = ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    m->d.mode = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return fmi2Error;
    set_defaults(&m->d);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Model *m = (Model *)c;
    size_t i;
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2GetReal", vr, nvr, 0, NVARS - 1)) return fmi2Error;
    update(&m->d);
    for (i = 0; i < nvr; ++i) {
        value[i] = vr[i] < LQRL_NSTATES ? m->d.x[vr[i]] : m->d.u[vr[i] - LQRL_NSTATES];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Model *m = (Model *)c;
    size_t i;
    char what[160];
    if (m == NULL) return fmi2Error;
    if (!check_vrs(m, "fmi2SetReal", vr, nvr, 0, LQRL_NSTATES - 1)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (!isfinite(value[i])) {
            snprintf(what, sizeof(what), "input %u = %g is not finite", (unsigned)vr[i],
                     value[i]);
            return fail(m, "fmi2SetReal", what);
        }
    }
    for (i = 0; i < nvr; ++i) m->d.x[vr[i]] = value[i];
    m->d.dirty = 1;
    return fmi2OK;
}

static fmi2Status no_variables(fmi2Component c, const char *function, size_t nvr) {
    if (c == NULL) return fmi2Error;
    if (nvr > 0) return fail((Model *)c, function, "the model has only Real variables");
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, "fmi2GetInteger", nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, "fmi2GetBoolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, "fmi2GetString", nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, "fmi2SetInteger", nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, "fmi2SetBoolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables(c, "fmi2SetString", nvr);
}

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
    return fail((Model *)c, "fmi2GetDirectionalDerivative",
                "not provided (use the CasADi export for derivatives)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Model *)c, "fmi2SetRealInputDerivatives", "not provided");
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
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (m == NULL) return fmi2Error;
    if (m->d.mode != ST_STEP) return fail(m, "fmi2DoStep", "not in step mode");
    if (!(communicationStepSize > 0.0)) {
        return fail(m, "fmi2DoStep", "communicationStepSize must be > 0");
    }
    update(&m->d);
    m->d.time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return fail((Model *)c, "fmi2CancelStep", "steps are not asynchronous");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return fail((Model *)c, "fmi2GetStatus", "steps are not asynchronous");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Model *m = (Model *)c;
    if (m == NULL || value == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fail(m, "fmi2GetRealStatus", "unknown status kind");
    *value = m->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return fail((Model *)c, "fmi2GetIntegerStatus", "no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s;
    (void)value;
    return fail((Model *)c, "fmi2GetBooleanStatus", "no boolean status");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return fail((Model *)c, "fmi2GetStringStatus", "no string status");
}
