/*
 * model.c -- the physics hooks of the native contact FMU (see model.h): start values, the
 * evaluation (skc_evaluate of ski_fmu/csrc/ski_contact.h), storage by value reference, the
 * directional derivatives, the snow's memory. Nothing here knows the FMI version.
 *
 * Storage: every Float64 variable has a slot in ModelData.real (variables.h), and the pose
 * inputs and load outputs sit there in exactly the kernel's array layouts, so skc_evaluate reads
 * and writes the FMU's variables in place: a get or set is one table lookup, an evaluation
 * copies nothing.
 *
 * The snow's memory (parameter memory = 1; ModelDiscrete, config.h) is the model's discrete
 * state: every evaluation (outputs, directional derivatives) reads it, and only
 * advanceDiscreteState changes it, once per doStep / completed integrator step, by the poses
 * then given. Its blocks grow as ski_fmu.contact.SnowMemory's do (1024 cells at first, then
 * twice the old or what the kernel asks for), so that the FMU's memory is that of
 * ContactModel(memory=True) advanced by the same poses, to the byte.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "ski_json.h"
#include "snow.h"

#define N_POSE_VALUES (SLOT_SEG - SLOT_POS)      /* pos, quat, vel, omega of all segments */
#define MEMORY_START_CELLS 1024                  /* ski_fmu.contact.SnowMemory's first block */
#define N_OUTPUT_VALUES (N_SKIS * SKC_N_SEGMENTS * SKC_N_SEG_OUT + N_SKIS * SKC_N_TOTALS)

static const unsigned int SKI_VR[N_SKIS] = {vr_ski_left, vr_ski_right};

/* the storage hooks (storage.c): fresh start values need the skis read again and may warn
 * again; another ski name or path needs it read */
void startValuesSet(ModelInstance *comp)
{
    M(skisLoaded) = false;
    M(warnedUnconnected) = false;
}

void stringChanged(ModelInstance *comp, unsigned int vr)
{
    UNUSED(vr);                          /* ski_left and ski_right are the only Strings */
    M(skisLoaded) = false;
}

/* ------------------------------------------------------------------------------- physics */

static bool memoryOn(ModelInstance *comp)
{
    return M(ints)[SLOT_MEMORY] != 0;
}

/* an Error with the kernel's message */
static void kernelError(ModelInstance *comp, const skc_error *err)
{
    char msg[256];
    skc_error_message(err, msg, sizeof msg);
    logError(comp, "%s", msg);
}

/* the pose inputs in the kernel's layout (they are its arrays) */
static void poseInputs(ModelInstance *comp, skc_inputs *in)
{
    double *r = M(real);
    in->pos = r + SLOT_POS;
    in->quat = r + SLOT_QUAT;
    in->vel = r + SLOT_VEL;
    in->omega = r + SLOT_OMEGA;
}

static Status loadSkis(ModelInstance *comp)
{
    char msg[SKI_JSON_MESSAGE_MAX];
    int s;
    for (s = 0; s < N_SKIS; s++) {
        const VariableInfo *v = &VARIABLES[SKI_VR[s]];
        if (ski_json_load(M(strings)[v->slot], comp->resourcePath, SHIPPED_SKIS,
                          N_SHIPPED_SKIS, &M(skis)[s], msg, sizeof msg) != 0) {
            logError(comp, "%s: %s", v->name, msg);
            return Error;
        }
        logEvent(comp, "%s: read %s", v->name, M(strings)[v->slot]);
    }
    M(skisLoaded) = true;
    return OK;
}

/* The kernel's model for the current skis and n_sub, built again only when they changed
 * (a new instance, a reset with other parameters, an FMU state of other skis). */
static Status buildPhysics(ModelInstance *comp)
{
    ModelPhysics *ph = &comp->physics;
    const int nSub = M(ints)[SLOT_N_SUB];
    size_t size;
    skc_error err;
    if (ph->model != NULL && ph->nSub == nSub && memcmp(ph->skis, M(skis), sizeof ph->skis) == 0)
        return OK;
    size = skc_model_size(N_SKIS, nSub);
    if (size == 0) {
        logError(comp, "n_sub = %d must be in 1..%d", nSub, SKC_MAX_SUB);
        return Error;
    }
    if (size > ph->size) {
        freeModelPhysics(comp);
        ph->model = (skc_model *)comp->allocateMemory(1, size);
        if (ph->model == NULL) {
            logError(comp, "out of memory for the contact model (%lu bytes)",
                     (unsigned long)size);
            return Error;
        }
        ph->size = size;
    }
    if (skc_model_init(ph->model, ph->size, N_SKIS, nSub, M(skis), NULL, &err) != SKC_OK) {
        kernelError(comp, &err);
        ph->nSub = 0;               /* nothing valid was built */
        return Error;
    }
    ph->nSub = nSub;
    memcpy(ph->skis, M(skis), sizeof ph->skis);
    return OK;
}

