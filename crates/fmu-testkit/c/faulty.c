/* A deliberately misbehaving FMI 2.0 co-simulation FMU, written for the toolkit's tests of
 * FMU isolation. Its integer parameter `fault` chooses what fmi2DoStep does:
 *   0: integrates x' = -x (explicit Euler) and outputs x, like a well-behaved FMU;
 *   1: writes through a NULL pointer (a segmentation fault);
 *   2: never returns (a hang);
 *   3: returns fmi2Error after logging why;
 *   4: allocates and touches memory without end (a memory blow-up).
 * Every call also writes to standard output, which an importer must not mistake for its own
 * protocol. With `faulty-dq.xml` it has a d-q port (inputs i_od, i_oq; outputs v_od = i_oq,
 * v_oq = i_od: a static 1-ohm port), so that the tools' probe reaches its fmi2DoStep. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2.h"


typedef struct {
    double x;
    double u[2];
    int fault;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
} Faulty;

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                                     const fmi2CallbackFunctions *f, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)type; (void)guid; (void)res; (void)visible; (void)logging;
    Faulty *s = calloc(1, sizeof(Faulty));
    if (!s) return NULL;
    s->x = 1.0;
    s->logger = f ? f->logger : NULL;
    s->env = f ? f->componentEnvironment : NULL;
    printf("faulty: instantiated\n");
    fflush(stdout);
    return s;
}
EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0, fmi2Boolean d, fmi2Real e) {
    (void)c; (void)a; (void)b; (void)t0; (void)d; (void)e; return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Faulty *s = c;
    for (size_t i = 0; i < n; i++) if (vr[i] == 2) s->fault = v[i]; else return fmi2Error;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Faulty *s = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 1: v[i] = s->x; break;
        case 5: v[i] = s->u[1]; break;
        case 3: v[i] = s->u[0]; break;
        case 4: v[i] = s->u[1]; break;
        case 6: v[i] = s->u[0]; break;
        default: return fmi2Error;
        }
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Faulty *s = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 3) s->u[0] = v[i]; else if (vr[i] == 4) s->u[1] = v[i]; else return fmi2Error;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no) {
    Faulty *s = c;
    (void)t; (void)no;
    printf("faulty: step\n");
    fflush(stdout);
    switch (s->fault) {
    case 1: { volatile int *p = NULL; *p = 1; break; }
    case 2: for (volatile unsigned long k = 0;; k++) {} break;
    case 3:
        if (s->logger) s->logger(s->env, "faulty", fmi2Error, "logStatusError", "the solver diverged (fault 3, on purpose)");
        return fmi2Error;
    case 4:
        for (;;) { char *m = malloc(1 << 24); if (!m) abort(); memset(m, 1, 1 << 24); }
    default: break;
    }
    s->x -= h * s->x;
    return fmi2OK;
}
