/*
 * fmi3Functions.c -- the FMI 3.0 API (Model Exchange and Co-Simulation) of the native contact
 * FMU: which function is allowed in which mode, the arguments, FMI 3's types and callbacks;
 * the work is done by the shared cosimulation.c and the model hooks (model.h). The FMU has
 * Float64, Int32, Enumeration (Int64) and String variables, no states, events or clocks.
 *
 * Compiled without a function prefix: a binary FMU exports the plain fmi3* names.
 */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

/* the modes in which each function may be called (FMI 3.0, section 4 and 5 state machines) */
#define ALIVE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode \
               | Terminated | ErrorState)
#define RUNNING (EventMode | ContinuousTimeMode | StepMode)
#define MASK_GET (InitializationMode | RUNNING | Terminated | ErrorState)
#define MASK_SET_FLOAT (Instantiated | InitializationMode | RUNNING)
#define MASK_SET_OTHER (Instantiated | InitializationMode | EventMode | StepMode)
#define MASK_GET_STATE (Instantiated | InitializationMode | RUNNING | Terminated)
#define MASK_DERIVATIVE (InitializationMode | RUNNING | Terminated)
#define MASK_TERMINATE (RUNNING | ErrorState)      /* after an error too: the host's clean-up */
#define MASK_ME_QUERY (InitializationMode | RUNNING | Terminated)

/* the instance if it exists and may call function F (its name) now; else fmi3Error */
#define BEGIN(F, MASK)                                                                         \
    ModelInstance *comp = (ModelInstance *)instance;                                           \
    if (comp == NULL || (!((int)comp->state & (MASK)) && !allowedState(comp, (MASK), F)))      \
        return fmi3Error;

#define BEGIN_IF(F, MASK, TYPE)                                                                \
    BEGIN(F, MASK)                                                                             \
    if (!interfaceIs(comp, TYPE, F))                                                           \
        return fmi3Error;

static bool interfaceIs(ModelInstance *comp, InterfaceType type, const char *f)
{
    if (comp->type == type)
        return true;
    failWith(comp, f, "the instance was instantiated for %s",
             comp->type == ModelExchange ? "Model Exchange" : "Co-Simulation");
    return false;
}

/* FMI 3 array getters and setters pass nValues beside nValueReferences; for scalars they agree */
static bool scalarCount(ModelInstance *comp, const char *f, size_t nvr, size_t nValues)
{
    if (nvr == nValues)
        return true;
    failWith(comp, f, "nValues = %lu but nValueReferences = %lu (the variables are scalars)",
             (unsigned long)nValues, (unsigned long)nvr);
    return false;
}

/* ------------------------------------------------------------------------------ callbacks */

static void emit3(const LogTarget *log, Status status, const char *category,
                  const char *message)
{
    ((fmi3LogMessageCallback)log->logger)(log->environment, (fmi3Status)status, category,
                                          message);
}

/* resourcePath is a native directory path; the model wants it with a separator at the end */
static char *resourceDirectory(const char *path)
{
    size_t n;
    char *dir;
    if (path == NULL)
        return NULL;
    n = strlen(path);
    dir = (char *)malloc(n + 2);
    if (dir == NULL)
        return NULL;
    memcpy(dir, path, n);
    if (n == 0 || (path[n - 1] != '/' && path[n - 1] != '\\'))
        dir[n++] = '/';
    dir[n] = '\0';
    return dir;
}

/* ----------------------------------------------------------------- creation, destruction */

static fmi3Instance instantiate(fmi3String instanceName, fmi3String instantiationToken,
                                fmi3String resourcePath, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage, InterfaceType type,
                                bool eventModeUsed)
{
    InstanceSetup setup;
    ModelInstance *comp;
    memset(&setup, 0, sizeof setup);
    setup.log.emit = emit3;
    setup.log.logger = (anyFunction)logMessage;
    setup.log.environment = instanceEnvironment;
    setup.instanceName = instanceName;
    setup.instantiationToken = instantiationToken;
    setup.resourcePath = resourceDirectory(resourcePath);
    setup.loggingOn = loggingOn;
    setup.type = type;
    setup.nVariables = N_VARIABLES;
    comp = createModelInstance(&setup);
    free((void *)setup.resourcePath);
    if (comp != NULL)
        comp->eventModeUsed = eventModeUsed;
    return comp;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    UNUSED(visible);
    return instantiate(instanceName, instantiationToken, resourcePath, loggingOn,
                       instanceEnvironment, logMessage, ModelExchange, false);
}