void freeModelPhysics(ModelInstance *comp)
{
    if (comp->physics.model != NULL)
        comp->freeMemory(comp->physics.model);
    comp->physics.model = NULL;
    comp->physics.size = 0;
    comp->physics.nSub = 0;
}

/* a block for the snow's memory from the instance's allocator (NULL: logged) */
static void *memoryBlock(ModelInstance *comp, size_t size)
{
    void *block = comp->allocateMemory(1, size);
    if (block == NULL)
        logError(comp, "out of memory for the snow's memory (%lu bytes)", (unsigned long)size);
    return block;
}

/* the memory's first block (memory = 1): an empty memory of MEMORY_START_CELLS cells */
static Status ensureMemory(ModelInstance *comp)
{
    ModelDiscrete *d = &comp->discrete;
    const size_t size = skc_memory_size(MEMORY_START_CELLS);
    skc_error err;
    void *block;
    if (!memoryOn(comp) || d->memory != NULL)
        return OK;
    if ((block = memoryBlock(comp, size)) == NULL)
        return Error;
    if (skc_memory_init(block, size, &d->memory, &err) != SKC_OK) {
        comp->freeMemory(block);
        kernelError(comp, &err);
        return Error;
    }
    d->size = size;
    return OK;
}

/* What an evaluation or an advance needs: the skis, the kernel's model, the memory (memory =
 * 1), the kernel's parameters. */
static Status prepare(ModelInstance *comp, skc_params *par)
{
    if ((!M(skisLoaded) && loadSkis(comp) != OK) || buildPhysics(comp) != OK
            || ensureMemory(comp) != OK)
        return Error;
    snowParameters(comp, par);
    /* NULL: the frontal rule; with memory = 1 the block exists (prepare) */
    par->memory = memoryOn(comp) ? comp->discrete.memory : NULL;
    return OK;
}

/* FMPy's SSP master starts every connector at 0 and steps the contact before the first pose
 * arrives: an all-zero pose means "not connected yet" and gives no forces (with a warning),
 * where it would otherwise be an error (a zero quaternion). */
static bool unconnected(ModelInstance *comp)
{
    int i;
    for (i = 0; i < N_POSE_VALUES; i++)
        if (M(real)[SLOT_POS + i] != 0.0)
            return false;
    return true;
}

Status calculateValues(ModelInstance *comp)
{
    skc_params par;
    skc_inputs in;
    skc_outputs out;
    skc_error err;
    double *r = M(real);
    if (prepare(comp, &par) != OK)
        return Error;
    poseInputs(comp, &in);
    out.seg = r + SLOT_SEG;
    out.totals = r + SLOT_TOTALS;
    out.sub = NULL;                 /* the per-sub-segment detail is not an FMU output */
    if (skc_evaluate(comp->physics.model, &par, &in, &out, &err) == SKC_OK) {
        comp->isDirtyValues = false;
        return OK;
    }
    if (err.status == SKC_ERR_QUAT_NORM && unconnected(comp)) {
        memset(r + SLOT_SEG, 0, N_OUTPUT_VALUES * sizeof(double));
        if (!M(warnedUnconnected))
            logWarning(comp, "all pose inputs are 0 (not connected yet?): snow forces set to 0");
        M(warnedUnconnected) = true;
        comp->isDirtyValues = false;
        return OK;
    }
    kernelError(comp, &err);
    return Error;
}

/* -------------------------------------------------------------------- partial derivatives */

Status getDirectionalDerivative(ModelInstance *comp, const unsigned int unknowns[],
                                size_t nUnknowns, const unsigned int knowns[], size_t nKnowns,
                                const double seed[], double sensitivity[])
{
    /* One forward-mode tangent evaluation along the seed: the direction goes into the kernel's
     * input layout (a known's slot is its place there; the knowns are pose inputs, checked by
     * the caller), the output direction is read from the unknowns' slots. Every output is a
     * Float64 of the kernel (forces, torques, depths, totals): the depth's derivative is that
     * of the deepest sub-segment's edge depth, |sum Fs| and |sum Ff| have derivative 0 where
     * the sum is 0. */
    double inDot[N_POSE_VALUES], outDot[N_OUTPUT_VALUES];
    double *r = M(real);
    skc_params par;
    skc_inputs in, din;
    skc_outputs out, dout;
    skc_error err;
    size_t i;
    if (prepare(comp, &par) != OK)
        return Error;               /* e.g. after an FMU state of other skis */
    if (unconnected(comp)) {        /* the forces are held at 0 (calculateValues): so are theirs */
        for (i = 0; i < nUnknowns; i++)
            sensitivity[i] = 0.0;
        return OK;
    }
    memset(inDot, 0, sizeof inDot);
    for (i = 0; i < nKnowns; i++)
        inDot[VARIABLES[knowns[i]].slot - SLOT_POS] += seed[i];
    poseInputs(comp, &in);
    din.pos = inDot + (SLOT_POS - SLOT_POS);
    din.quat = inDot + (SLOT_QUAT - SLOT_POS);
    din.vel = inDot + (SLOT_VEL - SLOT_POS);
    din.omega = inDot + (SLOT_OMEGA - SLOT_POS);
    out.seg = r + SLOT_SEG;
    out.totals = r + SLOT_TOTALS;
    out.sub = NULL;
    dout.seg = outDot;
    dout.totals = outDot + (SLOT_TOTALS - SLOT_SEG);
    dout.sub = NULL;
    if (skc_evaluate_tangent(comp->physics.model, &par, &in, &din, &out, &dout, &err)
            != SKC_OK) {
        kernelError(comp, &err);
        return Error;
    }
    for (i = 0; i < nUnknowns; i++)
        sensitivity[i] = outDot[VARIABLES[unknowns[i]].slot - SLOT_SEG];
    return OK;
}

