/*
 * ski-fmu FMI 2.0 co-simulation guard.
 *
 * This library is binaries/linux64/<modelIdentifier>.so of a guarded FMU.  pythonfmu's library
 * (libpythonfmu-export.so) sits next to it as <modelIdentifier>_pythonfmu.so; the guard dlopen()s it
 * (RTLD_NOW | RTLD_LOCAL) at the first fmi2Instantiate and forwards to it.  The guard
 *
 *   - keeps the FMI 2.0 co-simulation state machine per instance and refuses calls that are not
 *     allowed in the current state (fmi2Error with a message);
 *   - checks every value a host sets against the generated variable table (skifmu_vars.h: type,
 *     causality, variability, min/max, finiteness) and refuses bad values with fmi2Error and a message
 *     naming the variable, WITHOUT forwarding them to Python;
 *   - moves Real values between the host and a shared block (see skifmu_block below, and
 *     fmu_src/guard/attach.py) without calling Python; only an fmi2GetReal of a direct-feedthrough
 *     output after an input changed calls pythonfmu's fmi2GetReal (one value) so that the Python
 *     side recomputes its outputs into the block;
 *   - calls the slave's native step (a C function the slave hands over in the block, Block.set_step)
 *     in fmi2DoStep instead of pythonfmu's, when there is one: then a step runs no Python;
 *   - reports errors the Python side writes into the block (Block.fail) as fmi2Error/fmi2Discard
 *     through the host's logger, whether logging is on or not;
 *   - never dereferences NULL or out-of-range arguments, and refuses every call except
 *     fmi2FreeInstance after pythonfmu returned fmi2Fatal (the Python object is dead then);
 *   - hands pythonfmu its own copy of the host's callback functions, which lives as long as the
 *     instance (FMPy's container passes a struct that does not outlive fmi2Instantiate).
 *
 * Build: fmu_src/guard/build.py (gcc -shared -fPIC -O2 -std=c11 -Wall -Wextra -Werror
 *        -fvisibility=hidden -I<dir of skifmu_vars.h> -I<this dir> guard.c -ldl -lpthread).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define SKIFMU_EXPORT __attribute__((visibility("default")))

/* ---- variable table (codes shared with build.py) ------------------------------------------- */
enum { T_REAL = 1, T_INTEGER = 2, T_ENUMERATION = 3, T_BOOLEAN = 4, T_STRING = 5 };
enum { C_PARAMETER = 1, C_CALCULATED_PARAMETER = 2, C_INPUT = 3, C_OUTPUT = 4, C_LOCAL = 5, C_INDEPENDENT = 6 };
enum { V_CONSTANT = 1, V_FIXED = 2, V_TUNABLE = 3, V_DISCRETE = 4, V_CONTINUOUS = 5 };

typedef struct {
    unsigned char type, causality, variability;
    unsigned char has_min, min_exclusive, has_max, feedthrough;
    double min, max;
    const char* name;
} skifmu_var;

#include "skifmu_vars.h" /* generated: SKIFMU_N_VARS, SKIFMU_TABLE_ID, skifmu_vars[] */

/* ---- the block shared with the Python side (attach.py mirrors this layout) ------------------- */
#define SKIFMU_BLOCK_MAGIC 0x42474B53u /* "SKGB" in memory order */
#define SKIFMU_BLOCK_VERSION 2u
#define SKIFMU_MESSAGE_SIZE 4096
enum { BLOCK_OK = 0, BLOCK_ERROR = 1, BLOCK_DISCARD = 2 };

/* A slave's native doStep (the hook): 0 done, 1 the step failed (fmi2Discard), 2 an error
 * (fmi2Error), with the message written into msg. It reads its inputs from and writes its outputs
 * into the block's real[] like the Python do_step, so the guard calls it instead of pythonfmu's
 * fmi2DoStep and a step costs no Python at all (about 20 us a call through pythonfmu, measured,
 * against steps of a few tens of us). */
typedef int (*skifmu_step_fn)(void* ctx, double t, double h, char* msg, size_t msg_size);

typedef struct {
    uint32_t magic;
    uint32_t version;
    uint32_t n_vars;
    int32_t error;       /* 0 none, 1 fmi2Error, 2 fmi2Discard: set by Block.fail, cleared by the guard */
    skifmu_step_fn step; /* the slave's native step, or NULL: set by Block.set_step, cleared at reset */
    void* step_ctx;      /* its first argument */
    char message[SKIFMU_MESSAGE_SIZE];
    double real[];       /* indexed by value reference; non-Real slots unused */
} skifmu_block;

_Static_assert(offsetof(skifmu_block, step) == 16 && offsetof(skifmu_block, step_ctx) == 24,
               "block layout");
_Static_assert(offsetof(skifmu_block, real) == 32 + SKIFMU_MESSAGE_SIZE, "block layout");

/* ---- instance ---------------------------------------------------------------------------------- */
#define GUARD_MAGIC 0x53474955u
#define STATE_MAGIC 0x53475354u

typedef enum {
    M_INSTANTIATED = 0,
    M_INIT,        /* initialization mode */
    M_STEP,        /* slave initialized / step complete */
    M_STEP_FAILED, /* fmi2DoStep returned fmi2Discard */
    M_TERMINATED,
    M_ERROR,
    M_FATAL
} guard_mode;

#define B(m) (1u << (m))
#define ANY_LIVE (B(M_INSTANTIATED) | B(M_INIT) | B(M_STEP) | B(M_STEP_FAILED) | B(M_TERMINATED) | B(M_ERROR))

