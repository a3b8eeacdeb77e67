/*
 * fmi2Functions.c -- the FMI 2.0 API (Model Exchange and Co-Simulation) of the native contact
 * FMU: which function is allowed in which mode, the arguments, FMI 2's types and callbacks;
 * the work is done by the shared cosimulation.c and the model hooks (model.h).
 *
 * Compiled without a function prefix: a binary FMU exports the plain fmi2* names. A host that
 * links the sources statically defines FMI2_FUNCTION_PREFIX (e.g. SkiSnowContact_) itself.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

/* the modes in which each function may be called (FMI 2.0.4, sections 3.2.3 and 4.2.4) */
#define ALIVE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode \
               | Terminated | ErrorState)
#define RUNNING (EventMode | ContinuousTimeMode | StepMode)
#define MASK_GET (InitializationMode | RUNNING | Terminated | ErrorState)
#define MASK_SET_REAL (Instantiated | InitializationMode | RUNNING)
#define MASK_SET_OTHER (Instantiated | InitializationMode | EventMode | StepMode)
#define MASK_GET_STATE (Instantiated | InitializationMode | RUNNING | Terminated)
#define MASK_DERIVATIVE (InitializationMode | RUNNING | Terminated)
/* terminate is accepted after an error too, so that a host's clean-up does not fail */
#define MASK_TERMINATE (RUNNING | ErrorState)
#define MASK_ME_QUERY (InitializationMode | EventMode | ContinuousTimeMode | Terminated)

#define INTEGER_TYPES ((1 << T_INT32) | (1 << T_ENUMERATION))  /* fmi2Integer carries both */

/* the instance of c if it exists and may call function F (its name) now; else the function
 * returns fmi2Error (the mode test is inline: it runs on every call, and FMPy's container FMU
 * makes one call per connected value) */
#define BEGIN(F, MASK)                                                                         \
    ModelInstance *comp = (ModelInstance *)c;                                                  \
    if (comp == NULL || (!((int)comp->state & (MASK)) && !allowedState(comp, (MASK), F)))      \
        return fmi2Error;

/* ------------------------------------------------------------------------------ callbacks */

/* The FMI 2 logger's message is a printf format: the text goes in as the format with '%'
 * doubled and no arguments, so that hosts that format it and hosts that do not both show it. */
static void emit2(const LogTarget *log, Status status, const char *category,
                  const char *message)
{
    char buf[4 * STRING_MAX_LEN];
    size_t j = 0;
    const char *p;
    for (p = message; *p != '\0' && j + 2 < sizeof buf; p++) {
        if (*p == '%')
            buf[j++] = '%';
        buf[j++] = *p;
    }
    buf[j] = '\0';
    ((fmi2CallbackLogger)log->logger)(log->environment, log->instanceName, (fmi2Status)status,
                                      category, buf);
}

static int hexValue(char c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'a' && c <= 'f')
        return c - 'a' + 10;
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1;
}

/* fmuResourceLocation is a URI (file:///dir/resources, file:/dir, file://localhost/dir, with
 * %XX escapes); the model reads files by native path: the directory with a separator at the
 * end (malloc'ed). Anything else is taken as a path already. */
static char *resourcePath(const char *uri)
{
    const char *p = uri;
    char *path;
    size_t n = 0;
    if (uri == NULL)
        return NULL;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {         /* an authority: empty or localhost */
            p += 2;
            if (strncmp(p, "localhost", 9) == 0)
                p += 9;
        }
#ifdef _WIN32
        if (p[0] == '/' && p[1] != '\0' && p[2] == ':')     /* /C:/... -> C:/... */
            p++;
#endif
    }
    path = (char *)malloc(strlen(p) + 2);
    if (path == NULL)
        return NULL;
    while (*p != '\0') {
        if (p[0] == '%' && hexValue(p[1]) >= 0 && hexValue(p[2]) >= 0) {
            path[n++] = (char)(16 * hexValue(p[1]) + hexValue(p[2]));
            p += 3;
        } else {
            path[n++] = *p++;
        }
    }
    if (n == 0 || (path[n - 1] != '/' && path[n - 1] != '\\'))
        path[n++] = '/';
    path[n] = '\0';
    return path;
}

