/*
 * cosimulation.c -- the FMI plumbing shared by fmi2Functions.c and fmi3Functions.c, written
 * once and free of the FMI version: instances, logging, the checks of every get and set against
 * the generated variable table, the step (and the model's discrete state: advanced once per
 * doStep or completed integrator step), FMU state, and the default refusals of what config.h
 * does not claim (an interface, directional derivatives). See model.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define MESSAGE_MAX (2 * STRING_MAX_LEN)  /* a message may quote a path of STRING_MAX_LEN */
#define STATE_MAGIC 0x536b4653UL          /* "SkFS": tells an FMU state from stray memory */

/* ------------------------------------------------------------------------------ logging */

static void logMessage(const LogTarget *log, Status status, const char *category,
                       const char *message, va_list args)
{
    char buf[MESSAGE_MAX];
    if (log->emit == NULL || log->logger == NULL)
        return;
    vsnprintf(buf, sizeof buf, message, args);
    log->emit(log, status, category, buf);
}

/* The three levels: errors are always logged, also with logging off, so that a host that turned
 * logging off still learns which variable or file was refused (the FMI status alone does not
 * say); warnings and events follow the logging switches. */
#define LOG_FUNCTION(NAME, ON, STATUS, CATEGORY)                                               \
    void NAME(ModelInstance *comp, const char *message, ...)                                   \
    {                                                                                          \
        va_list args;                                                                          \
        if (comp == NULL || !(ON))                                                             \
            return;                                                                            \
        va_start(args, message);                                                               \
        logMessage(&comp->log, STATUS, CATEGORY, message, args);                               \
        va_end(args);                                                                          \
    }

LOG_FUNCTION(logError, true, Error, "logStatusError")
LOG_FUNCTION(logWarning, comp->logWarnings, Warning, "logStatusWarning")
LOG_FUNCTION(logEvent, comp->logEvents, OK, "logEvents")

/* the shortest of %.15g .. %.17g that reads back as x (so 0.1 prints as 0.1) */
const char *formatNumber(char *buf, size_t size, double x)
{
    int digits;
    if (isnan(x)) {
        snprintf(buf, size, "nan");
        return buf;
    }
    if (isinf(x)) {
        snprintf(buf, size, x > 0 ? "inf" : "-inf");
        return buf;
    }
    for (digits = 15; digits < 17; digits++) {
        snprintf(buf, size, "%.*g", digits, x);
        if (strtod(buf, NULL) == x)
            return buf;
    }
    snprintf(buf, size, "%.17g", x);
    return buf;
}

const char *stateName(ModelState state)
{
    switch (state) {
    case StartAndEnd: return "the start-and-end state";
    case Instantiated: return "the instantiated state";
    case InitializationMode: return "initialization mode";
    case EventMode: return "event mode";
    case ContinuousTimeMode: return "continuous-time mode";
    case StepMode: return "step mode";
    case Terminated: return "the terminated state";
    case ErrorState: return "the error state (after an error: reset, set an FMU state or free)";
    default: return "an unknown state";
    }
}

Status failWith(ModelInstance *comp, const char *f, const char *message, ...)
{
    char buf[MESSAGE_MAX];
    va_list args;
    va_start(args, message);
    vsnprintf(buf, sizeof buf, message, args);
    va_end(args);
    logError(comp, "%s: %s", f, buf);
    comp->state = ErrorState;
    return Error;
}

bool allowedState(ModelInstance *comp, int allowed, const char *f)
{
    if ((int)comp->state & allowed)
        return true;
    failWith(comp, f, "not allowed in %s", stateName(comp->state));
    return false;
}

bool allowedInterface(ModelInstance *comp, InterfaceType type, const char *f)
{
    if (comp->type == type)
        return true;
    failWith(comp, f, "the instance was instantiated for %s",
             comp->type == ModelExchange ? "Model Exchange" : "Co-Simulation");
    return false;
}

/* ---------------------------------------------------------------------------- instances */

static char *copyString(allocateMemoryType allocateMemory, const char *s)
{
    size_t n = strlen(s) + 1;
    char *copy = (char *)allocateMemory(n, 1);
    if (copy != NULL)
        memcpy(copy, s, n);
    return copy;
}