static const char* const MODE_NAME[] = {"instantiated state", "initialization mode", "step mode",
                                        "step-failed state", "terminated state", "error state",
                                        "fatal state"};

typedef struct {
    uint32_t magic;
    fmi2Component inner;
    guard_mode mode;
    int dirty; /* an input/parameter changed since the Python side last computed its outputs */
    double last_time; /* end of the last successful doStep (fmi2LastSuccessfulTime), or the start */
    char* name;
    fmi2CallbackFunctions* cb; /* our copy, also handed to pythonfmu */
    skifmu_block* block;
} guard_t;

typedef struct {
    uint32_t magic;
    fmi2FMUstate inner;
    guard_mode mode;
    int dirty;
    double last_time;
} guard_state_t;

/* ---- the inner (pythonfmu) library ------------------------------------------------------------ */
static struct {
    fmi2InstantiateTYPE* Instantiate;
    fmi2FreeInstanceTYPE* FreeInstance;
    fmi2SetDebugLoggingTYPE* SetDebugLogging;
    fmi2SetupExperimentTYPE* SetupExperiment;
    fmi2EnterInitializationModeTYPE* EnterInitializationMode;
    fmi2ExitInitializationModeTYPE* ExitInitializationMode;
    fmi2TerminateTYPE* Terminate;
    fmi2ResetTYPE* Reset;
    fmi2GetRealTYPE* GetReal;
    fmi2GetIntegerTYPE* GetInteger;
    fmi2GetBooleanTYPE* GetBoolean;
    fmi2GetStringTYPE* GetString;
    fmi2SetIntegerTYPE* SetInteger;
    fmi2SetBooleanTYPE* SetBoolean;
    fmi2SetStringTYPE* SetString;
    fmi2GetFMUstateTYPE* GetFMUstate;
    fmi2SetFMUstateTYPE* SetFMUstate;
    fmi2FreeFMUstateTYPE* FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE* SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE* SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE* DeSerializeFMUstate;
    fmi2DoStepTYPE* DoStep;
    fmi2GetRealStatusTYPE* GetRealStatus;
    fmi2GetBooleanStatusTYPE* GetBooleanStatus;
} F;

static pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
static void* g_inner_handle = NULL;
static char g_inner_path[PATH_MAX + 32] = "";
static char g_load_error[2 * PATH_MAX + 512] = "";
static int g_load_tried = 0;
static int g_live_instances = 0;
/* the block of the instance being instantiated/reset right now (under g_lock) */
static skifmu_block* volatile g_pending = NULL;
static volatile int g_taken = 0;

/* Where is <modelIdentifier>_pythonfmu.so?  Computed at load time: the host may load us by a
 * relative path and change its working directory afterwards (FMPy chdir()s around the dlopen). */
__attribute__((constructor)) static void guard_on_load(void)
{
    Dl_info info;
    char resolved[PATH_MAX];
    if (!dladdr((void*)&guard_on_load, &info) || !info.dli_fname) {
        snprintf(g_load_error, sizeof g_load_error, "dladdr() cannot tell where the guard library is");
        return;
    }
    const char* path = realpath(info.dli_fname, resolved) ? resolved : info.dli_fname;
    size_t n = strlen(path);
    if (n < 3 || strcmp(path + n - 3, ".so") != 0 || n + 16 >= sizeof g_inner_path) {
        snprintf(g_load_error, sizeof g_load_error, "unexpected guard library name %s", path);
        return;
    }
    memcpy(g_inner_path, path, n - 3);
    strcpy(g_inner_path + n - 3, "_pythonfmu.so");
}

__attribute__((destructor)) static void guard_on_unload(void)
{
    if (g_inner_handle && g_live_instances == 0) {
        dlclose(g_inner_handle);
        g_inner_handle = NULL;
    }
}

/* call with g_lock held */
static int load_inner(void)
{
    if (g_inner_handle)
        return 1;
    if (g_load_tried)
        return 0;
    g_load_tried = 1;
    if (!g_inner_path[0])
        return 0; /* g_load_error set by the constructor */
    void* h = dlopen(g_inner_path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char* e = dlerror();
        snprintf(g_load_error, sizeof g_load_error, "cannot load pythonfmu's library %s: %s", g_inner_path,
                 e ? e : "unknown error");
        return 0;
    }
#define LOAD(field, sym)                                                                                 \
    do {                                                                                                 \
        *(void**)(&F.field) = dlsym(h, sym);                                                             \
        if (!F.field) {                                                                                  \
            snprintf(g_load_error, sizeof g_load_error, "%s has no %s", g_inner_path, sym);              \
            dlclose(h);                                                                                  \
            return 0;                                                                                    \
        }                                                                                                \
    } while (0)
    LOAD(Instantiate, "fmi2Instantiate");
    LOAD(FreeInstance, "fmi2FreeInstance");
    LOAD(SetDebugLogging, "fmi2SetDebugLogging");
    LOAD(SetupExperiment, "fmi2SetupExperiment");
    LOAD(EnterInitializationMode, "fmi2EnterInitializationMode");
    LOAD(ExitInitializationMode, "fmi2ExitInitializationMode");
    LOAD(Terminate, "fmi2Terminate");
    LOAD(Reset, "fmi2Reset");
    LOAD(GetReal, "fmi2GetReal");
    LOAD(GetInteger, "fmi2GetInteger");
    LOAD(GetBoolean, "fmi2GetBoolean");
    LOAD(GetString, "fmi2GetString");
    LOAD(SetInteger, "fmi2SetInteger");
    LOAD(SetBoolean, "fmi2SetBoolean");
    LOAD(SetString, "fmi2SetString");
    LOAD(GetFMUstate, "fmi2GetFMUstate");
    LOAD(SetFMUstate, "fmi2SetFMUstate");
    LOAD(FreeFMUstate, "fmi2FreeFMUstate");
    LOAD(SerializedFMUstateSize, "fmi2SerializedFMUstateSize");
    LOAD(SerializeFMUstate, "fmi2SerializeFMUstate");
    LOAD(DeSerializeFMUstate, "fmi2DeSerializeFMUstate");
    LOAD(DoStep, "fmi2DoStep");
    LOAD(GetRealStatus, "fmi2GetRealStatus");
    LOAD(GetBooleanStatus, "fmi2GetBooleanStatus");
#undef LOAD
    g_inner_handle = h;
    return 1;
}

