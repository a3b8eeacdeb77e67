/*
 * fmi2Functions.c -- the FMI 2.0 API (Model Exchange and Co-Simulation) of the native contact
 * FMU: which function is allowed in which mode, the arguments, FMI 2's types and callbacks;
 * the work is done by the shared cosimulation.c and the model hooks (model.h).
 *
 * Compiled without a function prefix: a binary FMU exports the plain fmi2* names. A host that
 * links the sources statically defines FMI2_FUNCTION_PREFIX (e.g. SkiSnowContact_) itself.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* the names wrapper.h's macros use */
#define FMI_STATUS fmi2Status
#define FMI_INSTANCE c
#include "wrapper.h"

#define INTEGER_TYPES ((1 << T_INT32) | (1 << T_ENUMERATION))  /* fmi2Integer carries both */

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
 * %XX escapes); the model reads files by native path (malloc'ed; createModelInstance adds the
 * separator at the end). Anything else is taken as a path already. */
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
    path = (char *)malloc(strlen(p) + 1);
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
    setup.nVariables = N_FMI2_VARIABLES;    /* no independent variable in FMI 2.0 (model.h) */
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
    BEGIN_FUNCTION(ALIVE)
    CALL(setDebugLogging(comp, __func__, loggingOn != fmi2False, nCategories, categories));
    END_FUNCTION()
}

/* ------------------------------------------------------------------------ initialization */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN_FUNCTION(Instantiated)
    UNUSED(toleranceDefined);
    UNUSED(tolerance);
    comp->startTime = startTime;
    comp->time = startTime;
    if (stopTimeDefined)
        comp->stopTime = stopTime;
    END_FUNCTION()
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN_FUNCTION(Instantiated)
    CALL(enterInitialization(comp));
    END_FUNCTION()
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN_FUNCTION(InitializationMode)
    CALL(exitInitialization(comp, __func__));
    comp->state = comp->type == ModelExchange ? EventMode : StepMode;
    END_FUNCTION()
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN_FUNCTION(MASK_TERMINATE)
    comp->state = Terminated;
    END_FUNCTION()
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN_FUNCTION(ALIVE)
    CALL(reset(comp));
    END_FUNCTION()
}

/* --------------------------------------------------------------------- getters, setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    BEGIN_FUNCTION(MASK_GET)
    CALL(getFloat64Values(comp, __func__, vr, nvr, value));
    END_FUNCTION()
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    BEGIN_FUNCTION(MASK_GET)
    CALL(getIntValues(comp, __func__, INTEGER_TYPES, vr, nvr, value));
    END_FUNCTION()
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    BEGIN_FUNCTION(MASK_GET)
    UNUSED(value);
    CALL(noVariablesOfType(comp, __func__, "Boolean", vr, nvr));
    END_FUNCTION()
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    BEGIN_FUNCTION(MASK_GET)
    CALL(getStringValues(comp, __func__, vr, nvr, value));
    END_FUNCTION()
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    BEGIN_FUNCTION(MASK_SET_FLOAT)
    CALL(setFloat64Values(comp, __func__, vr, nvr, value));
    END_FUNCTION()
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    BEGIN_FUNCTION(MASK_SET_OTHER)
    CALL(setIntValues(comp, __func__, INTEGER_TYPES, vr, nvr, value));
    END_FUNCTION()
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    BEGIN_FUNCTION(MASK_SET_OTHER)
    UNUSED(value);
    CALL(noVariablesOfType(comp, __func__, "Boolean", vr, nvr));
    END_FUNCTION()
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    BEGIN_FUNCTION(MASK_SET_OTHER)
    CALL(setStringValues(comp, __func__, vr, nvr, value));
    END_FUNCTION()
}

/* ---------------------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN_FUNCTION(MASK_GET_STATE)
    CALL(getFMUState(comp, __func__, FMUstate));
    END_FUNCTION()
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN_FUNCTION(ALIVE)
    CALL(setFMUState(comp, FMUstate));
    END_FUNCTION()
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN_FUNCTION(ALIVE)
    CALL(freeFMUState(comp, FMUstate));
    END_FUNCTION()
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN_FUNCTION(ALIVE)
    CALL(serializedFMUStateSize(comp, __func__, FMUstate, size));
    END_FUNCTION()
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    BEGIN_FUNCTION(ALIVE)
    CALL(serializeFMUState(comp, FMUstate, (unsigned char *)serializedState, size));
    END_FUNCTION()
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    BEGIN_FUNCTION(ALIVE)
    CALL(deserializeFMUState(comp, __func__, (const unsigned char *)serializedState, size,
                             FMUstate));
    END_FUNCTION()
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                        const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN_FUNCTION(MASK_DERIVATIVE)
    CALL(directionalDerivative(comp, __func__, vUnknown_ref, nUnknown, vKnown_ref, nKnown,
                               dvKnown, dvUnknown));
    END_FUNCTION()
}

/* ------------------------------------------------- Model Exchange (no continuous states) */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    BEGIN_INTERFACE(ModelExchange, EventMode | ContinuousTimeMode)
    comp->state = EventMode;
    END_FUNCTION()
}