/* no intermediate update and no early return: the step has nothing to interrupt */
fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName,
                                         fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    UNUSED(visible);
    UNUSED(earlyReturnAllowed);
    UNUSED(requiredIntermediateVariables);
    UNUSED(nRequiredIntermediateVariables);
    UNUSED(intermediateUpdate);
    return instantiate(instanceName, instantiationToken, resourcePath, loggingOn,
                       instanceEnvironment, logMessage, CoSimulation, eventModeUsed);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
                                               fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    UNUSED(instantiationToken);
    UNUSED(resourcePath);
    UNUSED(visible);
    UNUSED(loggingOn);
    UNUSED(clockUpdate);
    UNUSED(lockPreemption);
    UNUSED(unlockPreemption);
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: SkiSnowContact has no Scheduled "
                   "Execution interface (use Co-Simulation or Model Exchange)");
    UNUSED(instanceName);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    freeModelInstance((ModelInstance *)instance);
}

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[])
{
    BEGIN("fmi3SetDebugLogging", ALIVE)
    return (fmi3Status)setDebugLogging(comp, "fmi3SetDebugLogging", loggingOn, nCategories,
                                       categories);
}

/* ------------------------------------------------------------------------ initialization */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN("fmi3EnterInitializationMode", Instantiated)
    UNUSED(toleranceDefined);
    UNUSED(tolerance);
    comp->startTime = startTime;
    comp->time = startTime;
    if (stopTimeDefined)
        comp->stopTime = stopTime;
    comp->state = InitializationMode;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Status status;
    BEGIN("fmi3ExitInitializationMode", InitializationMode)
    status = exitInitialization(comp, "fmi3ExitInitializationMode");
    if (status <= Warning)
        comp->state = comp->type == CoSimulation && !comp->eventModeUsed ? StepMode : EventMode;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN("fmi3EnterEventMode", ContinuousTimeMode | StepMode)
    comp->state = EventMode;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN("fmi3Terminate", MASK_TERMINATE)
    comp->state = Terminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN("fmi3Reset", ALIVE)
    return (fmi3Status)reset(comp);
}