/* Returns the shared block of the instance being instantiated (or reset) right now, NULL outside
 * of fmi2Instantiate/fmi2Reset.  Called by fmu_src/guard/attach.py from the slave's __init__. */
SKIFMU_EXPORT void* skifmu_guard_pending_block(void) { return g_pending; }

/* attach.py confirms that the Python slave uses the block (after checking its layout); without the
 * confirmation the guard refuses the instance, since the host's Real values would go nowhere. */
SKIFMU_EXPORT int skifmu_guard_confirm(void* block)
{
    if (!block || block != g_pending)
        return 0;
    g_taken = 1;
    return 1;
}

/* ---- logging ---------------------------------------------------------------------------------- */
static void noop_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    (void)env;
    (void)name;
    (void)status;
    (void)category;
    (void)message;
}

static const char* category_of(fmi2Status s)
{
    switch (s) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* The logger's message is a printf format (FMI 2.0): pass the text as the format with '%' doubled,
 * and no arguments, so that hosts that format it and hosts that do not both work. */
static void emit(guard_t* g, fmi2Status s, const char* message)
{
    if (!g || !g->cb || !g->cb->logger)
        return;
    char buf[2 * SKIFMU_MESSAGE_SIZE];
    size_t j = 0;
    for (const char* p = message; *p && j + 2 < sizeof buf; p++) {
        if (*p == '%')
            buf[j++] = '%';
        buf[j++] = *p;
    }
    buf[j] = '\0';
    g->cb->logger(g->cb->componentEnvironment, g->name, s, category_of(s), buf);
}

__attribute__((format(printf, 3, 4))) static void glog(guard_t* g, fmi2Status s, const char* fmt, ...)
{
    char buf[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(g, s, buf);
}

/* shortest %g that round-trips */
static const char* num(char* buf, size_t n, double x)
{
    if (isnan(x))
        snprintf(buf, n, "nan");
    else if (isinf(x))
        snprintf(buf, n, x > 0 ? "inf" : "-inf");
    else {
        snprintf(buf, n, "%.15g", x);
        if (strtod(buf, NULL) != x)
            snprintf(buf, n, "%.17g", x);
    }
    return buf;
}

/* enter the error state (kept if already error/fatal) and return fmi2Error */
static fmi2Status fail_error(guard_t* g)
{
    if (g->mode != M_FATAL)
        g->mode = M_ERROR;
    return fmi2Error;
}

/* After each forwarded call: report what the Python side put into the block, fold it into the
 * status and update the mode. */
static fmi2Status after(guard_t* g, const char* fn, fmi2Status st)
{
    skifmu_block* b = g->block;
    int err = b->error;
    if (err) {
        b->message[SKIFMU_MESSAGE_SIZE - 1] = '\0';
        fmi2Status s = err == BLOCK_DISCARD ? fmi2Discard : fmi2Error;
        emit(g, s, b->message[0] ? b->message : "the Python side reported an error without a message");
        b->error = BLOCK_OK;
        b->message[0] = '\0';
        if (s > st)
            st = s;
    }
    if (st == fmi2Fatal) {
        glog(g, fmi2Fatal,
             "%s: pythonfmu returned fmi2Fatal (an exception escaped from the Python slave; its text is only "
             "logged when the instance was created with loggingOn); the instance can only be freed",
             fn);
        g->mode = M_FATAL;
    } else if (st == fmi2Error) {
        fail_error(g);
    } else if (st > fmi2Fatal || st < fmi2OK) {
        glog(g, fmi2Fatal, "%s: pythonfmu returned the illegal status %d", fn, (int)st);
        g->mode = M_FATAL;
        st = fmi2Fatal;
    }
    return st;
}

static guard_t* get_guard(fmi2Component c)
{
    guard_t* g = (guard_t*)c;
    if (!g || g->magic != GUARD_MAGIC)
        return NULL;
    return g;
}

/* Is fn allowed in the current mode?  Logs and returns 0 if not. */
static int allowed(guard_t* g, const char* fn, unsigned mask)
{
    if (mask & B(g->mode))
        return 1;
    if (g->mode == M_FATAL)
        glog(g, fmi2Error, "%s is not allowed: pythonfmu returned fmi2Fatal before, only fmi2FreeInstance is", fn);
    else if (g->mode == M_ERROR)
        glog(g, fmi2Error,
             "%s is not allowed in the error state (after an fmi2Error only fmi2Reset, fmi2FreeInstance, "
             "fmi2Terminate, fmi2SetFMUstate and the getters are)",
             fn);
    else
        glog(g, fmi2Error, "%s is not allowed in %s", fn, MODE_NAME[g->mode]);
    return 0;
}

#define GUARD(fn, mask)                                                                                  \
    guard_t* g = get_guard(c);                                                                           \
    if (!g)                                                                                              \
        return fmi2Error;                                                                                \
    if (!allowed(g, fn, mask))                                                                           \
        return fail_error(g);

/* ---- value checks ----------------------------------------------------------------------------- */
static const char* type_name(int t)
{
    switch (t) {
    case T_REAL: return "Real";
    case T_INTEGER: return "Integer";
    case T_ENUMERATION: return "Enumeration";
    case T_BOOLEAN: return "Boolean";
    case T_STRING: return "String";
    default: return "unknown-type";
    }
}

static const char* causality_name(int c)
{
    switch (c) {
    case C_PARAMETER: return "parameter";
    case C_CALCULATED_PARAMETER: return "calculated parameter";
    case C_INPUT: return "input";
    case C_OUTPUT: return "output";
    case C_LOCAL: return "local variable";
    case C_INDEPENDENT: return "independent variable";
    default: return "variable";
    }
}

/* Common argument checks of the get/set functions: array pointers and value references/types.
 * want1/want2: accepted type codes. */
static int check_refs(guard_t* g, const char* fn, const fmi2ValueReference vr[], size_t nvr, const void* values,
                      int want1, int want2)
{
    if (nvr == 0)
        return 1;
    if (!vr || !values) {
        glog(g, fmi2Error, "%s: nvr = %zu but the %s array is NULL", fn, nvr, !vr ? "value reference" : "value");
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (r >= (fmi2ValueReference)SKIFMU_N_VARS) {
            glog(g, fmi2Error, "%s: unknown value reference %u (vr[%zu]; the FMU has %d variables)", fn, r, i,
                 (int)SKIFMU_N_VARS);
            return 0;
        }
        int t = skifmu_vars[r].type;
        if (t != want1 && t != want2) {
            glog(g, fmi2Error, "%s: %s (value reference %u) is a%s %s variable", fn, skifmu_vars[r].name, r,
                 t == T_INTEGER || t == T_ENUMERATION ? "n" : "", type_name(t));
            return 0;
        }
    }
    return 1;
}

/* May the variable be set in the current mode (FMI 2.0 co-simulation, section 4.2.4)? */
static int check_settable(guard_t* g, const char* fn, const skifmu_var* v)
{
    int c = v->causality;
    if (c == C_OUTPUT) {
        glog(g, fmi2Error, "%s: %s is an output and cannot be set", fn, v->name);
        return 0;
    }
    if (c != C_INPUT && c != C_PARAMETER) {
        glog(g, fmi2Error, "%s: %s is a %s and cannot be set", fn, v->name, causality_name(c));
        return 0;
    }
    if (v->variability == V_CONSTANT) {
        glog(g, fmi2Error, "%s: %s is a constant and cannot be set", fn, v->name);
        return 0;
    }
    switch (g->mode) {
    case M_INSTANTIATED:
    case M_INIT: return 1;
    case M_STEP:
        if (c == C_INPUT || v->variability == V_TUNABLE)
            return 1;
        glog(g, fmi2Error, "%s: fixed parameter %s cannot be set in step mode (only before fmi2ExitInitializationMode)",
             fn, v->name);
        return 0;
    default:
        glog(g, fmi2Error, "%s: %s %s cannot be set in %s", fn,
             c == C_INPUT ? "input" : v->variability == V_TUNABLE ? "tunable parameter" : "fixed parameter",
             v->name, MODE_NAME[g->mode]);
        return 0;
    }
}

static int check_range(guard_t* g, const char* fn, const skifmu_var* v, double x)
{
    char a[40], b[40];
    if (v->has_min && (v->min_exclusive ? !(x > v->min) : x < v->min)) {
        glog(g, fmi2Error, "%s: %s = %s is below its minimum %s%s", fn, v->name, num(a, sizeof a, x),
             num(b, sizeof b, v->min), v->min_exclusive ? " (exclusive)" : "");
        return 0;
    }
    if (v->has_max && x > v->max) {
        glog(g, fmi2Error, "%s: %s = %s is above its maximum %s", fn, v->name, num(a, sizeof a, x),
             num(b, sizeof b, v->max));
        return 0;
    }
    return 1;
}

/* ---- inquiry ---------------------------------------------------------------------------------- */
SKIFMU_EXPORT const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
SKIFMU_EXPORT const char* fmi2GetVersion(void) { return fmi2Version; }

/* ---- creation and destruction ----------------------------------------------------------------- */
static void destroy(guard_t* g)
{
    if (!g)
        return;
    g->magic = 0;
    free(g->block);
    free(g->name);
    free(g->cb);
    free(g);
}

SKIFMU_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                            fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                            fmi2Boolean visible, fmi2Boolean loggingOn)
{
    guard_t* g = calloc(1, sizeof *g);
    if (!g)
        return NULL;
    g->magic = GUARD_MAGIC;
    g->name = strdup(instanceName ? instanceName : "");
    g->cb = calloc(1, sizeof *g->cb);
    if (!g->name || !g->cb) {
        destroy(g);
        return NULL;
    }
    if (functions)
        *g->cb = *functions;
    if (!g->cb->logger)
        g->cb->logger = noop_logger;

    if (!instanceName || !instanceName[0]) {
        glog(g, fmi2Error, "fmi2Instantiate: instanceName is NULL or empty");
        destroy(g);
        return NULL;
    }
    if (!functions) {
        destroy(g); /* cannot even log */
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        glog(g, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only (fmuType = %d)", (int)fmuType);
        destroy(g);
        return NULL;
    }
    if (!fmuResourceLocation || !fmuResourceLocation[0]) {
        glog(g, fmi2Error, "fmi2Instantiate: fmuResourceLocation is NULL or empty");
        destroy(g);
        return NULL;
    }
    g->block = calloc(1, sizeof(skifmu_block) + (SKIFMU_N_VARS > 0 ? SKIFMU_N_VARS : 1) * sizeof(double));
    if (!g->block) {
        glog(g, fmi2Error, "fmi2Instantiate: out of memory");
        destroy(g);
        return NULL;
    }
    g->block->magic = SKIFMU_BLOCK_MAGIC;
    g->block->version = SKIFMU_BLOCK_VERSION;
    g->block->n_vars = SKIFMU_N_VARS;

    pthread_mutex_lock(&g_lock);
    if (!load_inner()) {
        char err[sizeof g_load_error];
        memcpy(err, g_load_error, sizeof err);
        pthread_mutex_unlock(&g_lock);
        glog(g, fmi2Fatal, "fmi2Instantiate: %s", err);
        destroy(g);
        return NULL;
    }
    g_pending = g->block;
    g_taken = 0;
    g->inner = F.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, g->cb, visible, loggingOn);
    int taken = g_taken;
    g_pending = NULL;
    if (g->inner)
        g_live_instances++;
    pthread_mutex_unlock(&g_lock);

    if (g->block->error) {
        after(g, "fmi2Instantiate", fmi2Error);
        if (g->inner)
            fmi2FreeInstance(g);
        else
            destroy(g);
        return NULL;
    }
    if (!g->inner) {
        glog(g, fmi2Error,
             "fmi2Instantiate: pythonfmu's fmi2Instantiate failed (the Python slave could not be created; "
             "pythonfmu logs why only when loggingOn is true)");
        destroy(g);
        return NULL;
    }
    if (!taken) {
        glog(g, fmi2Error,
             "fmi2Instantiate: the Python slave did not attach to the guard's shared block (it did not call "
             "fmu_src.guard.attach, or the guard and attach.py are from different versions); the guarded FMU "
             "cannot work without it");
        fmi2FreeInstance(g);
        return NULL;
    }
    g->mode = M_INSTANTIATED;
    g->dirty = 1;
    return g;
}

SKIFMU_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    guard_t* g = get_guard(c);
    if (!g)
        return;
    if (g->inner) {
        /* After fmi2Fatal pythonfmu 0.7 has already Py_XDECREF'd the slave's class, instance and log
         * queue (handle_py_exception -> cleanPyObject, without clearing the pointers); its
         * fmi2FreeInstance would decrement them a second time and corrupt the interpreter (a segfault
         * at a later garbage collection).  So a dead instance's pythonfmu component is leaked. */
        if (g->mode != M_FATAL)
            F.FreeInstance(g->inner);
        g->inner = NULL;
        pthread_mutex_lock(&g_lock);
        g_live_instances--;
        pthread_mutex_unlock(&g_lock);
    }
    destroy(g);
}