/* no events: the discrete state (the snow's memory) changes at completed integrator steps
 * only, never in an event iteration, and no time event is ahead */
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    BEGIN_INTERFACE(ModelExchange, EventMode)
    if (eventInfo == NULL)
        CALL(failWith(comp, __func__, "eventInfo is NULL"));
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    END_FUNCTION()
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    BEGIN_INTERFACE(ModelExchange, EventMode)
    comp->state = ContinuousTimeMode;
    END_FUNCTION()
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    BEGIN_INTERFACE(ModelExchange, ContinuousTimeMode)
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (enterEventMode == NULL || terminateSimulation == NULL)
        CALL(failWith(comp, __func__, "enterEventMode or terminateSimulation is NULL"));
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    /* the step is accepted: the snow's memory (memory = 1) advances by the current poses
     * (completedIntegratorStepNotNeeded="false") */
    CALL(completedIntegratorStep(comp));
    END_FUNCTION()
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    BEGIN_INTERFACE(ModelExchange, EventMode | ContinuousTimeMode)
    comp->time = time;
    END_FUNCTION()
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    UNUSED(x);
    NO_STATES(nx)
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    UNUSED(derivatives);
    NO_STATES(nx)
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    UNUSED(eventIndicators);
    NO_STATES(ni)
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    UNUSED(x);
    NO_STATES(nx)
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    UNUSED(x_nominal);
    NO_STATES(nx)
}

/* ---------------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN_INTERFACE(CoSimulation, StepMode)
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    CALL(doStep(comp, __func__, currentCommunicationPoint, communicationStepSize));
    END_FUNCTION()
}

/* canInterpolateInputs="false", maxOutputDerivativeOrder="0", canRunAsynchronuously="false" */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    BEGIN_INTERFACE(CoSimulation, ALIVE)
    UNUSED(vr);
    UNUSED(order);
    UNUSED(value);
    if (nvr != 0)
        CALL(failWith(comp, __func__, "input derivatives are not used (canInterpolateInputs "
                      "is false)"));
    END_FUNCTION()
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    BEGIN_INTERFACE(CoSimulation, ALIVE)
    UNUSED(vr);
    UNUSED(order);
    UNUSED(value);
    if (nvr != 0)
        CALL(failWith(comp, __func__, "output derivatives are not provided "
                      "(maxOutputDerivativeOrder is 0)"));
    END_FUNCTION()
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN_INTERFACE(CoSimulation, ALIVE)
    CALL(failWith(comp, __func__, "fmi2DoStep never returns fmi2Pending: there is no step to "
                  "cancel"));
    END_FUNCTION()
}

/* The status inquiries: asynchronous steps (fmi2Pending) never happen, so of the status kinds
 * only the last successful time and "terminated" (never) have an answer; the others are an
 * Error of the inquiry named f. */
static fmi2Status noStatus(fmi2Component c, const char *f)
{
    BEGIN_NAMED(f, ALIVE)
    if (!allowedInterface(comp, CoSimulation, f))
        return fmi2Error;
    CALL(failWith(comp, f, "no such status: fmi2DoStep never returns fmi2Pending "
                  "(canRunAsynchronuously is false)"));
    END_FUNCTION()
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    UNUSED(s), UNUSED(value);
    return noStatus(c, __func__);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    UNUSED(s), UNUSED(value);
    return noStatus(c, __func__);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    UNUSED(s), UNUSED(value);
    return noStatus(c, __func__);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN_INTERFACE(CoSimulation, ALIVE)
    if (s != fmi2LastSuccessfulTime || value == NULL)
        CALL(failWith(comp, __func__, "only fmi2LastSuccessfulTime is available, into a "
                      "non-NULL value"));
    *value = comp->time;
    END_FUNCTION()
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN_INTERFACE(CoSimulation, ALIVE)
    if (s != fmi2Terminated || value == NULL)
        return noStatus(c, __func__);
    *value = fmi2False;             /* the contact never asks to end the simulation */
    END_FUNCTION()
}