/* a copy of a directory path with a separator at the end: the model appends file names */
static char *copyDirectory(allocateMemoryType allocateMemory, const char *path)
{
    size_t n = strlen(path);
    char *copy = (char *)allocateMemory(n + 2, 1);
    if (copy == NULL)
        return NULL;
    memcpy(copy, path, n);
    if (n == 0 || (path[n - 1] != '/' && path[n - 1] != '\\'))
        copy[n++] = '/';
    copy[n] = '\0';
    return copy;
}

/* the interfaces config.h says the model has (CO_SIMULATION, MODEL_EXCHANGE); an
 * instance of another is refused here, so the functions of that interface are never reached */
static bool interfaceProvided(InterfaceType type)
{
#ifdef MODEL_EXCHANGE
    if (type == ModelExchange)
        return true;
#endif
#ifdef CO_SIMULATION
    if (type == CoSimulation)
        return true;
#endif
    UNUSED(type);
    return false;
}

/* a message before the instance exists */
static void setupError(const LogTarget *log, const char *message)
{
    if (log->emit != NULL && log->logger != NULL)
        log->emit(log, Error, "logStatusError", message);
}

ModelInstance *createModelInstance(const InstanceSetup *setup)
{
    ModelInstance *comp;
    LogTarget log = setup->log;
    allocateMemoryType allocateMemory = setup->allocateMemory;
    freeMemoryType freeMemory = setup->freeMemory;
    char buf[MESSAGE_MAX];
    if (allocateMemory == NULL || freeMemory == NULL) {
        allocateMemory = calloc;
        freeMemory = free;
    }
    log.instanceName = setup->instanceName != NULL ? setup->instanceName : "?";
    if (setup->instanceName == NULL) {
        setupError(&log, "Instantiate: instanceName is NULL");
        return NULL;
    }
    if (setup->instantiationToken == NULL
            || strcmp(setup->instantiationToken, INSTANTIATION_TOKEN) != 0) {
        snprintf(buf, sizeof buf, "Instantiate: instantiation token %s is not this FMU's %s "
                 "(a modelDescription.xml of another build?)",
                 setup->instantiationToken != NULL ? setup->instantiationToken : "(NULL)",
                 INSTANTIATION_TOKEN);
        setupError(&log, buf);
        return NULL;
    }
    if (!interfaceProvided(setup->type)) {
        snprintf(buf, sizeof buf, "Instantiate: %s has no %s interface", MODEL_NAME,
                 setup->type == ModelExchange ? "Model Exchange" : "Co-Simulation");
        setupError(&log, buf);
        return NULL;
    }
    comp = (ModelInstance *)allocateMemory(1, sizeof(ModelInstance));
    if (comp == NULL) {
        setupError(&log, "Instantiate: out of memory");
        return NULL;
    }
    comp->allocateMemory = allocateMemory;
    comp->freeMemory = freeMemory;
    comp->instanceName = copyString(allocateMemory, setup->instanceName);
    comp->resourcePath = setup->resourcePath != NULL
                         ? copyDirectory(allocateMemory, setup->resourcePath) : NULL;
    if (comp->instanceName == NULL || (setup->resourcePath != NULL && comp->resourcePath == NULL)) {
        setupError(&log, "Instantiate: out of memory");
        freeModelInstance(comp);
        return NULL;
    }
    comp->log = setup->log;
    comp->log.instanceName = comp->instanceName;
    comp->type = setup->type;
    comp->nVariables = setup->nVariables;
    comp->logEvents = setup->loggingOn;
    comp->logWarnings = setup->loggingOn;
    comp->state = Instantiated;
    comp->startTime = 0.0;
    comp->stopTime = INFINITY;
    comp->time = 0.0;
    /* the model's own fields (config.h): no physics and no discrete state yet */
    memset(&comp->physics, 0, sizeof comp->physics);
    memset(&comp->discrete, 0, sizeof comp->discrete);
    setStartValues(comp);
    return comp;
}

void freeModelInstance(ModelInstance *comp)
{
    freeMemoryType freeMemory;
    if (comp == NULL)
        return;
    freeMemory = comp->freeMemory;
    freeModelPhysics(comp);
    clearDiscreteState(comp);
    if (comp->instanceName != NULL)
        freeMemory(comp->instanceName);
    if (comp->resourcePath != NULL)
        freeMemory(comp->resourcePath);
    freeMemory(comp);
}