SKIFMU_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                             const fmi2String categories[])
{
    GUARD("fmi2SetDebugLogging", ANY_LIVE)
    if (nCategories > 0) {
        if (!categories) {
            glog(g, fmi2Error, "fmi2SetDebugLogging: nCategories = %zu but categories is NULL", nCategories);
            return fail_error(g);
        }
        for (size_t i = 0; i < nCategories; i++)
            if (!categories[i]) {
                glog(g, fmi2Error, "fmi2SetDebugLogging: categories[%zu] is NULL", i);
                return fail_error(g);
            }
    }
    return after(g, "fmi2SetDebugLogging", F.SetDebugLogging(g->inner, loggingOn, nCategories, categories));
}

/* ---- initialisation, termination, reset --------------------------------------------------------- */
SKIFMU_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                             fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    GUARD("fmi2SetupExperiment", B(M_INSTANTIATED))
    char a[40], b[40];
    if (!isfinite(startTime)) {
        glog(g, fmi2Error, "fmi2SetupExperiment: startTime = %s is not finite", num(a, sizeof a, startTime));
        return fail_error(g);
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        glog(g, fmi2Error, "fmi2SetupExperiment: stopTime = %s is before startTime = %s", num(a, sizeof a, stopTime),
             num(b, sizeof b, startTime));
        return fail_error(g);
    }
    if (toleranceDefined && !(tolerance > 0 && isfinite(tolerance))) {
        glog(g, fmi2Error, "fmi2SetupExperiment: tolerance = %s is not a positive number", num(a, sizeof a, tolerance));
        return fail_error(g);
    }
    g->last_time = startTime;
    return after(g, "fmi2SetupExperiment",
                 F.SetupExperiment(g->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime));
}