/* ----------------------------------------------------------------- creation, destruction */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    InstanceSetup setup;
    ModelInstance *comp;
    UNUSED(visible);
    memset(&setup, 0, sizeof setup);
    setup.log.emit = emit2;
    if (functions != NULL) {
        setup.log.logger = (anyFunction)functions->logger;
        setup.log.environment = functions->componentEnvironment;
        setup.allocateMemory = functions->allocateMemory;
        setup.freeMemory = functions->freeMemory;
    }
    setup.instanceName = instanceName;
    setup.instantiationToken = fmuGUID;
    setup.resourcePath = resourcePath(fmuResourceLocation);
    setup.loggingOn = loggingOn != fmi2False;
    setup.type = fmuType == fmi2ModelExchange ? ModelExchange : CoSimulation;
    setup.nVariables = vr_time;     /* FMI 2.0 declares no independent variable (model.h) */
    comp = createModelInstance(&setup);
    free((void *)setup.resourcePath);
    return (fmi2Component)comp;
}

void fmi2FreeInstance(fmi2Component c)
{
    freeModelInstance((ModelInstance *)c);
}

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN("fmi2SetDebugLogging", ALIVE)
    return (fmi2Status)setDebugLogging(comp, "fmi2SetDebugLogging", loggingOn != fmi2False,
                                       nCategories, categories);
}

/* ------------------------------------------------------------------------ initialization */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN("fmi2SetupExperiment", Instantiated)
    UNUSED(toleranceDefined);
    UNUSED(tolerance);
    comp->startTime = startTime;
    comp->time = startTime;
    if (stopTimeDefined)
        comp->stopTime = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN("fmi2EnterInitializationMode", Instantiated)
    comp->state = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Status status;
    BEGIN("fmi2ExitInitializationMode", InitializationMode)
    status = exitInitialization(comp, "fmi2ExitInitializationMode");
    if (status <= Warning)
        comp->state = comp->type == ModelExchange ? EventMode : StepMode;
    return (fmi2Status)status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate", MASK_TERMINATE)
    comp->state = Terminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN("fmi2Reset", ALIVE)
    return (fmi2Status)reset(comp);
}

/* --------------------------------------------------------------------- getters, setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    BEGIN("fmi2GetReal", MASK_GET)
    return (fmi2Status)getFloat64Values(comp, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    BEGIN("fmi2GetInteger", MASK_GET)
    return (fmi2Status)getIntValues(comp, "fmi2GetInteger", INTEGER_TYPES, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    BEGIN("fmi2GetBoolean", MASK_GET)
    UNUSED(value);
    return (fmi2Status)noVariablesOfType(comp, "fmi2GetBoolean", "Boolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    BEGIN("fmi2GetString", MASK_GET)
    return (fmi2Status)getStringValues(comp, "fmi2GetString", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    BEGIN("fmi2SetReal", MASK_SET_REAL)
    return (fmi2Status)setFloat64Values(comp, "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    BEGIN("fmi2SetInteger", MASK_SET_OTHER)
    return (fmi2Status)setIntValues(comp, "fmi2SetInteger", INTEGER_TYPES, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    BEGIN("fmi2SetBoolean", MASK_SET_OTHER)
    UNUSED(value);
    return (fmi2Status)noVariablesOfType(comp, "fmi2SetBoolean", "Boolean", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    BEGIN("fmi2SetString", MASK_SET_OTHER)
    return (fmi2Status)setStringValues(comp, "fmi2SetString", vr, nvr, value);
}

/* ---------------------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN("fmi2GetFMUstate", MASK_GET_STATE)
    return (fmi2Status)getFMUState(comp, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN("fmi2SetFMUstate", ALIVE)
    return (fmi2Status)setFMUState(comp, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN("fmi2FreeFMUstate", ALIVE)
    return (fmi2Status)freeFMUState(comp, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN("fmi2SerializedFMUstateSize", ALIVE)
    UNUSED(FMUstate);
    return (fmi2Status)serializedFMUStateSize(comp, "fmi2SerializedFMUstateSize", size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    BEGIN("fmi2SerializeFMUstate", ALIVE)
    return (fmi2Status)serializeFMUState(comp, FMUstate, (unsigned char *)serializedState,
                                         size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    BEGIN("fmi2DeSerializeFMUstate", ALIVE)
    return (fmi2Status)deserializeFMUState(comp, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size,
                                           FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                        const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN("fmi2GetDirectionalDerivative", MASK_DERIVATIVE)
    return (fmi2Status)directionalDerivative(comp, "fmi2GetDirectionalDerivative",
                                             vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                                             dvKnown, dvUnknown);
}

/* ------------------------------------------------------------ Model Exchange (no states) */

/* the interface the instance was made for, or an Error */
static bool interfaceIs(ModelInstance *comp, InterfaceType type, const char *f)
{
    if (comp->type == type)
        return true;
    failWith(comp, f, "the instance was instantiated for %s",
             comp->type == ModelExchange ? "Model Exchange" : "Co-Simulation");
    return false;
}