/* back to the instantiated state with the start values and without a discrete state (as a
 * fresh instance); the kernel's model is kept (it is rebuilt only if the skis or n_sub change) */
Status reset(ModelInstance *comp)
{
    clearDiscreteState(comp);
    comp->state = Instantiated;
    comp->startTime = 0.0;
    comp->stopTime = INFINITY;
    comp->time = 0.0;
    setStartValues(comp);
    return OK;
}

Status setDebugLogging(ModelInstance *comp, const char *f, bool loggingOn, size_t nCategories,
                       const char *const categories[])
{
    size_t i;
    if (nCategories == 0) {
        comp->logEvents = loggingOn;
        comp->logWarnings = loggingOn;
        return OK;
    }
    if (categories == NULL)
        return failWith(comp, f, "nCategories = %lu but categories is NULL",
                        (unsigned long)nCategories);
    for (i = 0; i < nCategories; i++) {
        if (categories[i] == NULL)
            return failWith(comp, f, "categories[%lu] is NULL", (unsigned long)i);
        if (strcmp(categories[i], "logEvents") == 0)
            comp->logEvents = loggingOn;
        else if (strcmp(categories[i], "logStatusWarning") == 0)
            comp->logWarnings = loggingOn;
        else if (strcmp(categories[i], "logStatusError") != 0)  /* errors stay on, see above */
            return failWith(comp, f, "unknown log category '%s' (this FMU has logEvents, "
                            "logStatusWarning and logStatusError)", categories[i]);
    }
    return OK;
}

/* ------------------------------------------------------------------ variables: the checks */

static const char *typeName(int type)
{
    switch (type) {
    case T_FLOAT64: return "Float64";
    case T_INT32: return "Int32";
    case T_ENUMERATION: return "Enumeration";
    case T_STRING: return "String";
    default: return "?";
    }
}

/* the variable of vr if it exists and has one of the types in typeMask (bits 1 << T_*) */
static const VariableInfo *lookup(ModelInstance *comp, const char *f, unsigned int vr,
                                  int typeMask)
{
    const VariableInfo *v;
    if (vr >= comp->nVariables) {
        failWith(comp, f, "unknown value reference %u", vr);
        return NULL;
    }
    v = &VARIABLES[vr];
    if (!((1 << v->type) & typeMask)) {
        failWith(comp, f, "%s (value reference %u) is a %s variable", v->name, vr,
                 typeName(v->type));
        return NULL;
    }
    return v;
}

static bool arguments(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                      const void *value)
{
    if (vr == NULL || value == NULL) {
        failWith(comp, f, "nvr = %lu but the value reference or value array is NULL",
                 (unsigned long)nvr);
        return false;
    }
    return true;
}

/* the start of every get and set: nothing to do for nvr = 0, an Error for NULL arrays */
#define BEGIN_VALUES()                                                                         \
    if (nvr == 0)                                                                              \
        return OK;                                                                             \
    if (!arguments(comp, f, vr, nvr, value))                                                   \
        return Error;

/* May v be set now? Inputs in every mode before termination, fixed parameters only until
 * initialization ends (FMI 2.0 section 4.2.4, FMI 3.0 section 2.4.7.4). */
static bool settable(ModelInstance *comp, const char *f, const VariableInfo *v)
{
    switch (v->causality) {
    case C_OUTPUT:
        failWith(comp, f, "%s is an output and cannot be set", v->name);
        return false;
    case C_INDEPENDENT:
        failWith(comp, f, "%s is the independent variable and cannot be set", v->name);
        return false;
    case C_PARAMETER:
        if (v->variability == V_FIXED
                && !(comp->state & (Instantiated | InitializationMode))) {
            /* "%.4s" of f: fmi2 or fmi3, so the message names the version's function */
            failWith(comp, f, "fixed parameter %s cannot be set in %s (only before "
                     "%.4sExitInitializationMode)", v->name, stateName(comp->state), f);
            return false;
        }
        return true;
    default:
        return true;
    }
}

