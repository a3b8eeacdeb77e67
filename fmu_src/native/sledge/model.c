/*
 * model.c -- the hooks of the native Sledge FMU (see model.h): the paper's sledge on two
 * segmented skis as a MuJoCo model, stepped by the engine's C code (ski_fmu/csrc/ski_engine.c:
 * ske_step for the settling of the start, ske_cosim_step for a co-simulation step with the snow
 * loads held), the contact of the settling by the kernel (ski_contact.c). Nothing here knows the
 * FMI version, and no line of physics is written here: this file loads, configures and calls.
 *
 * What the build fixes and what the parameters change. The multibody model of a sledge (the
 * MJCF of ski_fmu.sledge.SledgeModel) is generated in Python at build time, so the FMU carries
 * one per *configuration*: the skis, the sledge file, the edge angle the sledge is built at and
 * whether it has servos (resources/configurations.txt, written by fmu_src/native/sledge_data.py,
 * with each configuration's MJCF and the skis' start shape: the joint angles of
 * SledgeModel.reset(heading 0, bend "howe")). ski_left, ski_right, sledge, edge_angle_deg (its
 * value at initialisation) and actuated select the configuration; a combination the FMU was not
 * built for is an Error that lists those it has. Everything else is applied here at run time,
 * as ski_fmu.engine.start_state and the Python Sledge did: the slope (gravity), the heading (the
 * start pose turned about the snow normal), v0, dt, settle_time, the snow and the contact law
 * (the settling's contact), incline_ref_deg and the lean (the servos' targets).
 *
 * The start (ski_fmu.engine.start_state): the start pose at the heading, the snow-normal part
 * of gravity alone, round(settle_time / dt) explicit coupled steps (ske_step), gravity back, then
 * the launch (ski_fmu.engine.launch): the reference point (the right ski's seg[10]) moved to the
 * origin, the whole sledge given v0 along the heading, t = 0. A co-simulation step is then
 * ske_cosim_step (the code the Python FMU called): round(h / dt) MuJoCo steps with the loads
 * held, the skier actions read from the inputs, the outputs written in place.
 *
 * MuJoCo: the copy of its C library in the FMU's binaries folder, loaded with dlopen from the
 * folder of this binary (dladdr), its version checked against the headers this file was
 * compiled with (the layouts of mjModel and mjData).
 */
#define _GNU_SOURCE              /* dladdr (glibc) */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "model.h"
#include "ski_engine.h"
#include "snow.h"

#define N_SEGMENTS_ALL (N_SKIS * SKC_N_SEGMENTS)
#define N_LOAD_VALUES (N_SEGMENTS_ALL * 6)
#define N_STATE_VALUES (N_SEGMENTS_ALL * 13)
#define DEPTH_CHECK_STEPS 20      /* multibody steps between the divergence checks (1 ms at
                                     5e-5 s), as the Python Sledge */
#define CONFIG_FILE "configurations.txt"
#define STATE_MAGIC 0x536c6453UL  /* "SldS": the multibody part of an FMU state */
#define DEG (3.14159265358979323846 / 180.0)   /* math.radians: x * (pi / 180) */
#define PATH_MAX_LEN (STRING_MAX_LEN + 256)
#define MESSAGE_LEN 1024

/* ------------------------------------------------------------------------------ MuJoCo */

typedef struct {
    void *lib;
    int (*version)(void);
    mjModel *(*loadXML)(const char *, const mjVFS *, char *, int);
    void (*deleteModel)(mjModel *);
    mjData *(*makeData)(const mjModel *);
    void (*deleteData)(mjData *);
    void (*resetData)(const mjModel *, mjData *);
    void (*forward)(const mjModel *, mjData *);
    void (*kinematics)(const mjModel *, mjData *);
    void (*step1)(const mjModel *, mjData *);
    void (*axisAngle2Quat)(mjtNum *, const mjtNum *, mjtNum);
    void (*mulQuat)(mjtNum *, const mjtNum *, const mjtNum *);
    ske_mujoco engine;           /* the functions the engine calls */
    void (*subtreeVel)(const void *, void *);
} Mujoco;

/* one configuration of resources/configurations.txt */
typedef struct {
    char skiLeft[STRING_MAX_LEN], skiRight[STRING_MAX_LEN], sledge[STRING_MAX_LEN];
    double edge0;                /* deg, the edge angle the MJCF is built at */
    int actuated;
    char mjcf[256];              /* file in resources/ */
    int nq;
    double *qpos;                /* [nq] the start pose at heading 0 (SledgeModel.reset) */
    int segBody[N_SEGMENTS_ALL];
    int sledgeBody, refBody, refSegment;
    int rollQpos[2], leanQpos, inclineQpos;
    double leanShare, comLateral, g;
    double depthLimit[N_SEGMENTS_ALL];
    skc_ski skis[N_SKIS];
} Configuration;

/* the bytes after ModelData: this header, then qpos [nq], qvel [nv], qpos_spring [nq] */
typedef struct {
    unsigned long magic;
    int config, nq, nv;
    double time, length, lastXY[2];
    long steps;
} MultibodyState;

struct SledgePhysics {
    Mujoco mj;
    int config;                  /* index of the configuration loaded, -1: none */
    Configuration cfg;
    mjModel *m;
    mjData *d;
    int nSub;
    skc_model *contact;          /* the settling's contact model */
    size_t contactSize;
    ske_engine *engine;          /* the co-simulation step's explicit engine */
    int segRoot[N_SEGMENTS_ALL];
    double stiffness[256];       /* dof stiffness (0 on the free joint): see buildArrays */
    ske_arrays arrays;
    ske_config engineConfig;
    ske_actuation actuation;
    ske_cosim cosim;
    bool started;                /* the start state is settled (an initialisation did it, or a
                                    restored FMU state holds it) */
    char key[3 * STRING_MAX_LEN + 64];   /* what the start was built from */
    MultibodyState pending;      /* a restored state's path, until its ModelData is copied */
    bool restoring;
};

