/* A minimal inverter FMU on the d-q block port (FMI 2.0, model exchange and co-simulation),
 * written for the tests of scenarios with FMU inverters and of their failures. It is a
 * stiff voltage source behind its own filter, in a frame at a fixed 50 Hz:
 *   dv_od/dt = k (V0 - v_od) + i_od / C,  dv_oq/dt = -k v_oq + i_oq / C,  omega = 100 pi,
 * k = 1e4 /s, C = 1e-3 F, V0 = 311 V (inputs: the current into the inverter). It provides no
 * directional derivatives (the importer differences it). Its integer parameter `fault`
 * chooses what happens at the evaluation number `fault_after` (fmi2GetDerivatives in model
 * exchange, fmi2DoStep in co-simulation) and after:
 *   0: nothing; 1: a segmentation fault; 2: a hang; 3: fmi2Error, logged.
 * Built with -DFREE_ANGLE (and `block-angle.xml`) it has a third state, the frame angle
 * delta, d delta/dt = 1e-3 v_od + 5 rad/s: read by nothing, never at equilibrium (a free
 * integrator, as an EMT tool's export may keep one). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2.h"

#define K 1e4
#define C 1e-3
#define V0 311.0

#ifdef FREE_ANGLE
#define NX 3
#else
#define NX 2
#endif

typedef struct {
    double v[2], u[2], t, delta;
    int fault, fault_after, calls;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
} Block;

/* The fault, if this evaluation is due one; returns the status to report. */
static fmi2Status evaluation(Block *s, const char *call) {
    s->calls++;
    if (s->fault == 0 || s->calls < s->fault_after) return fmi2OK;
    switch (s->fault) {
    case 1: { volatile int *p = NULL; *p = 1; break; }
    case 2: for (volatile unsigned long k = 0;; k++) {} break;
    case 3:
        (void)call;
        if (s->logger) s->logger(s->env, "block", fmi2Error, "logStatusError", "the model diverged (fault 3, on purpose)");
        return fmi2Error;
    default: break;
    }
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                                     const fmi2CallbackFunctions *f, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)type; (void)guid; (void)res; (void)visible; (void)logging;
    Block *s = calloc(1, sizeof(Block));
    if (!s) return NULL;
    s->v[0] = V0;
    s->fault_after = 1;
    s->logger = f ? f->logger : NULL;
    s->env = f ? f->componentEnvironment : NULL;
    return s;
}
EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e) {
    (void)a; (void)b; (void)d; (void)e; ((Block *)c)->t = t0; return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Block *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 2) s->fault = v[i]; else if (vr[i] == 8) s->fault_after = v[i]; else return fmi2Error;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Block *s = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 3: v[i] = s->u[0]; break;
        case 4: v[i] = s->u[1]; break;
        case 5: case 10: v[i] = s->v[0]; break;
        case 6: case 11: v[i] = s->v[1]; break;
        case 7: v[i] = 100.0 * M_PI; break;
        case 12: v[i] = K * (V0 - s->v[0]) + s->u[0] / C; break;
        case 13: v[i] = -K * s->v[1] + s->u[1] / C; break;
#ifdef FREE_ANGLE
        case 14: v[i] = s->delta; break;
        case 15: v[i] = 1e-3 * s->v[0] + 5.0; break;
#endif
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Block *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3) s->u[0] = v[i]; else if (vr[i] == 4) s->u[1] = v[i]; else return fmi2Error;
    }
    return fmi2OK;
}
/* Model exchange. */
EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Block *)c)->t = t; return fmi2OK; }
EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    Block *s = c;
    if (n != NX) return fmi2Error;
    s->v[0] = x[0]; s->v[1] = x[1];
    if (NX == 3) s->delta = x[NX - 1];
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    Block *s = c;
    if (n != NX) return fmi2Error;
    x[0] = s->v[0]; x[1] = s->v[1];
    if (NX == 3) x[NX - 1] = s->delta;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Block *s = c;
    if (n != NX) return fmi2Error;
    fmi2Status st = evaluation(s, "fmi2GetDerivatives");
    if (st != fmi2OK) return st;
    dx[0] = K * (V0 - s->v[0]) + s->u[0] / C;
    dx[1] = -K * s->v[1] + s->u[1] / C;
    if (NX == 3) dx[NX - 1] = 1e-3 * s->v[0] + 5.0;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { (void)c; (void)z; return n == 0 ? fmi2OK : fmi2Error; }
EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c; for (size_t i = 0; i < n; i++) x[i] = 1.0; return fmi2OK;
}
EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    (void)c;
    e->newDiscreteStatesNeeded = 0; e->terminateSimulation = 0; e->nominalsOfContinuousStatesChanged = 0;
    e->valuesOfContinuousStatesChanged = 0; e->nextEventTimeDefined = 0; e->nextEventTime = 0;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *enter, fmi2Boolean *term) {
    (void)c; (void)a; *enter = 0; *term = 0; return fmi2OK;
}
/* Co-simulation: the exact solution over the step, inputs held. */
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no) {
    Block *s = c;
    (void)t; (void)no;
    fmi2Status st = evaluation(s, "fmi2DoStep");
    if (st != fmi2OK) return st;
    double e = exp(-K * h);
    double inf0 = V0 + s->u[0] / (K * C), inf1 = s->u[1] / (K * C);
    s->v[0] = inf0 + (s->v[0] - inf0) * e;
    s->v[1] = inf1 + (s->v[1] - inf1) * e;
    s->t = t + h;
    return fmi2OK;
}