SKIFMU_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    GUARD("fmi2EnterInitializationMode", B(M_INSTANTIATED))
    fmi2Status st = after(g, "fmi2EnterInitializationMode", F.EnterInitializationMode(g->inner));
    if (st <= fmi2Warning)
        g->mode = M_INIT;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    GUARD("fmi2ExitInitializationMode", B(M_INIT))
    fmi2Status st = after(g, "fmi2ExitInitializationMode", F.ExitInitializationMode(g->inner));
    if (st <= fmi2Warning)
        g->mode = M_STEP;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    GUARD("fmi2Terminate", B(M_INIT) | B(M_STEP) | B(M_STEP_FAILED) | B(M_ERROR))
    fmi2Status st = after(g, "fmi2Terminate", F.Terminate(g->inner));
    if (st <= fmi2Discard)
        g->mode = M_TERMINATED;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    GUARD("fmi2Reset", ANY_LIVE)
    g->block->error = BLOCK_OK;
    g->block->message[0] = '\0';
    /* the hook's context belongs to the Python object pythonfmu is about to replace */
    g->block->step = NULL;
    g->block->step_ctx = NULL;
    g->last_time = 0.0;
    pthread_mutex_lock(&g_lock);
    g_pending = g->block; /* pythonfmu re-creates the Python object, which re-attaches */
    g_taken = 0;
    fmi2Status st = F.Reset(g->inner);
    int taken = g_taken;
    g_pending = NULL;
    pthread_mutex_unlock(&g_lock);
    g->mode = M_INSTANTIATED; /* before after(), which may move it to error/fatal */
    g->dirty = 1;
    st = after(g, "fmi2Reset", st);
    if (st <= fmi2Warning && !taken) {
        glog(g, fmi2Error, "fmi2Reset: the re-created Python slave did not attach to the guard's shared block");
        st = fail_error(g);
    }
    return st;
}