static void *symbol(void *lib, const char *name, bool *ok)
{
    void *p = dlsym(lib, name);
    if (p == NULL)
        *ok = false;
    return p;
}

/* a function pointer from dlsym's object pointer (ISO C has no conversion; POSIX guarantees
 * the representation) */
#define LOAD(field, name)                                                                      \
    do {                                                                                       \
        void *p_ = symbol(mj->lib, name, &ok);                                                 \
        memcpy(&mj->field, &p_, sizeof mj->field);                                             \
    } while (0)

/* an object of this binary, for dladdr (a function's address is not an object pointer) */
static const char ANCHOR = 0;

/* the directory of this binary, with a separator at the end */
static bool ownDirectory(char *dir, size_t size)
{
    Dl_info info;
    const char *slash;
    if (dladdr(&ANCHOR, &info) == 0 || info.dli_fname == NULL)
        return false;
    slash = strrchr(info.dli_fname, '/');
    if (slash == NULL || (size_t)(slash - info.dli_fname + 2) > size)
        return false;
    memcpy(dir, info.dli_fname, (size_t)(slash - info.dli_fname + 1));
    dir[slash - info.dli_fname + 1] = '\0';
    return true;
}

static Status loadMujoco(ModelInstance *comp, Mujoco *mj)
{
    char path[PATH_MAX_LEN];
    bool ok = true;
    if (mj->lib != NULL)
        return OK;
    if (!ownDirectory(path, sizeof path - sizeof MUJOCO_LIBRARY)) {
        logError(comp, "cannot find the folder of this FMU's binary (dladdr) to load MuJoCo");
        return Error;
    }
    strcat(path, MUJOCO_LIBRARY);
    mj->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (mj->lib == NULL) {
        logError(comp, "cannot load MuJoCo's C library %s: %s", path, dlerror());
        return Error;
    }
    LOAD(version, "mj_version");
    LOAD(loadXML, "mj_loadXML");
    LOAD(deleteModel, "mj_deleteModel");
    LOAD(makeData, "mj_makeData");
    LOAD(deleteData, "mj_deleteData");
    LOAD(resetData, "mj_resetData");
    LOAD(forward, "mj_forward");
    LOAD(kinematics, "mj_kinematics");
    LOAD(step1, "mj_step1");
    LOAD(axisAngle2Quat, "mju_axisAngle2Quat");
    LOAD(mulQuat, "mju_mulQuat");
    LOAD(engine.step1, "mj_step1");
    LOAD(engine.step2, "mj_step2");
    LOAD(engine.jac_body, "mj_jacBody");
    LOAD(engine.jac_body_com, "mj_jacBodyCom");
    LOAD(engine.full_m, "mj_fullM");
    LOAD(engine.integrate_pos, "mj_integratePos");
    LOAD(subtreeVel, "mj_subtreeVel");
    if (!ok) {
        logError(comp, "%s lacks a function this FMU calls (%s)", path, dlerror());
        dlclose(mj->lib);
        mj->lib = NULL;
        return Error;
    }
    /* the layouts of mjModel and mjData this file reads are those of the headers it was
     * compiled with: the library must be that version */
    if (mj->version() != mjVERSION_HEADER) {
        logError(comp, "%s is MuJoCo %d, this FMU was compiled against %d", path,
                 mj->version(), mjVERSION_HEADER);
        dlclose(mj->lib);
        mj->lib = NULL;
        return Error;
    }
    return OK;
}

/* --------------------------------------------------------------------- configurations */

/* The configurations file: blocks "configuration" .. "end" of lines "key value ...", '#'
 * comments. Written by the build (fmu_src/native/sledge_data.py); a malformed file is an Error
 * naming the line (a damaged FMU), never a crash. */
