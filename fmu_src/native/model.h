/*
 * model.h -- the interface between the shared FMI plumbing and the model, in the way of the
 * Modelica Reference-FMUs:
 *
 *   fmi2Functions.c, fmi3Functions.c   the FMI 2.0 / 3.0 API: states, argument checks, the
 *                                      version's types and callbacks
 *   wrapper.h                          what those two share: the modes of each call, the
 *                                      macros that begin and end a call
 *   cosimulation.c                     shared once, version-free: instances, logging, the
 *                                      variable checks from the generated table, FMU state,
 *                                      the step
 *   model.c                            the hooks below: start values, calculateValues, storage
 *                                      by value reference, derivatives (physics: ski_contact.c)
 *
 * Nothing here depends on the FMI version; the version files translate their types and
 * callbacks into these.
 */
#ifndef MODEL_H
#define MODEL_H

#include <stdbool.h>
#include <stddef.h>

#include "config.h"

#define UNUSED(x) (void)(x)

#define STRINGIFY_TOKEN(x) #x
#define STRINGIFY(x) STRINGIFY_TOKEN(x)       /* the value of macro x as a string */
#define MODEL_NAME STRINGIFY(MODEL_IDENTIFIER)

#if defined(__GNUC__)
#define PRINTF_FORMAT(f, a) __attribute__((format(printf, f, a)))
#else
#define PRINTF_FORMAT(f, a)
#endif

/* the values of fmi2Status and fmi3Status (the same in both versions) */
typedef enum { OK = 0, Warning = 1, Discard = 2, Error = 3, Fatal = 4 } Status;

/* the modes of FMI 2.0 and 3.0 that an FMU without continuous states, events or clocks goes
 * through; bits, so that the version files can give each function a mask of allowed modes */
typedef enum {
    StartAndEnd = 1 << 0,
    Instantiated = 1 << 1,
    InitializationMode = 1 << 2,
    EventMode = 1 << 3,
    ContinuousTimeMode = 1 << 4,
    StepMode = 1 << 5,               /* FMI 2: stepComplete */
    Terminated = 1 << 6,
    ErrorState = 1 << 7              /* after an Error: getters, reset, FMU state, free */
} ModelState;

typedef enum { ModelExchange, CoSimulation } InterfaceType;

/* codes of the generated variable table (variables.c) */
enum { T_FLOAT64 = 1, T_INT32, T_ENUMERATION, T_STRING };
enum { C_PARAMETER = 1, C_INPUT, C_OUTPUT, C_INDEPENDENT };
enum { V_FIXED = 1, V_TUNABLE, V_CONTINUOUS };
enum { B_MIN = 1, B_MIN_EXCLUSIVE = 2, B_MAX = 4 };

typedef struct {
    unsigned char type;              /* T_* */
    unsigned char causality;         /* C_* */
    unsigned char variability;       /* V_* */
    unsigned char bounds;            /* B_* bits: which of min, max apply */
    unsigned int slot;               /* index into ModelData.real, .ints or .strings */
    double min, max;
    const char *name;
} VariableInfo;

extern const VariableInfo VARIABLES[N_VARIABLES];

extern const double FLOAT64_START[N_FLOAT64_SLOTS];
extern const int INT_START[N_INT_SLOTS];
extern const char *const STRING_START[N_STRING_SLOTS];
extern const char *const SHIPPED_SKIS[N_SHIPPED_SKIS];     /* resources/<name>.json */

/* a function pointer of any type (ISO C converts between function pointer types only) */
typedef void (*anyFunction)(void);

/* where messages go: the version file's emit calls the host's logger (its own type) */
typedef struct LogTarget {
    void (*emit)(const struct LogTarget *target, Status status, const char *category,
                 const char *message);
    anyFunction logger;              /* the host's logger, or NULL */
    void *environment;               /* fmi2 componentEnvironment / fmi3 instanceEnvironment */
    const char *instanceName;
} LogTarget;

typedef void *(*allocateMemoryType)(size_t nobj, size_t size);
typedef void (*freeMemoryType)(void *obj);