/* ---- Real: straight from/to the shared block ---------------------------------------------------- */
SKIFMU_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2Real value[])
{
    static const char fn[] = "fmi2SetReal";
    GUARD(fn, B(M_INSTANTIATED) | B(M_INIT) | B(M_STEP) | B(M_STEP_FAILED) | B(M_TERMINATED))
    if (!check_refs(g, fn, vr, nvr, value, T_REAL, T_REAL))
        return fail_error(g);
    char a[40];
    for (size_t i = 0; i < nvr; i++) { /* check everything first: all or nothing is set */
        const skifmu_var* v = &skifmu_vars[vr[i]];
        if (!check_settable(g, fn, v))
            return fail_error(g);
        if (!isfinite(value[i])) {
            glog(g, fmi2Error, "%s: %s = %s is not finite", fn, v->name, num(a, sizeof a, value[i]));
            return fail_error(g);
        }
        if ((v->has_min || v->has_max) && !check_range(g, fn, v, value[i]))
            return fail_error(g);
    }
    double* real = g->block->real;
    for (size_t i = 0; i < nvr; i++)
        real[vr[i]] = value[i];
    if (nvr)
        g->dirty = 1;
    return fmi2OK;
}

SKIFMU_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    static const char fn[] = "fmi2GetReal";
    GUARD(fn, ANY_LIVE)
    if (!check_refs(g, fn, vr, nvr, value, T_REAL, T_REAL))
        return fail_error(g);
    if (g->dirty && (g->mode == M_INIT || g->mode == M_STEP)) {
        for (size_t i = 0; i < nvr; i++) {
            if (skifmu_vars[vr[i]].feedthrough) {
                /* direct feedthrough: the Python side recomputes its outputs into the block */
                fmi2ValueReference r = vr[i];
                fmi2Real tmp = 0.0;
                fmi2Status st = after(g, fn, F.GetReal(g->inner, &r, 1, &tmp));
                if (st > fmi2Warning)
                    return st;
                g->dirty = 0;
                break;
            }
        }
    }
    const double* real = g->block->real;
    for (size_t i = 0; i < nvr; i++)
        value[i] = real[vr[i]];
    return fmi2OK;
}

/* ---- Integer / Enumeration / Boolean / String: checked, then forwarded to pythonfmu -------------- */
SKIFMU_EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer value[])
{
    static const char fn[] = "fmi2SetInteger";
    GUARD(fn, B(M_INSTANTIATED) | B(M_INIT) | B(M_STEP) | B(M_STEP_FAILED) | B(M_TERMINATED))
    if (!check_refs(g, fn, vr, nvr, value, T_INTEGER, T_ENUMERATION))
        return fail_error(g);
    if (nvr == 0)
        return fmi2OK;
    for (size_t i = 0; i < nvr; i++) {
        const skifmu_var* v = &skifmu_vars[vr[i]];
        if (!check_settable(g, fn, v) || ((v->has_min || v->has_max) && !check_range(g, fn, v, (double)value[i])))
            return fail_error(g);
    }
    fmi2Status st = after(g, fn, F.SetInteger(g->inner, vr, nvr, value));
    if (st <= fmi2Warning)
        g->dirty = 1;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Boolean value[])
{
    static const char fn[] = "fmi2SetBoolean";
    GUARD(fn, B(M_INSTANTIATED) | B(M_INIT) | B(M_STEP) | B(M_STEP_FAILED) | B(M_TERMINATED))
    if (!check_refs(g, fn, vr, nvr, value, T_BOOLEAN, T_BOOLEAN))
        return fail_error(g);
    if (nvr == 0)
        return fmi2OK;
    for (size_t i = 0; i < nvr; i++) {
        const skifmu_var* v = &skifmu_vars[vr[i]];
        if (!check_settable(g, fn, v))
            return fail_error(g);
        if (value[i] != fmi2True && value[i] != fmi2False) {
            glog(g, fmi2Error, "%s: %s = %d is neither fmi2True nor fmi2False", fn, v->name, (int)value[i]);
            return fail_error(g);
        }
    }
    fmi2Status st = after(g, fn, F.SetBoolean(g->inner, vr, nvr, value));
    if (st <= fmi2Warning)
        g->dirty = 1;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2String value[])
{
    static const char fn[] = "fmi2SetString";
    GUARD(fn, B(M_INSTANTIATED) | B(M_INIT) | B(M_STEP) | B(M_STEP_FAILED) | B(M_TERMINATED))
    if (!check_refs(g, fn, vr, nvr, value, T_STRING, T_STRING))
        return fail_error(g);
    if (nvr == 0)
        return fmi2OK;
    for (size_t i = 0; i < nvr; i++) {
        const skifmu_var* v = &skifmu_vars[vr[i]];
        if (!check_settable(g, fn, v))
            return fail_error(g);
        if (!value[i]) {
            glog(g, fmi2Error, "%s: the value for %s is a NULL pointer", fn, v->name);
            return fail_error(g);
        }
    }
    fmi2Status st = after(g, fn, F.SetString(g->inner, vr, nvr, value));
    if (st <= fmi2Warning)
        g->dirty = 1;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        fmi2Integer value[])
{
    static const char fn[] = "fmi2GetInteger";
    GUARD(fn, ANY_LIVE)
    if (!check_refs(g, fn, vr, nvr, value, T_INTEGER, T_ENUMERATION))
        return fail_error(g);
    if (nvr == 0)
        return fmi2OK;
    return after(g, fn, F.GetInteger(g->inner, vr, nvr, value));
}