static char *readFile(ModelInstance *comp, const char *path)
{
    FILE *f = fopen(path, "rb");
    char *text;
    long n;
    if (f == NULL) {
        logError(comp, "cannot open %s", path);
        return NULL;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (n = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        logError(comp, "cannot read %s", path);
        return NULL;
    }
    text = (char *)malloc((size_t)n + 1);
    if (text == NULL || fread(text, 1, (size_t)n, f) != (size_t)n) {
        free(text);
        fclose(f);
        logError(comp, "cannot read %s", path);
        return NULL;
    }
    fclose(f);
    text[n] = '\0';
    return text;
}

/* the next line of *p (NUL-terminated in place), NULL at the end */
static char *nextLine(char **p)
{
    char *line = *p, *end;
    if (line == NULL || *line == '\0')
        return NULL;
    end = strchr(line, '\n');
    if (end != NULL) {
        *end = '\0';
        *p = end + 1;
    } else {
        *p = line + strlen(line);
    }
    return line;
}

typedef struct {
    ModelInstance *comp;
    const char *file;
    int line;
    bool ok;
} Reader;

static void readerError(Reader *r, const char *what)
{
    if (r->ok)
        logError(r->comp, "%s line %d: %s (a damaged FMU: build it again)", r->file, r->line,
                 what);
    r->ok = false;
}

/* n numbers after the key on a line "key n v1 .. vn" (rest points after the key) */
static void readNumbers(Reader *r, char *rest, double *out, int n)
{
    char *end;
    int i;
    long count = strtol(rest, &end, 10);
    if (end == rest || count != n) {
        readerError(r, "wrong number of values");
        return;
    }
    for (i = 0; i < n; i++) {
        rest = end;
        out[i] = strtod(rest, &end);
        if (end == rest) {
            readerError(r, "not a number");
            return;
        }
    }
}

static void readInts(Reader *r, char *rest, int *out, int n)
{
    double v[N_SEGMENTS_ALL];
    int i;
    if (n > N_SEGMENTS_ALL) {
        readerError(r, "too many values");
        return;
    }
    readNumbers(r, rest, v, n);
    for (i = 0; r->ok && i < n; i++)
        out[i] = (int)v[i];
}

static void readWord(Reader *r, char *rest, char *out, size_t size)
{
    while (*rest == ' ')
        rest++;
    if (*rest == '\0' || strlen(rest) >= size) {
        readerError(r, "a missing or too long word");
        return;
    }
    strcpy(out, rest);
}

/* the fields that select a configuration */
static bool sameSelection(const Configuration *a, const Configuration *b)
{
    return strcmp(a->skiLeft, b->skiLeft) == 0 && strcmp(a->skiRight, b->skiRight) == 0
           && strcmp(a->sledge, b->sledge) == 0 && a->edge0 == b->edge0
           && a->actuated == b->actuated;
}

/* One pass over the configurations file: the first configuration that is number `want`
 * (0-based; -1: none by number) or has the selecting fields of `match` (NULL: none by fields)
 * goes into cfg (if not NULL) and its number into *found (-1: none). Returns the number of
 * configurations, -1 on an error. names (if not NULL) receives a list of them. */
static int readConfigurations(ModelInstance *comp, const char *path, int want,
                              const Configuration *match, Configuration *cfg, int *found,
                              char *names, size_t namesSize)
{
    char *text = readFile(comp, path), *p = text, *line;
    Reader r;
    int count = 0, inBlock = 0;
    Configuration c;
    if (text == NULL)
        return -1;
    r.comp = comp;
    r.file = CONFIG_FILE;
    r.line = 0;
    r.ok = true;
    memset(&c, 0, sizeof c);
    *found = -1;
    if (names != NULL && namesSize > 0)
        names[0] = '\0';
    while (r.ok && (line = nextLine(&p)) != NULL) {
        char *rest;
        size_t k;
        r.line++;
        if (line[0] == '#' || line[0] == '\0')
            continue;
        k = strcspn(line, " ");
        rest = line[k] == ' ' ? line + k + 1 : line + k;
        line[k] = '\0';
        if (strcmp(line, "configuration") == 0) {
            inBlock = 1;
            free(c.qpos);
            memset(&c, 0, sizeof c);
            continue;
        }
        if (!inBlock) {
            readerError(&r, "a value outside a configuration block");
            break;
        }
        if (strcmp(line, "end") == 0) {
            inBlock = 0;
            if (names != NULL) {
                char item[3 * 128 + 64];
                snprintf(item, sizeof item, "%s(ski_left %.40s, ski_right %.40s, sledge %.40s, "
                         "edge_angle_deg %g, actuated %d)", count ? "; " : "", c.skiLeft,
                         c.skiRight, c.sledge, c.edge0, c.actuated);
                if (strlen(names) + strlen(item) < namesSize)
                    strcat(names, item);
            }
            if (*found < 0 && (count == want || (match != NULL && sameSelection(&c, match)))) {
                *found = count;
                if (cfg != NULL) {
                    *cfg = c;               /* cfg owns qpos now */
                    c.qpos = NULL;
                }
            }
            count++;
            continue;
        }
        if (strcmp(line, "ski_left") == 0)
            readWord(&r, rest, c.skiLeft, sizeof c.skiLeft);
        else if (strcmp(line, "ski_right") == 0)
            readWord(&r, rest, c.skiRight, sizeof c.skiRight);
        else if (strcmp(line, "sledge") == 0)
            readWord(&r, rest, c.sledge, sizeof c.sledge);
        else if (strcmp(line, "model") == 0)
            readWord(&r, rest, c.mjcf, sizeof c.mjcf);
        else if (strcmp(line, "edge_angle_deg") == 0)
            readNumbers(&r, rest, &c.edge0, 1);
        else if (strcmp(line, "actuated") == 0)
            readInts(&r, rest, &c.actuated, 1);
        else if (strcmp(line, "nq") == 0) {
            readInts(&r, rest, &c.nq, 1);
            if (r.ok && (c.nq < 7 || c.nq > 4096))
                readerError(&r, "nq out of range");
            if (r.ok && (c.qpos = (double *)calloc((size_t)c.nq, sizeof(double))) == NULL)
                readerError(&r, "out of memory");
        } else if (strcmp(line, "qpos") == 0) {
            if (c.qpos == NULL)
                readerError(&r, "qpos before nq");
            else
                readNumbers(&r, rest, c.qpos, c.nq);
        } else if (strcmp(line, "seg_body") == 0)
            readInts(&r, rest, c.segBody, N_SEGMENTS_ALL);
        else if (strcmp(line, "sledge_body") == 0)
            readInts(&r, rest, &c.sledgeBody, 1);
        else if (strcmp(line, "ref_body") == 0)
            readInts(&r, rest, &c.refBody, 1);
        else if (strcmp(line, "ref_segment") == 0)
            readInts(&r, rest, &c.refSegment, 1);
        else if (strcmp(line, "roll_qpos") == 0)
            readInts(&r, rest, c.rollQpos, 2);
        else if (strcmp(line, "lean_qpos") == 0)
            readInts(&r, rest, &c.leanQpos, 1);
        else if (strcmp(line, "incline_qpos") == 0)
            readInts(&r, rest, &c.inclineQpos, 1);
        else if (strcmp(line, "lean_share") == 0)
            readNumbers(&r, rest, &c.leanShare, 1);
        else if (strcmp(line, "com_lateral") == 0)
            readNumbers(&r, rest, &c.comLateral, 1);
        else if (strcmp(line, "gravity") == 0)
            readNumbers(&r, rest, &c.g, 1);
        else if (strcmp(line, "depth_limit") == 0)
            readNumbers(&r, rest, c.depthLimit, N_SEGMENTS_ALL);
        else if (strcmp(line, "ski_length") == 0 || strcmp(line, "ski_width_front") == 0
                 || strcmp(line, "ski_width_rear") == 0) {
            double v[N_SEGMENTS_ALL];
            int s;
            readNumbers(&r, rest, v, N_SEGMENTS_ALL);
            for (s = 0; r.ok && s < N_SKIS; s++) {
                double *dst = line[4] == 'l' ? c.skis[s].length
                              : line[10] == 'f' ? c.skis[s].width_front : c.skis[s].width_rear;
                memcpy(dst, v + s * SKC_N_SEGMENTS, SKC_N_SEGMENTS * sizeof(double));
            }
        } else
            readerError(&r, "unknown key");
    }
    free(c.qpos);
    free(text);
    if (r.ok && inBlock) {
        r.line++;
        readerError(&r, "the last configuration has no end");
    }
    return r.ok ? count : -1;
}

/* --------------------------------------------------------------------------- start values */

/* the storage hooks (storage.c): nothing to do; a String that changed is read again when
 * initialisation builds the model */
void startValuesSet(ModelInstance *comp)
{
    UNUSED(comp);
}

void stringChanged(ModelInstance *comp, unsigned int vr)
{
    UNUSED(comp);
    UNUSED(vr);
}

/* ------------------------------------------------------------------------------ physics */

static void freeModel(SledgePhysics *p)
{
    if (p->engine != NULL)
        ske_free(p->engine);
    p->engine = NULL;
    if (p->d != NULL)
        p->mj.deleteData(p->d);
    if (p->m != NULL)
        p->mj.deleteModel(p->m);
    p->d = NULL;
    p->m = NULL;
    free(p->cfg.qpos);
    p->cfg.qpos = NULL;
    p->config = -1;
    p->started = false;
}

void freeModelPhysics(ModelInstance *comp)
{
    SledgePhysics *p = comp->physics.p;
    if (p == NULL)
        return;
    freeModel(p);
    free(p->contact);
    if (p->mj.lib != NULL)
        dlclose(p->mj.lib);
    comp->freeMemory(p);
    comp->physics.p = NULL;
}

static SledgePhysics *physics(ModelInstance *comp)
{
    SledgePhysics *p = comp->physics.p;
    if (p == NULL) {
        p = (SledgePhysics *)comp->allocateMemory(1, sizeof(SledgePhysics));
        if (p == NULL) {
            logError(comp, "out of memory for the sledge (%lu bytes)",
                     (unsigned long)sizeof(SledgePhysics));
            return NULL;
        }
        memset(p, 0, sizeof *p);
        p->config = -1;
        comp->physics.p = p;
    }
    return loadMujoco(comp, &p->mj) == OK ? p : NULL;
}

static bool resourceFile(ModelInstance *comp, const char *name, char *path, size_t size)
{
    if (comp->resourcePath == NULL) {
        logError(comp, "the host gave no resource location: the sledge's models are in the "
                 "FMU's resources folder");
        return false;
    }
    if (strlen(comp->resourcePath) + strlen(name) + 1 > size) {
        logError(comp, "the resource path is too long");
        return false;
    }
    strcpy(path, comp->resourcePath);
    strcat(path, name);
    return true;
}

/* the configuration the parameters select: its index, or -1 with an Error listing those the
 * FMU has */
static int selectConfiguration(ModelInstance *comp)
{
    Configuration want;                 /* its selecting fields */
    char path[PATH_MAX_LEN], names[4096];
    int n, k;
    memset(&want, 0, sizeof want);
    snprintf(want.skiLeft, sizeof want.skiLeft, "%s", M(strings)[SLOT_SKI_LEFT]);
    snprintf(want.skiRight, sizeof want.skiRight, "%s", M(strings)[SLOT_SKI_RIGHT]);
    snprintf(want.sledge, sizeof want.sledge, "%s", M(strings)[SLOT_SLEDGE]);
    want.edge0 = M(real)[SLOT_EDGE_ANGLE_DEG];
    want.actuated = M(ints)[SLOT_ACTUATED];
    if (!resourceFile(comp, CONFIG_FILE, path, sizeof path))
        return -1;
    n = readConfigurations(comp, path, -1, &want, NULL, &k, names, sizeof names);
    if (n >= 0 && k < 0)
        logError(comp, "this Sledge.fmu has no sledge model for ski_left = %.200s, ski_right = "
                 "%.200s, sledge = %.200s, edge_angle_deg = %g at initialisation, actuated = %d "
                 "(the multibody model is built at FMU build time); it has: %s. Build one with "
                 "`ski-fmu build --sledge-config LEFT,RIGHT,SLEDGE,EDGE_DEG,ACTUATED`",
                 want.skiLeft, want.skiRight, want.sledge, want.edge0, want.actuated, names);
    return n >= 0 ? k : -1;
}

/* the arrays the engine reads and writes (ski_engine.h): MuJoCo's, and the dof stiffness
 * with 0 on the free joint (as ski_fmu._cengine.NativeStepper) */
static Status buildArrays(ModelInstance *comp, SledgePhysics *p)
{
    mjModel *m = p->m;
    mjData *d = p->d;
    int i;
    if (m->nv > (int)(sizeof p->stiffness / sizeof p->stiffness[0])) {
        logError(comp, "the sledge model has %d degrees of freedom, more than this FMU takes "
                 "(%d)", (int)m->nv, (int)(sizeof p->stiffness / sizeof p->stiffness[0]));
        return Error;
    }
    if (m->ntendon != 0 || m->neq != 0) {
        logError(comp, "the sledge model has tendons or equality constraints: not a model of "
                 "this FMU's configurations");
        return Error;
    }
    for (i = 0; i < m->nv; i++)
        p->stiffness[i] = m->jnt_type[m->dof_jntid[i]] == mjJNT_FREE
                          ? 0.0 : m->jnt_stiffness[m->dof_jntid[i]];
    p->arrays.m = m;
    p->arrays.d = d;
    p->arrays.nv = m->nv;
    p->arrays.qpos = d->qpos;
    p->arrays.qvel = d->qvel;
    p->arrays.qfrc_passive = d->qfrc_passive;
    p->arrays.qfrc_bias = d->qfrc_bias;
    p->arrays.xpos = d->xpos;
    p->arrays.xquat = d->xquat;
    p->arrays.xipos = d->xipos;
    p->arrays.cvel = d->cvel;
    p->arrays.subtree_com = d->subtree_com;
    p->arrays.xfrc_applied = d->xfrc_applied;
    p->arrays.dof_damping = m->dof_damping;
    p->arrays.dof_stiffness = p->stiffness;
    p->arrays.dof_parent = m->dof_parentid;
    p->arrays.cdof = d->cdof;
    p->arrays.tendon_K = NULL;
    p->arrays.tendon_C = NULL;
    for (i = 0; i < N_SEGMENTS_ALL; i++) {
        const int b = p->cfg.segBody[i];
        if (b <= 0 || b >= m->nbody) {
            logError(comp, "segment body %d is not a body of the model", b);
            return Error;
        }
        p->segRoot[i] = m->body_rootid[b];
    }
    return OK;
}

/* configuration k's MuJoCo model and data (kept while the configuration stays) */
static Status loadModel(ModelInstance *comp, SledgePhysics *p, int k)
{
    char path[PATH_MAX_LEN], err[1024] = "";
    int found;
    if (p->config == k && p->m != NULL)
        return OK;
    freeModel(p);
    if (!resourceFile(comp, CONFIG_FILE, path, sizeof path)
            || readConfigurations(comp, path, k, NULL, &p->cfg, &found, NULL, 0) < 0)
        return Error;
    if (found != k) {
        logError(comp, "%s has no configuration %d (a state of another build?)", CONFIG_FILE, k);
        return Error;
    }
    if (!resourceFile(comp, p->cfg.mjcf, path, sizeof path))
        return Error;
    p->m = p->mj.loadXML(path, NULL, err, (int)sizeof err);
    if (p->m == NULL) {
        logError(comp, "MuJoCo cannot load %s: %s", path, err);
        return Error;
    }
    p->d = p->mj.makeData(p->m);
    if (p->d == NULL) {
        logError(comp, "MuJoCo cannot allocate the data of %s", path);
        freeModel(p);
        return Error;
    }
    if (p->m->nq != p->cfg.nq) {
        logError(comp, "%s has %d positions, its configuration %d", path, (int)p->m->nq, p->cfg.nq);
        freeModel(p);
        return Error;
    }
    p->config = k;
    if (buildArrays(comp, p) != OK) {
        freeModel(p);
        return Error;
    }
    return OK;
}

static void kernelError(ModelInstance *comp, const char *what, const skc_error *err)
{
    char msg[256];
    skc_error_message(err, msg, sizeof msg);
    logError(comp, "%s: %s", what, msg);
}

/* the settling's contact model for the configuration's skis and n_sub */
static Status contactModel(ModelInstance *comp, SledgePhysics *p)
{
    const int nSub = M(ints)[SLOT_N_SUB];
    size_t size = skc_model_size(N_SKIS, nSub);
    skc_error err;
    if (size == 0) {
        logError(comp, "n_sub = %d must be in 1..%d", nSub, SKC_MAX_SUB);
        return Error;
    }
    if (size > p->contactSize) {
        free(p->contact);
        p->contact = (skc_model *)malloc(size);
        p->contactSize = p->contact != NULL ? size : 0;
        if (p->contact == NULL) {
            logError(comp, "out of memory for the contact model (%lu bytes)",
                     (unsigned long)size);
            return Error;
        }
    }
    if (skc_model_init(p->contact, p->contactSize, N_SKIS, nSub, p->cfg.skis, NULL, &err)
            != SKC_OK) {
        kernelError(comp, "the contact model of the settling", &err);
        return Error;
    }
    p->nSub = nSub;
    return OK;
}

/* an explicit engine (ski_fmu.engine.EngineConfig(integrator="explicit", dt).stepper: no
 * effects, no checks but the default) */
static ske_engine *explicitEngine(ModelInstance *comp, SledgePhysics *p)
{
    char msg[256];
    ske_config *c = &p->engineConfig;
    ske_engine *e;
    memset(c, 0, sizeof *c);
    c->scheme = SKE_EXPLICIT;
    c->dt = M(real)[SLOT_DT];
    c->theta = 1.0;
    c->pose_jacobian = SKE_POSE_FULL;
    c->pose_every = 1;
    c->jacobian_method = SKE_JAC_TANGENT;
    c->n_segments = N_SEGMENTS_ALL;
    c->seg_body = p->cfg.segBody;
    c->seg_root = p->segRoot;
    c->mu0 = M(real)[SLOT_MU];
    c->k_mu = 0.0;
    c->ref_segment = p->cfg.refSegment;
    c->k_drag = 0.0;
    c->drag_body = p->cfg.sledgeBody;
    c->drag_root = p->m->body_rootid[p->cfg.sledgeBody];
    c->drag_add = 0;
    c->check_every = 1;
    c->ref_body = p->cfg.refBody;
    c->target_length = 0.0;
    c->thickness = NULL;
    e = ske_create(&p->mj.engine, &p->arrays, c, p->contact, msg, sizeof msg);
    if (e == NULL)
        logError(comp, "the sledge's engine: %s", msg);
    return e;
}

static void setGravity(SledgePhysics *p, double slopeDeg, bool normalOnly)
{
    const double a = slopeDeg * DEG;
    p->m->opt.gravity[0] = 0.0 * p->cfg.g;
    p->m->opt.gravity[1] = normalOnly ? 0.0 : p->cfg.g * sin(a);
    p->m->opt.gravity[2] = -cos(a) * p->cfg.g;
}

/* the servos' numbers (ske_actuation) of an actuated configuration */
static void actuation(ModelInstance *comp, SledgePhysics *p)
{
    ske_actuation *a = &p->actuation;
    a->qpos_spring = p->m->qpos_spring;
    a->roll_qpos[0] = p->cfg.rollQpos[0];
    a->roll_qpos[1] = p->cfg.rollQpos[1];
    a->lean_qpos = p->cfg.leanQpos;
    a->incline_qpos = p->cfg.inclineQpos;
    a->edge0_deg = p->cfg.edge0;
    a->lean_share = p->cfg.leanShare;
    a->com_lateral = p->cfg.comLateral;
    a->incline_ref_deg = M(real)[SLOT_INCLINE_REF_DEG];
}

/* the co-simulation step's context on the value buffer (ske_cosim, ski_engine.h) */
static void cosimContext(ModelInstance *comp, SledgePhysics *p)
{
    ske_cosim *cs = &p->cosim;
    mjData *d = p->d;
    memset(cs, 0, sizeof *cs);
    cs->engine = p->engine;
    cs->m = p->m;
    cs->d = d;
    cs->subtree_vel = p->mj.subtreeVel;
    cs->subtree_com = d->subtree_com;
    cs->subtree_linvel = d->subtree_linvel;
    cs->xpos = d->xpos;
    cs->loads = M(real) + SLOT_LOADS;
    cs->state = M(real) + SLOT_POSES;
    cs->outputs = M(real) + SLOT_OUTPUTS;
    cs->depth_limit = p->cfg.depthLimit;
    cs->sledge_body = p->cfg.sledgeBody;
    cs->ref_body = p->cfg.refBody;
    cs->ref_segment = p->cfg.refSegment;
    cs->check_every = DEPTH_CHECK_STEPS;
    cs->dt = M(real)[SLOT_DT];
    cs->edge_input = M(real) + SLOT_EDGE_ANGLE_DEG;
    cs->lean_input = M(real) + SLOT_LEAN_M;
    cs->actuation = p->cfg.actuated ? &p->actuation : NULL;
    cs->fixed_edge_deg = p->cfg.edge0;
}

/* the pointers into the value buffer move with an FMU state's ModelData only if the instance
 * moves, which it does not; the engine and the context are made for the current model */
static Status cosimulation(ModelInstance *comp, SledgePhysics *p)
{
    if (p->engine != NULL)
        ske_free(p->engine);
    p->engine = explicitEngine(comp, p);
    if (p->engine == NULL)
        return Error;
    if (p->cfg.actuated)
        actuation(comp, p);
    cosimContext(comp, p);
    return OK;
}

/* ski_fmu.engine.start_state with SledgeModel.reset and launch, for the parameters */
static Status startState(ModelInstance *comp, SledgePhysics *p)
{
    mjModel *m = p->m;
    mjData *d = p->d;
    const double *r = M(real);
    const double psi = r[SLOT_HEADING_DEG] * DEG, v0 = r[SLOT_V0];
    const double settle = r[SLOT_SETTLE_TIME], dt = r[SLOT_DT];
    const mjtNum zAxis[3] = {0.0, 0.0, 1.0};
    mjtNum turn[4], q[4];
    skc_params par;
    ske_report rep;
    skc_error err;
    ske_engine *settling;
    int st, i;
    double steps;
    if (!p->cfg.actuated && r[SLOT_LEAN_M] != 0.0) {
        logError(comp, "lean_m = %g m needs actuated = 1 (servos)", r[SLOT_LEAN_M]);
        return Error;
    }
    if (contactModel(comp, p) != OK)
        return Error;
    snowParameters(comp, &par);
    m->opt.timestep = dt;
    setGravity(p, r[SLOT_SLOPE_DEG], false);
    if (p->cfg.actuated) {
        /* the servos at the start actions before the settling, as the Python Sledge */
        actuation(comp, p);
        ske_set_actions(&p->actuation, r[SLOT_EDGE_ANGLE_DEG], r[SLOT_LEAN_M]);
    }
    /* SledgeModel.reset(heading, 0, bend="howe"): the configuration's pose at heading 0 turned
     * about the snow normal by the heading (the sledge's x axis to (sin psi, cos psi, 0)) */
    p->mj.resetData(m, d);
    memcpy(d->qpos, p->cfg.qpos, (size_t)m->nq * sizeof(double));
    p->mj.axisAngle2Quat(turn, zAxis, -psi);
    p->mj.mulQuat(q, turn, d->qpos + 3);
    memcpy(d->qpos + 3, q, sizeof q);
    for (i = 0; i < m->nv; i++)
        d->qvel[i] = 0.0;
    memset(d->xfrc_applied, 0, (size_t)m->nbody * 6 * sizeof(double));
    p->mj.forward(m, d);
    /* settled at rest under the snow-normal component of gravity */
    setGravity(p, r[SLOT_SLOPE_DEG], true);
    settling = explicitEngine(comp, p);
    if (settling == NULL)
        return Error;
    p->mj.step1(m, d);
    steps = rint(settle / dt);                       /* Python's round: half to even */
    st = ske_step(settling, &par, steps > 2e9 ? 2000000000 : (int)steps, 0, &rep, &err);
    ske_free(settling);
    setGravity(p, r[SLOT_SLOPE_DEG], false);
    for (i = 0; st == 0 && i < m->nq; i++)
        if (!isfinite(d->qpos[i]))
            st = SKE_ERR_NAN;
    if (st != 0) {
        if (st < SKE_ERR_SINGULAR)
            kernelError(comp, "the settling phase diverged; try a smaller dt", &err);
        else
            logError(comp, "the settling phase diverged (%s); try a smaller dt",
                     st == SKE_ERR_NAN ? "NaN in the state" : "the engine failed");
        return Error;
    }
    /* launch: the reference point at the origin, v0 along the heading, t = 0 */
    p->mj.kinematics(m, d);
    d->qpos[0] -= d->xpos[3 * p->cfg.refBody];
    d->qpos[1] -= d->xpos[3 * p->cfg.refBody + 1];
    for (i = 0; i < m->nv; i++)
        d->qvel[i] = 0.0;
    d->qvel[0] = v0 * sin(psi);
    d->qvel[1] = v0 * cos(psi);
    d->qvel[2] = v0 * 0.0;
    d->time = 0.0;
    memset(d->xfrc_applied, 0, (size_t)m->nbody * 6 * sizeof(double));
    p->mj.forward(m, d);
    /* the co-simulation step: a new explicit engine, the kinematics of the launch state */
    if (cosimulation(comp, p) != OK)
        return Error;
    p->mj.step1(m, d);
    ske_reset_path(p->engine);
    p->cosim.length = 0.0;
    p->cosim.last_xy[0] = d->xpos[3 * p->cfg.refBody];
    p->cosim.last_xy[1] = d->xpos[3 * p->cfg.refBody + 1];
    p->cosim.steps = 0;
    ske_cosim_export(&p->cosim);
    p->started = true;
    return OK;
}

/* what builds the start: the parameters and the inputs' values at initialisation */
static void startKey(ModelInstance *comp, char *key, size_t size)
{
    const double *r = M(real);
    int n = 0, i;
    static const int reals[] = {SLOT_SLOPE_DEG, SLOT_EDGE_ANGLE_DEG, SLOT_HEADING_DEG, SLOT_V0,
                                SLOT_DT, SLOT_SETTLE_TIME, SLOT_H, SLOT_P_STAR, SLOT_MU,
                                SLOT_V_STAR, SLOT_E1_RATIO, SLOT_E2_RATIO, SLOT_C_N, SLOT_LEAN_M,
                                SLOT_INCLINE_REF_DEG};
    for (i = 0; i < (int)(sizeof reals / sizeof reals[0]) && n >= 0 && (size_t)n < size; i++)
        n += snprintf(key + n, size - (size_t)n, "%.17g ", r[reals[i]]);
    for (i = 0; i < N_INT_SLOTS && n >= 0 && (size_t)n < size; i++)
        n += snprintf(key + n, size - (size_t)n, "%d ", M(ints)[i]);
    for (i = 0; i < N_STRING_SLOTS && n >= 0 && (size_t)n < size; i++)
        n += snprintf(key + n, size - (size_t)n, "%s|", M(strings)[i]);
}

/* The outputs: in initialisation the start state of the parameters (built again when one
 * changed); afterwards they are the multibody state's, written by each step (no direct
 * feedthrough: a set input acts in the next step). */
Status calculateValues(ModelInstance *comp)
{
    SledgePhysics *p;
    char key[sizeof ((SledgePhysics *)0)->key];
    int k;
    if (!(comp->state & (Instantiated | InitializationMode))) {
        comp->isDirtyValues = false;
        return OK;
    }
    if (!(M(real)[SLOT_EDGE_ANGLE_DEG] > 0.0)) {
        logError(comp, "edge_angle_deg = %g deg at initialisation: the sledge is built on its "
                 "skis' left edges (> 0); a right turn follows by a skier action (actuated = 1)",
                 M(real)[SLOT_EDGE_ANGLE_DEG]);
        return Error;
    }
    p = physics(comp);
    if (p == NULL)
        return Error;
    startKey(comp, key, sizeof key);
    if (p->started && strcmp(key, p->key) == 0) {
        comp->isDirtyValues = false;
        return OK;
    }
    p->started = false;
    k = selectConfiguration(comp);
    if (k < 0 || loadModel(comp, p, k) != OK || startState(comp, p) != OK)
        return Error;
    snprintf(p->key, sizeof p->key, "%s", key);
    logEvent(comp, "sledge model %s: settled for %g s", p->cfg.mjcf, M(real)[SLOT_SETTLE_TIME]);
    comp->isDirtyValues = false;
    return OK;
}

Status stepModel(ModelInstance *comp, double t, double h)
{
    SledgePhysics *p = comp->physics.p;
    char msg[MESSAGE_LEN];
    int rc;
    if (p == NULL || !p->started) {
        logError(comp, "DoStep: the sledge has no start state (initialise it first)");
        return Error;
    }
    if (!(h > 0.0)) {
        logError(comp, "DoStep: communicationStepSize = %g must be positive (the step is "
                 "round(h / dt) >= 1 multibody steps)", h);
        return Error;
    }
    rc = ske_cosim_step(&p->cosim, t, h, msg, sizeof msg);
    if (rc == 0)
        return OK;
    logError(comp, "%s", msg);
    return rc == 1 ? Discard : Error;
}

/* ------------------------------------------------- the multibody state of an FMU state */

bool hasDiscreteState(ModelInstance *comp)
{
    return comp->physics.p != NULL && comp->physics.p->started;
}

Status advanceDiscreteState(ModelInstance *comp)
{
    UNUSED(comp);
    return OK;                   /* the step itself (stepModel) advances the multibody state */
}

/* a new initialisation settles the start again */
void clearDiscreteState(ModelInstance *comp)
{
    if (comp->physics.p != NULL)
        comp->physics.p->started = false;
}

size_t discreteStateSize(ModelInstance *comp)
{
    const SledgePhysics *p = comp->physics.p;
    if (!hasDiscreteState(comp))
        return 0;
    return sizeof(MultibodyState) + (size_t)(2 * p->m->nq + p->m->nv) * sizeof(double);
}

void saveDiscreteState(ModelInstance *comp, void *dest)
{
    const SledgePhysics *p = comp->physics.p;
    MultibodyState s;
    double *x = (double *)((unsigned char *)dest + sizeof s);
    if (!hasDiscreteState(comp))
        return;
    memset(&s, 0, sizeof s);
    s.magic = STATE_MAGIC;
    s.config = p->config;
    s.nq = p->m->nq;
    s.nv = p->m->nv;
    s.time = p->d->time;
    s.length = p->cosim.length;
    s.lastXY[0] = p->cosim.last_xy[0];
    s.lastXY[1] = p->cosim.last_xy[1];
    s.steps = p->cosim.steps;
    memcpy(dest, &s, sizeof s);
    memcpy(x, p->d->qpos, (size_t)s.nq * sizeof(double));
    memcpy(x + s.nq, p->d->qvel, (size_t)s.nv * sizeof(double));
    memcpy(x + s.nq + s.nv, p->m->qpos_spring, (size_t)s.nq * sizeof(double));
}

bool validDiscreteState(void *src, size_t size)
{
    MultibodyState s;
    if (size == 0)
        return true;
    if (src == NULL || size < sizeof s)
        return false;
    memcpy(&s, src, sizeof s);
    return s.magic == STATE_MAGIC && s.config >= 0 && s.nq > 0 && s.nv > 0
           && size == sizeof s + (size_t)(2 * s.nq + s.nv) * sizeof(double);
}

/* A state's multibody part: its configuration's model (loaded if this instance has another or
 * none), the state, the servos' targets and the path; the kinematics computed as after a step.
 * ModelData (with the inputs the step reads) is copied by the caller after this. */
Status restoreDiscreteState(ModelInstance *comp, const void *src, size_t size)
{
    SledgePhysics *p;
    MultibodyState s;
    const double *x = (const double *)((const unsigned char *)src + sizeof s);
    if (size == 0) {
        clearDiscreteState(comp);
        return OK;
    }
    if (!validDiscreteState((void *)src, size)) {
        logError(comp, "SetFMUState: the multibody state is not valid");
        return Error;
    }
    memcpy(&s, src, sizeof s);
    p = physics(comp);
    if (p == NULL || loadModel(comp, p, s.config) != OK)
        return Error;
    if (p->m->nq != s.nq || p->m->nv != s.nv) {
        logError(comp, "SetFMUState: the state's model has %d/%d positions/velocities, the "
                 "FMU's %d/%d", s.nq, s.nv, (int)p->m->nq, (int)p->m->nv);
        return Error;
    }
    p->d->time = s.time;
    memcpy(p->d->qpos, x, (size_t)s.nq * sizeof(double));
    memcpy(p->d->qvel, x + s.nq, (size_t)s.nv * sizeof(double));
    memcpy(p->m->qpos_spring, x + s.nq + s.nv, (size_t)s.nq * sizeof(double));
    memset(p->d->xfrc_applied, 0, (size_t)p->m->nbody * 6 * sizeof(double));
    p->pending = s;
    p->restoring = true;
    return OK;
}

/* after setFMUState copied ModelData: the engine for the restored parameters (dt, mu, the
 * servos' reference), the path, the kinematics as after a step (mj_forward, mj_step1, as the
 * Python Sledge restored its state) */
Status restoredModelData(ModelInstance *comp)
{
    SledgePhysics *p = comp->physics.p;
    if (p == NULL || p->m == NULL || !p->restoring)
        return OK;
    p->restoring = false;
    /* the engine holds a contact model (the settling's; a held-load step does not evaluate
     * it): built for the restored skis and n_sub */
    if (contactModel(comp, p) != OK || cosimulation(comp, p) != OK)
        return Error;
    p->m->opt.timestep = M(real)[SLOT_DT];
    setGravity(p, M(real)[SLOT_SLOPE_DEG], false);
    p->cosim.length = p->pending.length;
    p->cosim.last_xy[0] = p->pending.lastXY[0];
    p->cosim.last_xy[1] = p->pending.lastXY[1];
    p->cosim.steps = p->pending.steps;
    p->mj.forward(p->m, p->d);
    p->mj.step1(p->m, p->d);
    startKey(comp, p->key, sizeof p->key);
    p->started = true;
    return OK;
}