/* ------------------------------------------------------------------- the snow's memory */

bool hasDiscreteState(ModelInstance *comp)
{
    return memoryOn(comp);
}

/* The memory moved into a block of at least `need` bytes and twice the old (as SnowMemory.grow:
 * the same sizes, the same bytes); the old block is freed. */
static Status growMemory(ModelInstance *comp, double need)
{
    ModelDiscrete *d = &comp->discrete;
    size_t size = 2 * skc_memory_bytes(d->memory);
    skc_memory *moved;
    skc_error err;
    void *block;
    if (need > (double)size)
        size = (size_t)need;
    if ((block = memoryBlock(comp, size)) == NULL)
        return Error;
    if (skc_memory_copy(d->memory, block, size, &moved, &err) != SKC_OK) {
        comp->freeMemory(block);
        kernelError(comp, &err);
        return Error;
    }
    comp->freeMemory(d->memory);
    d->memory = moved;
    d->size = size;
    return OK;
}

/* The grooves of the current poses recorded (skc_memory_advance), the block grown while it is
 * full. The outputs are then out of date: the next get computes them with the advanced memory. */
Status advanceDiscreteState(ModelInstance *comp)
{
    skc_params par;
    skc_inputs in;
    skc_error err;
    skc_status st;
    if (!memoryOn(comp))
        return OK;
    if (prepare(comp, &par) != OK)
        return Error;
    if (unconnected(comp))          /* no pose yet (forces held at 0): no groove either */
        return OK;
    poseInputs(comp, &in);
    while ((st = skc_memory_advance(comp->physics.model, &par, &in, comp->discrete.memory,
                                    &err)) == SKC_ERR_MEMORY_FULL) {
        if (growMemory(comp, err.value) != OK)
            return Error;
        par.memory = comp->discrete.memory;     /* the kernel checks it: the moved block */
    }
    if (st != SKC_OK) {
        kernelError(comp, &err);
        return Error;
    }
    comp->isDirtyValues = true;
    return OK;
}

void clearDiscreteState(ModelInstance *comp)
{
    if (comp->discrete.memory != NULL)
        comp->freeMemory(comp->discrete.memory);
    comp->discrete.memory = NULL;
    comp->discrete.size = 0;
    comp->isDirtyValues = true;
}

size_t discreteStateSize(ModelInstance *comp)
{
    return memoryOn(comp) ? skc_memory_bytes(comp->discrete.memory) : 0;
}

void saveDiscreteState(ModelInstance *comp, void *dest)
{
    const size_t n = discreteStateSize(comp);
    if (n > 0)
        memcpy(dest, comp->discrete.memory, n);
}

Status restoreDiscreteState(ModelInstance *comp, const void *src, size_t size)
{
    ModelDiscrete *d = &comp->discrete;
    skc_error err;
    if (size == 0) {                /* none saved: an empty memory */
        clearDiscreteState(comp);
        return OK;
    }
    if (d->memory == NULL || d->size != size) {    /* the saved block's size: the same growth */
        void *block;
        clearDiscreteState(comp);
        if ((block = memoryBlock(comp, size)) == NULL)
            return Error;
        d->memory = (skc_memory *)block;
        d->size = size;
    }
    memcpy(d->memory, src, size);
    if (skc_memory_adopt(d->memory, size, NULL, &err) != SKC_OK) {
        clearDiscreteState(comp);
        logError(comp, "SetFMUState: the state's snow memory is not one (skc_memory_adopt)");
        return Error;
    }
    comp->isDirtyValues = true;
    return OK;
}

bool validDiscreteState(void *src, size_t size)
{
    return size == 0 || skc_memory_adopt(src, size, NULL, NULL) == SKC_OK;
}