static bool inBounds(ModelInstance *comp, const char *f, const VariableInfo *v, double x)
{
    char a[32], b[32];
    if (!isfinite(x)) {
        failWith(comp, f, "%s = %s is not finite", v->name, formatNumber(a, sizeof a, x));
        return false;
    }
    if ((v->bounds & B_MIN) && ((v->bounds & B_MIN_EXCLUSIVE) ? !(x > v->min) : x < v->min)) {
        failWith(comp, f, "%s = %s is below its minimum %s%s", v->name,
                 formatNumber(a, sizeof a, x), formatNumber(b, sizeof b, v->min),
                 (v->bounds & B_MIN_EXCLUSIVE) ? " (exclusive)" : "");
        return false;
    }
    if ((v->bounds & B_MAX) && x > v->max) {
        failWith(comp, f, "%s = %s is above its maximum %s", v->name,
                 formatNumber(a, sizeof a, x), formatNumber(b, sizeof b, v->max));
        return false;
    }
    return true;
}

/* outputs follow the inputs (direct feedthrough): computed on the first get after a set */
static Status outputsUpToDate(ModelInstance *comp)
{
    Status status;
    if (!comp->isDirtyValues)
        return OK;
    status = calculateValues(comp);
    if (status > Warning)
        comp->state = ErrorState;
    return status;
}

/* ------------------------------------------------------------- variables: get and set */

/* The pose inputs are most of every call: their check (a known Float64 input without bounds,
 * a finite value) is one test each; anything else takes the full check with its message. */
static bool plainInput(ModelInstance *comp, unsigned int vr, double x)
{
    const VariableInfo *v;
    if (vr >= comp->nVariables)
        return false;
    v = &VARIABLES[vr];
    return v->type == T_FLOAT64 && v->causality == C_INPUT && v->bounds == 0 && isfinite(x);
}

Status getFloat64Values(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                        double value[])
{
    Status status = OK;
    bool outputs = false;
    size_t i;
    BEGIN_VALUES()
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = lookup(comp, f, vr[i], 1 << T_FLOAT64);
        if (v == NULL)
            return Error;
        outputs = outputs || v->causality == C_OUTPUT;
    }
    if (outputs) {
        status = outputsUpToDate(comp);
        if (status > Warning)
            return status;
    }
    getFloat64(comp, vr, nvr, value);
    return status;
}

Status setFloat64Values(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                        const double value[])
{
    size_t i;
    BEGIN_VALUES()
    /* all or nothing: every value is checked before the first is stored */
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v;
        if (plainInput(comp, vr[i], value[i]))
            continue;
        v = lookup(comp, f, vr[i], 1 << T_FLOAT64);
        if (v == NULL || !settable(comp, f, v) || !inBounds(comp, f, v, value[i]))
            return Error;
    }
    setFloat64(comp, vr, nvr, value);
    comp->isDirtyValues = true;
    return OK;
}

Status getIntValues(ModelInstance *comp, const char *f, int typeMask, const unsigned int vr[],
                    size_t nvr, int value[])
{
    size_t i;
    BEGIN_VALUES()
    for (i = 0; i < nvr; i++) {
        if (lookup(comp, f, vr[i], typeMask) == NULL)
            return Error;
        value[i] = getInt(comp, vr[i]);
    }
    return OK;
}

Status setIntValues(ModelInstance *comp, const char *f, int typeMask, const unsigned int vr[],
                    size_t nvr, const int value[])
{
    size_t i;
    BEGIN_VALUES()
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = lookup(comp, f, vr[i], typeMask);
        if (v == NULL || !settable(comp, f, v) || !inBounds(comp, f, v, (double)value[i]))
            return Error;
    }
    for (i = 0; i < nvr; i++)
        setInt(comp, vr[i], value[i]);
    comp->isDirtyValues = true;
    return OK;
}

Status getStringValues(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                       const char *value[])
{
    size_t i;
    BEGIN_VALUES()
    for (i = 0; i < nvr; i++) {
        if (lookup(comp, f, vr[i], 1 << T_STRING) == NULL)
            return Error;
        value[i] = getString(comp, vr[i]);
    }
    return OK;
}

Status setStringValues(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                       const char *const value[])
{
    size_t i;
    BEGIN_VALUES()
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = lookup(comp, f, vr[i], 1 << T_STRING);
        if (v == NULL || !settable(comp, f, v))
            return Error;
        if (value[i] == NULL)
            return failWith(comp, f, "the value for %s is a NULL pointer", v->name);
        if (strlen(value[i]) >= STRING_MAX_LEN)
            return failWith(comp, f, "the value for %s is %lu characters long; at most %d are "
                            "accepted", v->name, (unsigned long)strlen(value[i]),
                            STRING_MAX_LEN - 1);
    }
    for (i = 0; i < nvr; i++)
        setString(comp, vr[i], value[i]);
    comp->isDirtyValues = true;
    return OK;
}