SKIFMU_EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        fmi2Boolean value[])
{
    static const char fn[] = "fmi2GetBoolean";
    GUARD(fn, ANY_LIVE)
    if (!check_refs(g, fn, vr, nvr, value, T_BOOLEAN, T_BOOLEAN))
        return fail_error(g);
    if (nvr == 0)
        return fmi2OK;
    return after(g, fn, F.GetBoolean(g->inner, vr, nvr, value));
}

SKIFMU_EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       fmi2String value[])
{
    static const char fn[] = "fmi2GetString";
    GUARD(fn, ANY_LIVE)
    if (!check_refs(g, fn, vr, nvr, value, T_STRING, T_STRING))
        return fail_error(g);
    if (nvr == 0)
        return fmi2OK;
    return after(g, fn, F.GetString(g->inner, vr, nvr, value));
}

/* ---- FMU state: pythonfmu's Python object wrapped with the guard's mode ------------------------- */
static guard_state_t* get_state(guard_t* g, const char* fn, fmi2FMUstate s)
{
    guard_state_t* w = (guard_state_t*)s;
    if (!w || w->magic != STATE_MAGIC) {
        glog(g, fmi2Error, "%s: the FMU state is NULL or not one of this FMU's", fn);
        return NULL;
    }
    return w;
}

SKIFMU_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate)
{
    static const char fn[] = "fmi2GetFMUstate";
    GUARD(fn, ANY_LIVE)
    if (!FMUstate) {
        glog(g, fmi2Error, "%s: FMUstate is NULL", fn);
        return fail_error(g);
    }
    guard_state_t* w = NULL;
    if (*FMUstate) { /* re-use a state returned before */
        if (!(w = get_state(g, fn, *FMUstate)))
            return fail_error(g);
        if (w->inner) {
            F.FreeFMUstate(g->inner, &w->inner);
            w->inner = NULL;
        }
    } else {
        w = calloc(1, sizeof *w);
        if (!w) {
            glog(g, fmi2Error, "%s: out of memory", fn);
            return fail_error(g);
        }
        w->magic = STATE_MAGIC;
    }
    fmi2Status st = after(g, fn, F.GetFMUstate(g->inner, &w->inner));
    if (st > fmi2Warning || !w->inner) {
        if (!*FMUstate) {
            w->magic = 0;
            free(w);
        }
        if (st <= fmi2Warning) {
            glog(g, fmi2Error, "%s: pythonfmu returned no state", fn);
            st = fail_error(g);
        }
        return st;
    }
    w->mode = g->mode;
    w->dirty = g->dirty;
    w->last_time = g->last_time;
    *FMUstate = w;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    static const char fn[] = "fmi2SetFMUstate";
    GUARD(fn, ANY_LIVE)
    guard_state_t* w = get_state(g, fn, FMUstate);
    if (!w)
        return fail_error(g);
    if (!w->inner) {
        glog(g, fmi2Error, "%s: the FMU state is empty", fn);
        return fail_error(g);
    }
    fmi2Status st = F.SetFMUstate(g->inner, w->inner);
    if (st <= fmi2Warning && !g->block->error) {
        g->mode = w->mode;
        g->dirty = 1;
        g->last_time = w->last_time;
    }
    return after(g, fn, st);
}

SKIFMU_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate)
{
    static const char fn[] = "fmi2FreeFMUstate";
    guard_t* g = get_guard(c);
    if (!g)
        return fmi2Error;
    if (!FMUstate || !*FMUstate)
        return fmi2OK;
    guard_state_t* w = get_state(g, fn, *FMUstate);
    if (!w)
        return fail_error(g);
    fmi2Status st = fmi2OK;
    if (w->inner && g->inner)
        st = F.FreeFMUstate(g->inner, &w->inner); /* a Py_XDECREF: safe even after fmi2Fatal */
    w->magic = 0;
    free(w);
    *FMUstate = NULL;
    return g->mode == M_FATAL ? st : after(g, fn, st);
}

#define SER_VERSION 2u
#define SER_HEADER 24 /* magic, version, mode, dirty (uint32 each), last_time, then pythonfmu's bytes */

SKIFMU_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size)
{
    static const char fn[] = "fmi2SerializedFMUstateSize";
    GUARD(fn, ANY_LIVE)
    guard_state_t* w = get_state(g, fn, FMUstate);
    if (!w || !size) {
        if (w)
            glog(g, fmi2Error, "%s: size is NULL", fn);
        return fail_error(g);
    }
    size_t n = 0;
    fmi2Status st = after(g, fn, F.SerializedFMUstateSize(g->inner, w->inner, &n));
    if (st <= fmi2Warning)
        *size = n + SER_HEADER;
    return st;
}