typedef struct ModelInstance {
    char *instanceName;
    char *resourcePath;              /* native directory path ending in a separator, or NULL */
    InterfaceType type;
    unsigned int nVariables;         /* value references 0 .. nVariables-1 exist (see setup) */
    bool eventModeUsed;              /* FMI 3 Co-Simulation: initialization ends in event mode */
    ModelState state;
    double startTime, stopTime, time;

    LogTarget log;
    allocateMemoryType allocateMemory;
    freeMemoryType freeMemory;
    bool logEvents, logWarnings;     /* errors are always logged, also with logging off */

    bool isDirtyValues;              /* inputs or parameters changed since calculateValues */
    ModelData modelData;
    ModelPhysics physics;
    ModelDiscrete discrete;
} ModelInstance;

/* what a version file passes to createModelInstance */
typedef struct {
    LogTarget log;                   /* instanceName is taken from below */
    allocateMemoryType allocateMemory;  /* NULL: calloc / free */
    freeMemoryType freeMemory;
    const char *instanceName, *instantiationToken;
    const char *resourcePath;        /* native directory path, with or without a separator at
                                        the end (the FMI 2 file URI already converted) */
    bool loggingOn;
    InterfaceType type;
    /* N_VARIABLES, or vr_time for FMI 2.0: its model description has no independent variable
     * (FMI Library, which libcosim uses, logs an error for one without a start value), and
     * the time is the table's last value reference */
    unsigned int nVariables;
} InstanceSetup;

/* shorthand of model.c: the model's data */
#define M(v) (comp->modelData.v)

/* ------------------------------------------------------------ cosimulation.c (shared, once) */
ModelInstance *createModelInstance(const InstanceSetup *setup);
void freeModelInstance(ModelInstance *comp);
Status reset(ModelInstance *comp);
Status setDebugLogging(ModelInstance *comp, const char *f, bool loggingOn, size_t nCategories,
                       const char *const categories[]);

void logError(ModelInstance *comp, const char *message, ...) PRINTF_FORMAT(2, 3);
void logWarning(ModelInstance *comp, const char *message, ...) PRINTF_FORMAT(2, 3);
void logEvent(ModelInstance *comp, const char *message, ...) PRINTF_FORMAT(2, 3);
const char *formatNumber(char *buf, size_t size, double x);

/* false (and an Error logged) if the mode is not one of `allowed` */
bool allowedState(ModelInstance *comp, int allowed, const char *f);
/* false (and an Error logged) if the instance is not of the interface `type` */
bool allowedInterface(ModelInstance *comp, InterfaceType type, const char *f);
/* an Error of function f: log, enter ErrorState, return Error */
Status failWith(ModelInstance *comp, const char *f, const char *message, ...)
    PRINTF_FORMAT(3, 4);
const char *stateName(ModelState state);

/* get/set by value reference with the checks of the variable table (type, causality and mode,
 * finite, bounds; all or nothing); typeMask: which T_* bits the caller's type carries */
Status getFloat64Values(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                        double value[]);
Status setFloat64Values(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                        const double value[]);
Status getIntValues(ModelInstance *comp, const char *f, int typeMask, const unsigned int vr[],
                    size_t nvr, int value[]);
Status setIntValues(ModelInstance *comp, const char *f, int typeMask, const unsigned int vr[],
                    size_t nvr, const int value[]);
Status getStringValues(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                       const char *value[]);
Status setStringValues(ModelInstance *comp, const char *f, const unsigned int vr[], size_t nvr,
                       const char *const value[]);
/* an Error naming the first variable for a type this FMU has none of (e.g. fmi3GetFloat32) */
Status noVariablesOfType(ModelInstance *comp, const char *f, const char *typeName,
                         const unsigned int vr[], size_t nvr);

/* the start of initialization: the model's discrete state is cleared */
Status enterInitialization(ModelInstance *comp);
Status exitInitialization(ModelInstance *comp, const char *f);
/* A step: the outputs of the current inputs are no longer needed, the discrete state advances by
 * the current inputs (the poses given for currentCommunicationPoint), the time by the step. */
Status doStep(ModelInstance *comp, const char *f, double currentCommunicationPoint,
              double communicationStepSize);