Status noVariablesOfType(ModelInstance *comp, const char *f, const char *type,
                         const unsigned int vr[], size_t nvr)
{
    if (nvr == 0)
        return OK;
    if (vr == NULL)
        return failWith(comp, f, "nvr = %lu but the value reference array is NULL",
                        (unsigned long)nvr);
    if (vr[0] >= comp->nVariables)
        return failWith(comp, f, "unknown value reference %u", vr[0]);
    return failWith(comp, f, "this FMU has no %s variables (%s, value reference %u, is a %s "
                    "variable)", type, VARIABLES[vr[0]].name, vr[0],
                    typeName(VARIABLES[vr[0]].type));
}

/* ------------------------------------------------------------------- initialization, step */

/* the discrete state starts empty at every initialization (after reset too) */
Status enterInitialization(ModelInstance *comp)
{
    clearDiscreteState(comp);
    comp->state = InitializationMode;
    return OK;
}

/* outputs valid from the end of initialization on, not only after the first step */
Status exitInitialization(ModelInstance *comp, const char *f)
{
    Status status = outputsUpToDate(comp);
    if (status > Warning)
        logError(comp, "%s: the outputs cannot be computed (see the message before)", f);
    return status;
}

/* the end of an accepted step: the model's discrete state advances by the current inputs */
static Status advance(ModelInstance *comp)
{
    if (advanceDiscreteState(comp) == OK)
        return OK;
    comp->state = ErrorState;
    return Error;
}

/* Without a discrete state a step of the held inputs leaves the outputs as they are for these
 * inputs, so a step computes them (if an input changed) and advances the time. With one (the
 * snow's memory) the order is: the outputs at currentCommunicationPoint are those of the
 * inputs given for it and of the state before the step (a get before doStep); the step
 * advances the state by those inputs, once, and the outputs after it are those of the held
 * inputs and the advanced state (computed by the next get: the step need not compute the
 * outputs at its start, which nobody reads any more, and the advance checks the inputs as an
 * evaluation does). */
Status doStep(ModelInstance *comp, const char *f, double currentCommunicationPoint,
              double communicationStepSize)
{
    char a[32];
    if (!isfinite(currentCommunicationPoint))
        return failWith(comp, f, "currentCommunicationPoint = %s is not finite",
                        formatNumber(a, sizeof a, currentCommunicationPoint));
    if (!(communicationStepSize >= 0.0) || !isfinite(communicationStepSize))
        return failWith(comp, f, "communicationStepSize = %s must be finite and >= 0",
                        formatNumber(a, sizeof a, communicationStepSize));
#ifdef MODEL_STEP
    {
        /* a model with dynamics of its own (config.h): its step from the inputs held; a
         * Discard (the run diverged, or an input the model cannot follow) leaves the time at
         * the last successful point, and like an Error only getters, the FMU state, reset,
         * terminate and free are accepted after it (FMI 2.0 "stepFailed") */
        const Status status = stepModel(comp, currentCommunicationPoint, communicationStepSize);
        if (status > Warning) {
            comp->state = ErrorState;
            return status;
        }
    }
#else
    if (hasDiscreteState(comp) ? advance(comp) != OK : outputsUpToDate(comp) > Warning)
        return Error;
#endif
    comp->time = currentCommunicationPoint + communicationStepSize;
    return OK;
}

Status completedIntegratorStep(ModelInstance *comp)
{
    return advance(comp);
}

