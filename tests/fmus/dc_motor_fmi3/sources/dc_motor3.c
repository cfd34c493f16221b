/*
 * Two-state DC motor, FMI 3.0 co-simulation (an lqrl test FMU).
 *
 *   d angle / dt    = velocity
 *   d velocity / dt = a velocity + beta u,  a = -(b/J + K^2/(R J)), beta = K/(R J)
 *
 * Each fmi3DoStep integrates these equations exactly with u held constant
 * (zero-order hold), in closed form:
 *   e = exp(a h), g1 = (e - 1)/a, g2 = (g1 - h)/a,
 *   velocity' = e velocity + beta g1 u,
 *   angle'    = angle + g1 velocity + beta g2 u.
 * angle and velocity are outputs with initial="exact": their start values
 * (the initial state) are set after instantiation or fmi3Reset, before
 * fmi3ExitInitializationMode. Fewer features than models/dc_motor on purpose.
 */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define TOKEN "{5b1f7c3e-2a4d-4e8b-9f61-0c9d3a7e2b15}"

enum { VR_TIME = 0, VR_ANGLE = 1, VR_VELOCITY = 2, VR_U = 3, VR_J = 4, VR_B = 5, VR_K = 6,
       VR_R = 7, NV = 8 };

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEP, ST_TERMINATED, ST_ERROR } Mode;

typedef struct {
    double v[NV];
    Mode mode;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    char name[64];
} Instance;

static void set_defaults(Instance *m) {
    memset(m->v, 0, sizeof(m->v));
    m->v[VR_J] = 3.24e-5;
    m->v[VR_B] = 3.0e-6;
    m->v[VR_K] = 53.6e-3;
    m->v[VR_R] = 9.50;
    m->mode = ST_INSTANTIATED;
}

static fmi3Status fail(Instance *m, const char *function, const char *what) {
    char buf[256];
    if (m->logger != NULL) {
        snprintf(buf, sizeof(buf), "%s: %s", function, what);
        m->logger(m->env, fmi3Error, "logStatusError", buf);
    }
    m->mode = ST_ERROR;
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    (void)loggingOn;
    (void)nCategories;
    (void)categories;
    return instance == NULL ? fmi3Error : fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *m;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, TOKEN) != 0 || eventModeUsed) {
        if (logMessage != NULL) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: wrong token or event mode requested");
        }
        return NULL;
    }
    m = (Instance *)calloc(1, sizeof(Instance));
    if (m == NULL) return NULL;
    snprintf(m->name, sizeof(m->name), "%s", instanceName ? instanceName : "dc_motor3");
    m->env = instanceEnvironment;
    m->logger = logMessage;
    set_defaults(m);
    return m;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *m = (Instance *)instance;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (m == NULL) return fmi3Error;
    if (m->mode != ST_INSTANTIATED) {
        return fail(m, "fmi3EnterInitializationMode", "only after instantiation or reset");
    }
    m->v[VR_TIME] = startTime;
    m->mode = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *m = (Instance *)instance;
    int i;
    if (m == NULL) return fmi3Error;
    if (m->mode != ST_INIT) return fail(m, "fmi3ExitInitializationMode", "not initialising");
    for (i = 0; i < NV; ++i) {
        if (!isfinite(m->v[i])) return fail(m, "fmi3ExitInitializationMode", "non-finite value");
    }
    if (m->v[VR_J] <= 0 || m->v[VR_K] <= 0 || m->v[VR_R] <= 0 || m->v[VR_B] < 0) {
        return fail(m, "fmi3ExitInitializationMode", "expected J, K, R > 0 and b >= 0");
    }
    m->mode = ST_STEP;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *m = (Instance *)instance;
    if (m == NULL) return fmi3Error;
    m->mode = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *m = (Instance *)instance;
    if (m == NULL) return fmi3Error;
    set_defaults(m);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance *m = (Instance *)instance;
    size_t i;
    if (m == NULL || nValues != nValueReferences) return fmi3Error;
    for (i = 0; i < nValueReferences; ++i) {
        if (valueReferences[i] >= NV) return fail(m, "fmi3GetFloat64", "unknown value reference");
        values[i] = m->v[valueReferences[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    Instance *m = (Instance *)instance;
    size_t i;
    if (m == NULL || nValues != nValueReferences) return fmi3Error;
    for (i = 0; i < nValueReferences; ++i) {
        const fmi3ValueReference vr = valueReferences[i];
        if (vr == VR_TIME || vr >= NV) return fail(m, "fmi3SetFloat64", "not settable");
        if (m->mode == ST_STEP && vr != VR_U) {
            return fail(m, "fmi3SetFloat64", "only the input u can be set in step mode");
        }
        if (m->mode != ST_STEP && m->mode != ST_INSTANTIATED && m->mode != ST_INIT) {
            return fail(m, "fmi3SetFloat64", "the instance is terminated or in error");
        }
        m->v[vr] = values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *m = (Instance *)instance;
    double *v, a, beta, e, g1, g2, h = communicationStepSize, w;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL) return fmi3Error;
    v = m->v;
    if (m->mode != ST_STEP) return fail(m, "fmi3DoStep", "not in step mode");
    if (!(h > 0.0) || !isfinite(h)) return fail(m, "fmi3DoStep", "step size must be > 0");
    if (fabs(currentCommunicationPoint - v[VR_TIME]) > 1e-9 * (1.0 + fabs(v[VR_TIME]))) {
        return fail(m, "fmi3DoStep", "currentCommunicationPoint is not the current time");
    }
    a = -(v[VR_B] / v[VR_J] + v[VR_K] * v[VR_K] / (v[VR_R] * v[VR_J]));
    beta = v[VR_K] / (v[VR_R] * v[VR_J]);
    e = exp(a * h);
    g1 = expm1(a * h) / a;
    g2 = (g1 - h) / a;
    w = v[VR_VELOCITY];
    v[VR_VELOCITY] = e * w + beta * g1 * v[VR_U];
    v[VR_ANGLE] = v[VR_ANGLE] + g1 * w + beta * g2 * v[VR_U];
    v[VR_TIME] = currentCommunicationPoint + h;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = v[VR_TIME];
    return fmi3OK;
}