/* --------------------------------------------------------------------- getters, setters */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    BEGIN("fmi3GetFloat64", MASK_GET)
    if (!scalarCount(comp, "fmi3GetFloat64", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)getFloat64Values(comp, "fmi3GetFloat64", vr, nvr, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    BEGIN("fmi3SetFloat64", MASK_SET_FLOAT)
    if (!scalarCount(comp, "fmi3SetFloat64", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)setFloat64Values(comp, "fmi3SetFloat64", vr, nvr, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    BEGIN("fmi3GetInt32", MASK_GET)
    if (!scalarCount(comp, "fmi3GetInt32", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)getIntValues(comp, "fmi3GetInt32", 1 << T_INT32, vr, nvr, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    BEGIN("fmi3SetInt32", MASK_SET_OTHER)
    if (!scalarCount(comp, "fmi3SetInt32", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)setIntValues(comp, "fmi3SetInt32", 1 << T_INT32, vr, nvr, values);
}

/* FMI 3 reads and writes enumerations (here `law`) as Int64; there are few, one at a time */
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int64 values[], size_t nValues)
{
    size_t i;
    BEGIN("fmi3GetInt64", MASK_GET)
    if (!scalarCount(comp, "fmi3GetInt64", nvr, nValues))
        return fmi3Error;
    if (nvr > 0 && values == NULL)
        return (fmi3Status)failWith(comp, "fmi3GetInt64", "values is NULL");
    for (i = 0; i < nvr; i++) {
        int v;
        Status status = getIntValues(comp, "fmi3GetInt64", 1 << T_ENUMERATION, vr + i, 1, &v);
        if (status != OK)
            return (fmi3Status)status;
        values[i] = v;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int64 values[], size_t nValues)
{
    size_t i;
    BEGIN("fmi3SetInt64", MASK_SET_OTHER)
    if (!scalarCount(comp, "fmi3SetInt64", nvr, nValues))
        return fmi3Error;
    if (nvr > 0 && (values == NULL || vr == NULL))
        return (fmi3Status)failWith(comp, "fmi3SetInt64", "vr or values is NULL");
    for (i = 0; i < nvr; i++)       /* all or nothing: the range of int first */
        if (values[i] < INT_MIN || values[i] > INT_MAX)
            return (fmi3Status)failWith(comp, "fmi3SetInt64", "value %lld for value reference "
                                        "%u is out of range", (long long)values[i], vr[i]);
    for (i = 0; i < nvr; i++) {
        const int v = (int)values[i];
        Status status = setIntValues(comp, "fmi3SetInt64", 1 << T_ENUMERATION, vr + i, 1, &v);
        if (status != OK)
            return (fmi3Status)status;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues)
{
    BEGIN("fmi3GetString", MASK_GET)
    if (!scalarCount(comp, "fmi3GetString", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)getStringValues(comp, "fmi3GetString", vr, nvr, values);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    BEGIN("fmi3SetString", MASK_SET_OTHER)
    if (!scalarCount(comp, "fmi3SetString", nvr, nValues))
        return fmi3Error;
    return (fmi3Status)setStringValues(comp, "fmi3SetString", vr, nvr, values);
}

/* the types this FMU has no variables of: a call with value references is an Error naming the
 * first one */
#define NO_VARIABLES(KIND, NAME, MASK, VALUES)                                                \
    fmi3Status fmi3##KIND##NAME(fmi3Instance instance, const fmi3ValueReference vr[],        \
                                size_t nvr, VALUES, size_t nValues)                            \
    {                                                                                          \
        BEGIN("fmi3" #KIND #NAME, MASK)                                                        \
        UNUSED(values);                                                                        \
        UNUSED(nValues);                                                                       \
        return (fmi3Status)noVariablesOfType(comp, "fmi3" #KIND #NAME, #NAME, vr, nvr);      \
    }

NO_VARIABLES(Get, Float32, MASK_GET, fmi3Float32 values[])
NO_VARIABLES(Get, Int8, MASK_GET, fmi3Int8 values[])
NO_VARIABLES(Get, UInt8, MASK_GET, fmi3UInt8 values[])
NO_VARIABLES(Get, Int16, MASK_GET, fmi3Int16 values[])
NO_VARIABLES(Get, UInt16, MASK_GET, fmi3UInt16 values[])
NO_VARIABLES(Get, UInt32, MASK_GET, fmi3UInt32 values[])
NO_VARIABLES(Get, UInt64, MASK_GET, fmi3UInt64 values[])
NO_VARIABLES(Get, Boolean, MASK_GET, fmi3Boolean values[])
NO_VARIABLES(Set, Float32, MASK_SET_FLOAT, const fmi3Float32 values[])
NO_VARIABLES(Set, Int8, MASK_SET_OTHER, const fmi3Int8 values[])
NO_VARIABLES(Set, UInt8, MASK_SET_OTHER, const fmi3UInt8 values[])
NO_VARIABLES(Set, Int16, MASK_SET_OTHER, const fmi3Int16 values[])
NO_VARIABLES(Set, UInt16, MASK_SET_OTHER, const fmi3UInt16 values[])
NO_VARIABLES(Set, UInt32, MASK_SET_OTHER, const fmi3UInt32 values[])
NO_VARIABLES(Set, UInt64, MASK_SET_OTHER, const fmi3UInt64 values[])
NO_VARIABLES(Set, Boolean, MASK_SET_OTHER, const fmi3Boolean values[])

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    BEGIN("fmi3GetBinary", MASK_GET)
    UNUSED(valueSizes);
    UNUSED(values);
    UNUSED(nValues);
    return (fmi3Status)noVariablesOfType(comp, "fmi3GetBinary", "Binary", vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    BEGIN("fmi3SetBinary", MASK_SET_OTHER)
    UNUSED(valueSizes);
    UNUSED(values);
    UNUSED(nValues);
    return (fmi3Status)noVariablesOfType(comp, "fmi3SetBinary", "Binary", vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    BEGIN("fmi3GetClock", ALIVE)
    UNUSED(values);
    return (fmi3Status)noVariablesOfType(comp, "fmi3GetClock", "Clock", vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    BEGIN("fmi3SetClock", ALIVE)
    UNUSED(values);
    return (fmi3Status)noVariablesOfType(comp, "fmi3SetClock", "Clock", vr, nvr);
}

/* ------------------------------------------------------------------ variable dependencies */

/* The dependencies are in modelDescription.xml (ModelStructure); without array variables the
 * per-element query adds nothing to them. */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    BEGIN("fmi3GetNumberOfVariableDependencies", ALIVE)
    UNUSED(valueReference);
    UNUSED(nDependencies);
    return (fmi3Status)failWith(comp, "fmi3GetNumberOfVariableDependencies", "not provided: "
                                "the dependencies are in modelDescription.xml (ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    BEGIN("fmi3GetVariableDependencies", ALIVE)
    UNUSED(dependent);
    UNUSED(elementIndicesOfDependent);
    UNUSED(independents);
    UNUSED(elementIndicesOfIndependents);
    UNUSED(dependencyKinds);
    UNUSED(nDependencies);
    return (fmi3Status)failWith(comp, "fmi3GetVariableDependencies", "not provided: the "
                                "dependencies are in modelDescription.xml (ModelStructure)");
}

/* ---------------------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN("fmi3GetFMUState", MASK_GET_STATE)
    return (fmi3Status)getFMUState(comp, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    BEGIN("fmi3SetFMUState", ALIVE)
    return (fmi3Status)setFMUState(comp, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN("fmi3FreeFMUState", ALIVE)
    return (fmi3Status)freeFMUState(comp, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size)
{
    BEGIN("fmi3SerializedFMUStateSize", ALIVE)
    UNUSED(FMUState);
    return (fmi3Status)serializedFMUStateSize(comp, "fmi3SerializedFMUStateSize", size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    BEGIN("fmi3SerializeFMUState", ALIVE)
    return (fmi3Status)serializeFMUState(comp, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    BEGIN("fmi3DeserializeFMUState", ALIVE)
    return (fmi3Status)deserializeFMUState(comp, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* ---------------------------------------------------------------------------- derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    BEGIN("fmi3GetDirectionalDerivative", MASK_DERIVATIVE)
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return (fmi3Status)failWith(comp, "fmi3GetDirectionalDerivative", "nSeed = %lu and "
                                    "nSensitivity = %lu must equal nKnowns = %lu and "
                                    "nUnknowns = %lu (the variables are scalars)",
                                    (unsigned long)nSeed, (unsigned long)nSensitivity,
                                    (unsigned long)nKnowns, (unsigned long)nUnknowns);
    return (fmi3Status)directionalDerivative(comp, "fmi3GetDirectionalDerivative", unknowns,
                                             nUnknowns, knowns, nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    BEGIN("fmi3GetAdjointDerivative", MASK_DERIVATIVE)
    UNUSED(unknowns);
    UNUSED(nUnknowns);
    UNUSED(knowns);
    UNUSED(nKnowns);
    UNUSED(seed);
    UNUSED(nSeed);
    UNUSED(sensitivity);
    UNUSED(nSensitivity);
    return (fmi3Status)failWith(comp, "fmi3GetAdjointDerivative", "adjoint derivatives are "
                                "not provided (providesAdjointDerivatives is false)");
}

/* ------------------------------------------------- configuration, clocks (none here) */

static fmi3Status noClocks(fmi3Instance instance, const char *f)
{
    BEGIN(f, ALIVE)
    return (fmi3Status)failWith(comp, f, "this FMU has no structural parameters and no clocks");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return noClocks(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return noClocks(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(intervals), UNUSED(qualifiers);
    return noClocks(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions), UNUSED(qualifiers);
    return noClocks(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(shifts);
    return noClocks(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions);
    return noClocks(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(intervals);
    return noClocks(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions);
    return noClocks(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(shifts);
    return noClocks(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    UNUSED(vr), UNUSED(nvr), UNUSED(counters), UNUSED(resolutions);
    return noClocks(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    UNUSED(clockReference), UNUSED(activationTime);
    return noClocks(instance, "fmi3ActivateModelPartition");
}

/* ------------------------------------------------------------------------- event mode */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    BEGIN("fmi3EvaluateDiscreteStates", RUNNING)
    return fmi3OK;                  /* there are no discrete states */
}

/* no events: nothing changes, no time event is ahead */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                    fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    BEGIN("fmi3UpdateDiscreteStates", EventMode)
    if (discreteStatesNeedUpdate != NULL)
        *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation != NULL)
        *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged != NULL)
        *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged != NULL)
        *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined != NULL)
        *nextEventTimeDefined = fmi3False;
    if (nextEventTime != NULL)
        *nextEventTime = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------ Model Exchange (no states) */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    BEGIN_IF("fmi3EnterContinuousTimeMode", EventMode, ModelExchange)
    comp->state = ContinuousTimeMode;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    BEGIN_IF("fmi3CompletedIntegratorStep", ContinuousTimeMode, ModelExchange)
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return (fmi3Status)failWith(comp, "fmi3CompletedIntegratorStep",
                                    "enterEventMode or terminateSimulation is NULL");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    BEGIN_IF("fmi3SetTime", EventMode | ContinuousTimeMode, ModelExchange)
    comp->time = time;
    return fmi3OK;
}

/* the functions of continuous states and event indicators: this FMU has none of either */
static fmi3Status noStates(fmi3Instance instance, const char *f, size_t n)
{
    BEGIN_IF(f, MASK_ME_QUERY, ModelExchange)
    if (n != 0)
        return (fmi3Status)failWith(comp, f, "this FMU has no continuous states or event "
                                    "indicators (n = %lu, expected 0)", (unsigned long)n);
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx)
{
    UNUSED(x);
    return noStates(instance, "fmi3SetContinuousStates", nx);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nx)
{
    UNUSED(derivatives);
    return noStates(instance, "fmi3GetContinuousStateDerivatives", nx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t ni)
{
    UNUSED(eventIndicators);
    return noStates(instance, "fmi3GetEventIndicators", ni);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    UNUSED(x);
    return noStates(instance, "fmi3GetContinuousStates", nx);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nx)
{
    UNUSED(nominals);
    return noStates(instance, "fmi3GetNominalsOfContinuousStates", nx);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    BEGIN("fmi3GetNumberOfEventIndicators", ALIVE)
    if (nEventIndicators == NULL)
        return (fmi3Status)failWith(comp, "fmi3GetNumberOfEventIndicators", "argument is NULL");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    BEGIN("fmi3GetNumberOfContinuousStates", ALIVE)
    if (nContinuousStates == NULL)
        return (fmi3Status)failWith(comp, "fmi3GetNumberOfContinuousStates",
                                    "argument is NULL");
    *nContinuousStates = 0;
    return fmi3OK;
}

/* ---------------------------------------------------------------------- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN_IF("fmi3EnterStepMode", EventMode, CoSimulation)
    comp->state = StepMode;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    BEGIN_IF("fmi3GetOutputDerivatives", ALIVE, CoSimulation)
    UNUSED(vr);
    UNUSED(orders);
    UNUSED(values);
    UNUSED(nValues);
    if (nvr == 0)
        return fmi3OK;
    return (fmi3Status)failWith(comp, "fmi3GetOutputDerivatives", "output derivatives are not "
                                "provided (maxOutputDerivativeOrder is 0)");
}

/* no events, no early return: a step always completes */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Status status;
    BEGIN_IF("fmi3DoStep", StepMode, CoSimulation)
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    status = doStep(comp, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded != NULL)
        *eventHandlingNeeded = fmi3False;
    if (terminateSimulation != NULL)
        *terminateSimulation = fmi3False;
    if (earlyReturn != NULL)
        *earlyReturn = fmi3False;
    if (lastSuccessfulTime != NULL)
        *lastSuccessfulTime = comp->time;
    return (fmi3Status)status;
}