#ifdef PROVIDES_DIRECTIONAL_DERIVATIVE
Status directionalDerivative(ModelInstance *comp, const char *f, const unsigned int unknowns[],
                             size_t nUnknowns, const unsigned int knowns[], size_t nKnowns,
                             const double seed[], double sensitivity[])
{
    size_t i;
    if (nUnknowns == 0)
        return OK;
    if (unknowns == NULL || sensitivity == NULL || (nKnowns > 0 && (knowns == NULL
                                                                    || seed == NULL)))
        return failWith(comp, f, "a value reference, seed or sensitivity array is NULL");
    for (i = 0; i < nUnknowns; i++) {
        const VariableInfo *v = lookup(comp, f, unknowns[i], 1 << T_FLOAT64);
        if (v == NULL)
            return Error;
        if (v->causality != C_OUTPUT)
            return failWith(comp, f, "unknown %s is not an output", v->name);
    }
    for (i = 0; i < nKnowns; i++) {
        const VariableInfo *v = lookup(comp, f, knowns[i], 1 << T_FLOAT64);
        if (v == NULL)
            return Error;
        if (v->causality != C_INPUT)
            return failWith(comp, f, "known %s is not an input", v->name);
    }
    if (outputsUpToDate(comp) > Warning)
        return Error;
    if (getDirectionalDerivative(comp, unknowns, nUnknowns, knowns, nKnowns, seed,
                                 sensitivity) != OK) {
        comp->state = ErrorState;
        return Error;
    }
    return OK;
}
#else
/* the default when config.h does not say the model has the hook getDirectionalDerivative */
Status directionalDerivative(ModelInstance *comp, const char *f, const unsigned int unknowns[],
                             size_t nUnknowns, const unsigned int knowns[], size_t nKnowns,
                             const double seed[], double sensitivity[])
{
    UNUSED(unknowns);
    UNUSED(nUnknowns);
    UNUSED(knowns);
    UNUSED(nKnowns);
    UNUSED(seed);
    UNUSED(sensitivity);
    return failWith(comp, f, "this FMU provides no directional derivatives");
}
#endif

/* --------------------------------------------------------------------------- FMU state */

/* An FMU state: the mode, the time and ModelData (plain data), nothing the host owns, then the
 * model's discrete state (its bytes, model.c). A serialised state is this block as it is: it can
 * be read back by the same build only (the instantiation token is checked). */
typedef struct {
    unsigned long magic;
    size_t size;                     /* bytes of the state: this header and the discrete state */
    size_t discreteSize;             /* bytes of the discrete state after the header (0: none) */
    size_t allocated;                /* bytes of the block (>= size: a state may be overwritten) */
    char token[sizeof INSTANTIATION_TOKEN];
    InterfaceType type;
    ModelState state;
    double startTime, stopTime, time;
    bool isDirtyValues;
    ModelData modelData;
} FMUStateData;

/* the instance's fields an FMU state holds besides ModelData, listed once for both directions */
#define STATE_FIELDS(COPY) COPY(state) COPY(startTime) COPY(stopTime) COPY(time) COPY(isDirtyValues)
#define TO_STATE(field) s->field = comp->field;
#define FROM_STATE(field) comp->field = s->field;

/* where the discrete state's bytes are: after the header, whose size is a multiple of the
 * alignment of double (it holds doubles), as the kernel's blocks need */
#define DISCRETE_BYTES(s) ((unsigned char *)(s) + sizeof(FMUStateData))

static bool isState(const FMUStateData *s)
{
    return s != NULL && s->magic == STATE_MAGIC
           && memcmp(s->token, INSTANTIATION_TOKEN, sizeof INSTANTIATION_TOKEN) == 0
           && s->size == sizeof(FMUStateData) + s->discreteSize && s->allocated >= s->size;
}

Status getFMUState(ModelInstance *comp, const char *f, void **state)
{
    FMUStateData *s;
    const size_t discrete = discreteStateSize(comp), size = sizeof(FMUStateData) + discrete;
    if (state == NULL)
        return failWith(comp, f, "the FMU state pointer is NULL");
    s = (FMUStateData *)*state;
    if (s != NULL && !isState(s))   /* else a state of this instance to overwrite (FMI) */
        return failWith(comp, f, "*FMUState is not NULL and not an FMU state of this FMU");
    if (s != NULL && s->allocated < size) {         /* the discrete state has grown */
        freeFMUState(comp, state);
        s = NULL;
    }
    if (s == NULL) {
        s = (FMUStateData *)comp->allocateMemory(1, size);
        if (s == NULL) {
            *state = NULL;
            logError(comp, "GetFMUState: out of memory (%lu bytes)", (unsigned long)size);
            return Error;
        }
        s->allocated = size;
    }
    s->magic = STATE_MAGIC;
    s->size = size;
    s->discreteSize = discrete;
    memcpy(s->token, INSTANTIATION_TOKEN, sizeof INSTANTIATION_TOKEN);
    s->type = comp->type;
    STATE_FIELDS(TO_STATE)
    memcpy(&s->modelData, &comp->modelData, sizeof(ModelData));
    saveDiscreteState(comp, DISCRETE_BYTES(s));
    *state = s;
    return OK;
}