#define BEGIN_ME(F, MASK)                                                                      \
    BEGIN(F, MASK)                                                                             \
    if (!interfaceIs(comp, ModelExchange, F))                                                 \
        return fmi2Error;

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    BEGIN_ME("fmi2EnterEventMode", EventMode | ContinuousTimeMode)
    comp->state = EventMode;
    return fmi2OK;
}

/* no events: the discrete states never change and no time event is ahead */
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    BEGIN_ME("fmi2NewDiscreteStates", EventMode)
    if (eventInfo == NULL)
        return (fmi2Status)failWith(comp, "fmi2NewDiscreteStates", "eventInfo is NULL");
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    BEGIN_ME("fmi2EnterContinuousTimeMode", EventMode)
    comp->state = ContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    BEGIN_ME("fmi2CompletedIntegratorStep", ContinuousTimeMode)
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return (fmi2Status)failWith(comp, "fmi2CompletedIntegratorStep",
                                    "enterEventMode or terminateSimulation is NULL");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    BEGIN_ME("fmi2SetTime", EventMode | ContinuousTimeMode)
    comp->time = time;
    return fmi2OK;
}

/* the four state functions of an FMU with zero continuous states: only nx = 0 is right */
static fmi2Status noStates(fmi2Component c, const char *f, size_t n)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (comp == NULL || !allowedState(comp, MASK_ME_QUERY | RUNNING, f)
            || !interfaceIs(comp, ModelExchange, f))
        return fmi2Error;
    if (n != 0)
        return (fmi2Status)failWith(comp, f, "this FMU has no continuous states or event "
                                    "indicators (n = %lu, expected 0)", (unsigned long)n);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    UNUSED(x);
    return noStates(c, "fmi2SetContinuousStates", nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    UNUSED(derivatives);
    return noStates(c, "fmi2GetDerivatives", nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    UNUSED(eventIndicators);
    return noStates(c, "fmi2GetEventIndicators", ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    UNUSED(x);
    return noStates(c, "fmi2GetContinuousStates", nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    UNUSED(x_nominal);
    return noStates(c, "fmi2GetNominalsOfContinuousStates", nx);
}

/* ---------------------------------------------------------------------- Co-Simulation */

#define BEGIN_CS(F, MASK)                                                                      \
    BEGIN(F, MASK)                                                                             \
    if (!interfaceIs(comp, CoSimulation, F))                                                  \
        return fmi2Error;

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN_CS("fmi2DoStep", StepMode)
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    return (fmi2Status)doStep(comp, "fmi2DoStep", currentCommunicationPoint,
                              communicationStepSize);
}

/* canInterpolateInputs="false", maxOutputDerivativeOrder="0", canRunAsynchronuously="false" */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    BEGIN_CS("fmi2SetRealInputDerivatives", ALIVE)
    UNUSED(vr);
    UNUSED(order);
    UNUSED(value);
    if (nvr == 0)
        return fmi2OK;
    return (fmi2Status)failWith(comp, "fmi2SetRealInputDerivatives", "input derivatives are "
                                "not used (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    BEGIN_CS("fmi2GetRealOutputDerivatives", ALIVE)
    UNUSED(vr);
    UNUSED(order);
    UNUSED(value);
    if (nvr == 0)
        return fmi2OK;
    return (fmi2Status)failWith(comp, "fmi2GetRealOutputDerivatives", "output derivatives "
                                "are not provided (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN_CS("fmi2CancelStep", ALIVE)
    return (fmi2Status)failWith(comp, "fmi2CancelStep", "fmi2DoStep never returns "
                                "fmi2Pending: there is no step to cancel");
}

/* The status inquiries: asynchronous steps (fmi2Pending) never happen, so of the status kinds
 * only the last successful time and "terminated" (never) have an answer. */
static fmi2Status noStatus(fmi2Component c, const char *f)
{
    BEGIN_CS(f, ALIVE)
    return (fmi2Status)failWith(comp, f, "no such status: fmi2DoStep never returns fmi2Pending "
                                "(canRunAsynchronuously is false)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    UNUSED(s), UNUSED(value);
    return noStatus(c, "fmi2GetStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    UNUSED(s), UNUSED(value);
    return noStatus(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    UNUSED(s), UNUSED(value);
    return noStatus(c, "fmi2GetStringStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN_CS("fmi2GetRealStatus", ALIVE)
    if (s != fmi2LastSuccessfulTime || value == NULL)
        return (fmi2Status)failWith(comp, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime "
                                    "is available, into a non-NULL value");
    *value = comp->time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN_CS("fmi2GetBooleanStatus", ALIVE)
    if (s != fmi2Terminated || value == NULL)
        return noStatus(c, "fmi2GetBooleanStatus");
    *value = fmi2False;             /* the contact never asks to end the simulation */
    return fmi2OK;
}