/* Model Exchange: the integrator's step is accepted; the discrete state advances by the current
 * inputs (the poses at the step's end) */
Status completedIntegratorStep(ModelInstance *comp);
/* the derivatives' checks and the hook getDirectionalDerivative; without
 * PROVIDES_DIRECTIONAL_DERIVATIVE (config.h) an Error */
Status directionalDerivative(ModelInstance *comp, const char *f, const unsigned int unknowns[],
                             size_t nUnknowns, const unsigned int knowns[], size_t nKnowns,
                             const double seed[], double sensitivity[]);

/* FMU state: one block allocated with the instance's allocator (the discrete state's bytes
 * after ModelData) */
Status getFMUState(ModelInstance *comp, const char *f, void **state);
Status setFMUState(ModelInstance *comp, const void *state);
Status freeFMUState(ModelInstance *comp, void **state);
Status serializedFMUStateSize(ModelInstance *comp, const char *f, const void *state,
                              size_t *size);
Status serializeFMUState(ModelInstance *comp, const void *state, unsigned char *buf,
                         size_t size);
Status deserializeFMUState(ModelInstance *comp, const char *f, const unsigned char *buf,
                           size_t size, void **state);

/* ----------------------------------------------------------------- storage.c (shared, once) */
void setStartValues(ModelInstance *comp);
/* the outputs from the inputs and parameters (loads the skis and builds the kernel's model
 * when they changed); an Error is logged with its message */
Status calculateValues(ModelInstance *comp);
/* Float64 values by value reference, many at once (a call moves every pose or load: one
 * call, not one per value); the references are checked already */
void getFloat64(ModelInstance *comp, const unsigned int vr[], size_t nvr, double value[]);
void setFloat64(ModelInstance *comp, const unsigned int vr[], size_t nvr, const double value[]);
int getInt(ModelInstance *comp, unsigned int vr);
void setInt(ModelInstance *comp, unsigned int vr, int value);
const char *getString(ModelInstance *comp, unsigned int vr);
/* value is shorter than STRING_MAX_LEN (checked by the caller) */
void setString(ModelInstance *comp, unsigned int vr, const char *value);

/* ------------------------------------------------------------------------ model.c (hooks) */
/* the start values were just set (a new instance, a reset); a String variable changed */
void startValuesSet(ModelInstance *comp);
void stringChanged(ModelInstance *comp, unsigned int vr);
void freeModelPhysics(ModelInstance *comp);
/* The discrete state (ModelDiscrete, config.h): whether the model has one now (the parameter
 * memory is 1); advance it by the current inputs, once per accepted step (the outputs are then
 * out of date; an Error is logged with its message); forget it (freed: a fresh instance's);
 * its bytes for an FMU state (0: none, an empty one), a copy into dest of that many bytes, its
 * restoration from such a copy (size 0: forget), and the check of a copy's bytes */
bool hasDiscreteState(ModelInstance *comp);
Status advanceDiscreteState(ModelInstance *comp);
void clearDiscreteState(ModelInstance *comp);
size_t discreteStateSize(ModelInstance *comp);
void saveDiscreteState(ModelInstance *comp, void *dest);
Status restoreDiscreteState(ModelInstance *comp, const void *src, size_t size);
bool validDiscreteState(void *src, size_t size);
#ifdef MODEL_STEP
/* a model with dynamics (config.h: MODEL_STEP): one co-simulation step of size h from time t
 * with the inputs held; OK, Discard (the step failed; message logged) or Error */
Status stepModel(ModelInstance *comp, double t, double h);
/* after setFMUState restored the discrete state and copied ModelData: what the model builds
 * from both */
Status restoredModelData(ModelInstance *comp);
#endif
#ifdef PROVIDES_DIRECTIONAL_DERIVATIVE
/* the partial derivatives of Float64 outputs (unknowns) along a direction of Float64 inputs
 * (knowns, seed); value references already checked */
Status getDirectionalDerivative(ModelInstance *comp, const unsigned int unknowns[],
                                size_t nUnknowns, const unsigned int knowns[], size_t nKnowns,
                                const double seed[], double sensitivity[]);
#endif

#endif /* MODEL_H */