/* The kernel's model is rebuilt by the next calculateValues if the restored skis or n_sub
 * differ from what it was built from. */
Status setFMUState(ModelInstance *comp, const void *state)
{
    const FMUStateData *s = (const FMUStateData *)state;
    if (!isState(s)) {
        logError(comp, "SetFMUState: not an FMU state of this FMU");
        comp->state = ErrorState;
        return Error;
    }
    if (s->type != comp->type) {
        logError(comp, "SetFMUState: the state is of a %s instance",
                 s->type == ModelExchange ? "Model Exchange" : "Co-Simulation");
        comp->state = ErrorState;
        return Error;
    }
    if (restoreDiscreteState(comp, DISCRETE_BYTES(s), s->discreteSize) != OK) {
        comp->state = ErrorState;
        return Error;
    }
    STATE_FIELDS(FROM_STATE)
    memcpy(&comp->modelData, &s->modelData, sizeof(ModelData));
#ifdef MODEL_STEP
    if (restoredModelData(comp) != OK) {
        comp->state = ErrorState;
        return Error;
    }
#endif
    return OK;
}

Status freeFMUState(ModelInstance *comp, void **state)
{
    if (state == NULL)
        return OK;
    if (*state != NULL) {
        ((FMUStateData *)*state)->magic = 0;
        comp->freeMemory(*state);
    }
    *state = NULL;
    return OK;
}

Status serializedFMUStateSize(ModelInstance *comp, const char *f, const void *state,
                              size_t *size)
{
    if (size == NULL)
        return failWith(comp, f, "size is NULL");
    if (!isState((const FMUStateData *)state))
        return failWith(comp, f, "not an FMU state of this FMU");
    *size = ((const FMUStateData *)state)->size;
    return OK;
}

Status serializeFMUState(ModelInstance *comp, const void *state, unsigned char *buf,
                         size_t size)
{
    const FMUStateData *s = (const FMUStateData *)state;
    if (!isState(s)) {
        logError(comp, "SerializeFMUState: not an FMU state of this FMU");
        return Error;
    }
    if (buf == NULL || size < s->size) {
        logError(comp, "SerializeFMUState: the buffer holds %lu bytes, the state needs %lu",
                 (unsigned long)size, (unsigned long)s->size);
        return Error;
    }
    memcpy(buf, s, s->size);
    /* the bytes of a state do not depend on the block it was kept in */
    memcpy(buf + offsetof(FMUStateData, allocated), &s->size, sizeof s->size);
    return OK;
}

Status deserializeFMUState(ModelInstance *comp, const char *f, const unsigned char *buf,
                           size_t size, void **state)
{
    FMUStateData *s;
    if (state == NULL)
        return failWith(comp, f, "the FMU state pointer is NULL");
    if (buf == NULL || size < sizeof(FMUStateData)) {
        logError(comp, "DeserializeFMUState: %lu bytes are not a state of this FMU (one has at "
                 "least %lu)", (unsigned long)size, (unsigned long)sizeof(FMUStateData));
        return Error;
    }
    s = (FMUStateData *)comp->allocateMemory(1, size);
    if (s == NULL) {
        logError(comp, "DeserializeFMUState: out of memory (%lu bytes)", (unsigned long)size);
        return Error;
    }
    memcpy(s, buf, size);
    s->allocated = size;
    if (!isState(s) || s->size != size) {
        comp->freeMemory(s);
        logError(comp, "DeserializeFMUState: the bytes are not a state of this build of the "
                 "FMU (another instantiation token, or not all of one)");
        return Error;
    }
    if (!validDiscreteState(DISCRETE_BYTES(s), s->discreteSize)) {
        comp->freeMemory(s);
        logError(comp, "DeserializeFMUState: the model's discrete state in the bytes is not "
                 "valid (the snow's memory: skc_memory_adopt)");
        return Error;
    }
    *state = s;
    return OK;
}