SKIFMU_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                               size_t size)
{
    static const char fn[] = "fmi2SerializeFMUstate";
    GUARD(fn, ANY_LIVE)
    guard_state_t* w = get_state(g, fn, FMUstate);
    if (!w)
        return fail_error(g);
    size_t n = 0;
    fmi2Status st = after(g, fn, F.SerializedFMUstateSize(g->inner, w->inner, &n));
    if (st > fmi2Warning)
        return st;
    if (!serializedState || size < n + SER_HEADER) {
        glog(g, fmi2Error, "%s: the buffer (%zu bytes) is NULL or smaller than fmi2SerializedFMUstateSize (%zu)", fn,
             size, n + SER_HEADER);
        return fail_error(g);
    }
    uint32_t h[4] = {STATE_MAGIC, SER_VERSION, (uint32_t)w->mode, (uint32_t)w->dirty};
    memcpy(serializedState, h, sizeof h);
    memcpy(serializedState + sizeof h, &w->last_time, sizeof w->last_time);
    return after(g, fn, F.SerializeFMUstate(g->inner, w->inner, serializedState + SER_HEADER, n));
}

SKIFMU_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                                 fmi2FMUstate* FMUstate)
{
    static const char fn[] = "fmi2DeSerializeFMUstate";
    GUARD(fn, ANY_LIVE)
    uint32_t h[4];
    if (!serializedState || !FMUstate || size < SER_HEADER) {
        glog(g, fmi2Error, "%s: NULL arguments or a too short state (%zu bytes)", fn, size);
        return fail_error(g);
    }
    memcpy(h, serializedState, sizeof h);
    if (h[0] != STATE_MAGIC || h[1] != SER_VERSION || h[2] > M_ERROR) {
        glog(g, fmi2Error, "%s: these bytes are not a state serialized by this FMU", fn);
        return fail_error(g);
    }
    guard_state_t* w = calloc(1, sizeof *w);
    if (!w) {
        glog(g, fmi2Error, "%s: out of memory", fn);
        return fail_error(g);
    }
    w->magic = STATE_MAGIC;
    w->mode = (guard_mode)h[2];
    w->dirty = h[3] != 0;
    memcpy(&w->last_time, serializedState + sizeof h, sizeof w->last_time);
    fmi2Status st = after(g, fn, F.DeSerializeFMUstate(g->inner, serializedState + SER_HEADER, size - SER_HEADER,
                                                       &w->inner));
    if (st > fmi2Warning || !w->inner) {
        w->magic = 0;
        free(w);
        if (st <= fmi2Warning) {
            glog(g, fmi2Error, "%s: pythonfmu returned no state", fn);
            st = fail_error(g);
        }
        return st;
    }
    *FMUstate = w;
    return st;
}

/* ---- not supported ---------------------------------------------------------------------------- */
static fmi2Status unsupported(fmi2Component c, const char* fn)
{
    guard_t* g = get_guard(c);
    if (g)
        glog(g, fmi2Error, "%s is not supported by this FMU", fn);
    return fmi2Error;
}

SKIFMU_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                                      size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                                      size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

SKIFMU_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                     const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives (canInterpolateInputs is false)");
}

SKIFMU_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                                      const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)");
}

SKIFMU_EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep (the FMU does not run asynchronously)");
}

/* ---- stepping ----------------------------------------------------------------------------------- */
SKIFMU_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                    fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    static const char fn[] = "fmi2DoStep";
    GUARD(fn, B(M_STEP))
    char a[40];
    if (!isfinite(currentCommunicationPoint)) {
        glog(g, fmi2Error, "%s: currentCommunicationPoint = %s is not finite", fn,
             num(a, sizeof a, currentCommunicationPoint));
        return fail_error(g);
    }
    if (!(communicationStepSize > 0) || !isfinite(communicationStepSize)) {
        glog(g, fmi2Error, "%s: communicationStepSize = %s is not a positive number", fn,
             num(a, sizeof a, communicationStepSize));
        return fail_error(g);
    }
    fmi2Status st;
    skifmu_block* b = g->block;
    if (b->step) {
        /* the slave's native step: no Python */
        int rc = b->step(b->step_ctx, currentCommunicationPoint, communicationStepSize, b->message,
                         SKIFMU_MESSAGE_SIZE);
        if (rc != 0)
            b->error = rc == 1 ? BLOCK_DISCARD : BLOCK_ERROR;
        st = after(g, fn, fmi2OK);
    } else {
        st = after(g, fn, F.DoStep(g->inner, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint));
    }
    if (st <= fmi2Warning) {
        g->dirty = 0; /* do_step leaves the outputs consistent with the inputs */
        g->last_time = currentCommunicationPoint + communicationStepSize;
    }
    else if (st == fmi2Discard)
        g->mode = M_STEP_FAILED;
    return st;
}

/* ---- status inquiry ------------------------------------------------------------------------------ */
SKIFMU_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value)
{
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStatus (the FMU does not run asynchronously)");
}

SKIFMU_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value)
{
    static const char fn[] = "fmi2GetRealStatus";
    GUARD(fn, ANY_LIVE)
    if (!value || s != fmi2LastSuccessfulTime) {
        glog(g, fmi2Error, "%s: only fmi2LastSuccessfulTime with a non-NULL value is supported", fn);
        return fmi2Error;
    }
    *value = g->last_time; /* kept here: a native step does not pass through pythonfmu */
    return fmi2OK;
}

SKIFMU_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value)
{
    (void)s, (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

SKIFMU_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value)
{
    static const char fn[] = "fmi2GetBooleanStatus";
    GUARD(fn, ANY_LIVE)
    if (!value || s != fmi2Terminated) {
        glog(g, fmi2Error, "%s: only fmi2Terminated with a non-NULL value is supported", fn);
        return fmi2Error;
    }
    return after(g, fn, F.GetBooleanStatus(g->inner, s, value));
}

SKIFMU_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value)
{
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
