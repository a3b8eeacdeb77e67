/*
 * bench.c -- side-by-side timing of the native contact FMU (FMI 2.0 Co-Simulation) against its
 * kernel alone, in one plain C process (no Python), for `ski-fmu bench fmu`:
 *
 *   bench FMU_DIR POSE_FILE REPEAT CYCLES
 *
 * FMU_DIR: an extracted SkiSnowContact.fmu; POSE_FILE (written by fmu_src/bench.py): "TOKEN t",
 * "PARAMS" and the value references of H .. c_n, law, n_sub, then "IN vr value" of the 494 pose
 * inputs (the FMU's order, 13 per segment) and "OUT vr" of the outputs read back (the forces and
 * torques, then the totals Fn, Fs, Ff of each ski). Compiled by the bench with the FMU's own
 * sources/ (ski_contact.c, ski_json.c) and the FMU's compiler flags, so that the "kernel alone"
 * figure is the same code as inside the FMU. Prints one JSON object:
 *   kernel_us       skc_evaluate of the pose
 *   fmu_cs_us       fmi2SetReal(494 poses) + fmi2DoStep + fmi2GetReal(228 loads + 6 totals)
 *   fmu_me_us       fmi2SetReal + fmi2GetReal (no step: the Model Exchange pattern)
 *   fmu_scalar_us   the CS pattern with one call per value (as FMPy's container FMU connects)
 *   tangent_us      skc_evaluate_tangent: the outputs and their derivative along one direction
 *   tangents_us     {"6": .., "12": .., "24": ..}: skc_evaluate_tangents of that many directions
 *                   in one call (a Jacobian's columns), per call
 *   engine_us       {"6": .., "10": ..}: skc_evaluate_tangents of the engine's directions (its
 *                   linearly implicit step): 6 velocity directions (unit v_x, v_y, v_z, omega_x,
 *                   omega_y, omega_z of every segment at once), then these and 4 pose directions
 *                   (unit p_z of every segment; the rotations about the S axes x, y, z of every
 *                   segment, dquat = 0.5 (0, e_a) q)
 *   fmu_dd_us       fmi2GetDirectionalDerivative of the 234 outputs read back along a seed on
 *                   all 494 inputs
 *   *_ratio         each tangent figure over kernel_us (per direction: ratio / n_dir)
 *   rss_growth_kb   resident memory added by CYCLES instantiate/initialise/free cycles
 * Times are medians of 15 batches of REPEAT calls (REPEAT / 10 for the multi-direction calls,
 * at least 1), the kernel, tangent and FMU batches alternating (so a busy machine slows all
 * alike). The directions of tangent_us, tangents_us, fmu_dd_us are fixed pseudo-random numbers
 * on every input.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "ski_contact.h"
#include "ski_json.h"

#define N_BATCHES 15
#define MAX_VARS 4096
#define N_SKIS 2
#define MAX_DIR 24               /* the most directions of one skc_evaluate_tangents call */
#define N_MULTI 3
static const int MULTI[N_MULTI] = {6, 12, 24};     /* n_dir of the multi-direction figures */
#define N_ENGINE 2
static const int ENGINE[N_ENGINE] = {6, 10};       /* the engine's direction sets (velocity
                                                      only; velocity and pose) */
#define N_ENGINE_DIR 10
#define N_POSE (N_SKIS * 19 * 13)

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2DoStepTYPE *doStep;
    fmi2GetDirectionalDerivativeTYPE *directionalDerivative;
} Api;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    (void)category;
    if (status >= fmi2Warning)
        fprintf(stderr, "[%s %d] %s\n", name, (int)status, message);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, n, sizeof *v, cmp);
    return v[n / 2];
}

/* "name": {"n_dir": median / per, ...} of one set of direction counts and their batches */
static void print_map(const char *name, const int *n_dir, double (*t)[N_BATCHES], int n,
                      double per)
{
    int m;
    printf("\"%s\": {", name);
    for (m = 0; m < n; m++)
        printf("%s\"%d\": %.3f", m ? ", " : "", n_dir[m], median(t[m], N_BATCHES) / per);
    printf("}");
}

static long rss_kb(void)
{
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f == NULL)
        return -1;
    if (fscanf(f, "%ld %ld", &pages, &resident) != 2)
        resident = -1;
    fclose(f);
    return resident * 4;             /* 4 KiB pages on linux x86-64 */
}

static void *symbol(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, "bench: %s not found\n", name);
        exit(2);
    }
    return p;
}

/* one FMU instance in step mode */
static fmi2Component start(const Api *api, const char *token, const char *uri,
                           const fmi2CallbackFunctions *cb)
{
    fmi2Component c = api->instantiate("bench", fmi2CoSimulation, token, uri, cb, fmi2False,
                                       fmi2False);
    if (c == NULL || api->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK
            || api->enterInit(c) != fmi2OK || api->exitInit(c) != fmi2OK) {
        fprintf(stderr, "bench: the FMU did not start\n");
        exit(1);
    }
    return c;
}

int main(int argc, char **argv)
{
    char path[4096], uri[4200], token[128], msg[SKI_JSON_MESSAGE_MAX];
    static unsigned int vrIn[MAX_VARS], vrOut[MAX_VARS];
    static double in[MAX_VARS], out[MAX_VARS];
    double pos[N_SKIS * 19 * 3], quat[N_SKIS * 19 * 4], vel[N_SKIS * 19 * 3];
    double omega[N_SKIS * 19 * 3], seg[N_SKIS * 19 * SKC_N_SEG_OUT];
    double totals[N_SKIS * SKC_N_TOTALS];
    double tk[N_BATCHES], tcs[N_BATCHES], tme[N_BATCHES], tsc[N_BATCHES];
    double tt1[N_BATCHES], ttm[N_MULTI][N_BATCHES], tdd[N_BATCHES], tte[N_ENGINE][N_BATCHES];
    /* the directions: MAX_DIR of the kernel's inputs, their outputs, the FMU's seed */
    static double dpos[MAX_DIR][N_SKIS * 19 * 3], dquat[MAX_DIR][N_SKIS * 19 * 4];
    static double dvel[MAX_DIR][N_SKIS * 19 * 3], domega[MAX_DIR][N_SKIS * 19 * 3];
    static double dseg[MAX_DIR][N_SKIS * 19 * SKC_N_SEG_OUT], dtot[MAX_DIR][N_SKIS * SKC_N_TOTALS];
    static double seed[N_POSE], sens[MAX_VARS];
    skc_inputs kdin[MAX_DIR], kein[N_ENGINE_DIR];
    skc_outputs kdout[MAX_DIR];
    /* the engine's directions (see engine_us) */
    static double epos[N_ENGINE_DIR][N_SKIS * 19 * 3], equat[N_ENGINE_DIR][N_SKIS * 19 * 4];
    static double evel[N_ENGINE_DIR][N_SKIS * 19 * 3], eomega[N_ENGINE_DIR][N_SKIS * 19 * 3];
    int repeat_multi, m;
    double k_us;
    const char *shipped[1] = {"WC"};
    size_t nIn = 0, nOut = 0;
    int repeat, cycles, b, r, i, j;
    long rss0, rss1;
    unsigned int vrPar[7], vrInt[2];
    double par[7];
    int ints[2];
    skc_ski skis[N_SKIS];
    skc_model *model;
    skc_params p;
    skc_inputs kin;
    skc_outputs kout;
    skc_error err;
    Api api;
    fmi2CallbackFunctions cb;
    fmi2Component c;
    FILE *f;
    void *lib;
    if (argc != 5) {
        fprintf(stderr, "usage: bench FMU_DIR POSE_FILE REPEAT CYCLES\n");
        return 2;
    }
    repeat = atoi(argv[3]);
    cycles = atoi(argv[4]);
    snprintf(path, sizeof path, "%s/binaries/linux64/SkiSnowContact.so", argv[1]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "bench: %s\n", dlerror());
        return 1;
    }
    /* POSIX: a void * from dlsym converts to a function pointer */
    *(void **)&api.instantiate = symbol(lib, "fmi2Instantiate");
    *(void **)&api.freeInstance = symbol(lib, "fmi2FreeInstance");
    *(void **)&api.setup = symbol(lib, "fmi2SetupExperiment");
    *(void **)&api.enterInit = symbol(lib, "fmi2EnterInitializationMode");
    *(void **)&api.exitInit = symbol(lib, "fmi2ExitInitializationMode");
    *(void **)&api.setReal = symbol(lib, "fmi2SetReal");
    *(void **)&api.getReal = symbol(lib, "fmi2GetReal");
    *(void **)&api.getInteger = symbol(lib, "fmi2GetInteger");
    *(void **)&api.doStep = symbol(lib, "fmi2DoStep");
    *(void **)&api.directionalDerivative = symbol(lib, "fmi2GetDirectionalDerivative");

    /* the pose file: the token, the parameters' value references (H, p_star, mu, v_star,
       e1_ratio, e2_ratio, c_n; law, n_sub), the inputs with their values, the outputs */
    f = fopen(argv[2], "r");
    if (f == NULL || fscanf(f, " TOKEN %127s PARAMS %u %u %u %u %u %u %u %u %u", token,
                            &vrPar[0], &vrPar[1], &vrPar[2], &vrPar[3], &vrPar[4], &vrPar[5],
                            &vrPar[6], &vrInt[0], &vrInt[1]) != 10) {
        fprintf(stderr, "bench: cannot read %s\n", argv[2]);
        return 1;
    }
    while (nIn < MAX_VARS && fscanf(f, " IN %u %lf", &vrIn[nIn], &in[nIn]) == 2)
        nIn++;
    while (nOut < MAX_VARS && fscanf(f, " OUT %u", &vrOut[nOut]) == 1)
        nOut++;
    fclose(f);
    if (nIn != N_SKIS * 19 * 13) {
        fprintf(stderr, "bench: %lu pose inputs in %s, expected %d\n", (unsigned long)nIn,
                argv[2], N_SKIS * 19 * 13);
        return 1;
    }
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    memset(&cb, 0, sizeof cb);
    cb.logger = logger;
    cb.allocateMemory = calloc;
    cb.freeMemory = free;
    c = start(&api, token, uri, &cb);

    /* the kernel alone, with the FMU's parameters and skis */
    api.getReal(c, vrPar, 7, par);
    api.getInteger(c, vrInt, 2, ints);
    snprintf(path, sizeof path, "%s/resources/", argv[1]);
    for (i = 0; i < N_SKIS; i++)
        if (ski_json_load("WC", path, shipped, 1, &skis[i], msg, sizeof msg) != 0) {
            fprintf(stderr, "bench: %s\n", msg);
            return 1;
        }
    if (skc_model_create(N_SKIS, ints[1], skis, &model, &err) != SKC_OK) {
        fprintf(stderr, "bench: skc_model_create failed\n");
        return 1;
    }
    memset(&p, 0, sizeof p);
    p.H = par[0];
    p.p_star = par[1];
    p.mu = par[2];
    p.v_star = par[3];
    p.v_mu = 0.01;
    p.e1_ratio = par[4];
    p.e2_ratio = par[5];
    p.c_n = par[6];
    p.step_width = 0.5;
    p.law = ints[0];
    for (i = 0; i < N_SKIS * 19; i++) {    /* the FMU's input order: pos, quat, vel, omega */
        memcpy(pos + 3 * i, in + 13 * i, 3 * sizeof(double));
        memcpy(quat + 4 * i, in + 13 * i + 3, 4 * sizeof(double));
        memcpy(vel + 3 * i, in + 13 * i + 7, 3 * sizeof(double));
        memcpy(omega + 3 * i, in + 13 * i + 10, 3 * sizeof(double));
    }
    kin.pos = pos;
    kin.quat = quat;
    kin.vel = vel;
    kin.omega = omega;
    kout.seg = seg;
    kout.totals = totals;
    kout.sub = NULL;
    for (j = 0; j < MAX_DIR; j++) {     /* fixed pseudo-random directions on every input */
        for (i = 0; i < N_SKIS * 19 * 3; i++) {
            dpos[j][i] = sin(1.0 + 7.0 * j + 0.37 * i);
            dvel[j][i] = sin(2.0 + 5.0 * j + 0.41 * i);
            domega[j][i] = sin(3.0 + 3.0 * j + 0.43 * i);
        }
        for (i = 0; i < N_SKIS * 19 * 4; i++)
            dquat[j][i] = 1e-1 * sin(4.0 + 11.0 * j + 0.29 * i);
        kdin[j].pos = dpos[j];
        kdin[j].quat = dquat[j];
        kdin[j].vel = dvel[j];
        kdin[j].omega = domega[j];
        kdout[j].seg = dseg[j];
        kdout[j].totals = dtot[j];
        kdout[j].sub = NULL;
    }
    for (j = 0; j < N_ENGINE_DIR; j++) {
        for (i = 0; i < N_SKIS * 19; i++) {
            const double *q = quat + 4 * i;
            double e[3] = {0.0, 0.0, 0.0};
            if (j < 3)
                evel[j][3 * i + j] = 1.0;
            else if (j < 6)
                eomega[j][3 * i + j - 3] = 1.0;
            else if (j == 6)
                epos[j][3 * i + 2] = 1.0;
            else {                      /* 0.5 (0, e) q: q rotated about the S axis e */
                e[j - 7] = 1.0;
                equat[j][4 * i] = -0.5 * (e[0] * q[1] + e[1] * q[2] + e[2] * q[3]);
                equat[j][4 * i + 1] = 0.5 * (q[0] * e[0] + e[1] * q[3] - e[2] * q[2]);
                equat[j][4 * i + 2] = 0.5 * (q[0] * e[1] + e[2] * q[1] - e[0] * q[3]);
                equat[j][4 * i + 3] = 0.5 * (q[0] * e[2] + e[0] * q[2] - e[1] * q[1]);
            }
        }
        kein[j].pos = epos[j];
        kein[j].quat = equat[j];
        kein[j].vel = evel[j];
        kein[j].omega = eomega[j];
    }
    for (i = 0; i < N_POSE; i++)
        seed[i] = sin(5.0 + 0.31 * i);
    repeat_multi = repeat / 10 > 0 ? repeat / 10 : 1;
    api.setReal(c, vrIn, nIn, in);      /* the directional derivative's pose from the start */

    for (b = 0; b < N_BATCHES; b++) {
        double t0 = now();
        for (r = 0; r < repeat; r++)
            skc_evaluate(model, &p, &kin, &kout, &err);
        tk[b] = (now() - t0) / repeat * 1e6;
        t0 = now();
        for (r = 0; r < repeat; r++)
            skc_evaluate_tangent(model, &p, &kin, kdin, &kout, kdout, &err);
        tt1[b] = (now() - t0) / repeat * 1e6;
        for (m = 0; m < N_MULTI; m++) {
            t0 = now();
            for (r = 0; r < repeat_multi; r++)
                skc_evaluate_tangents(model, &p, &kin, MULTI[m], kdin, &kout, kdout, &err);
            ttm[m][b] = (now() - t0) / repeat_multi * 1e6;
        }
        for (m = 0; m < N_ENGINE; m++) {
            t0 = now();
            for (r = 0; r < repeat_multi; r++)
                skc_evaluate_tangents(model, &p, &kin, ENGINE[m], kein, &kout, kdout, &err);
            tte[m][b] = (now() - t0) / repeat_multi * 1e6;
        }
        t0 = now();
        for (r = 0; r < repeat; r++)
            api.directionalDerivative(c, vrOut, nOut, vrIn, nIn, seed, sens);
        tdd[b] = (now() - t0) / repeat * 1e6;
        t0 = now();
        for (r = 0; r < repeat; r++) {
            api.setReal(c, vrIn, nIn, in);
            api.doStep(c, 0.0, 5e-5, fmi2True);
            api.getReal(c, vrOut, nOut, out);
        }
        tcs[b] = (now() - t0) / repeat * 1e6;
        t0 = now();
        for (r = 0; r < repeat; r++) {
            api.setReal(c, vrIn, nIn, in);
            api.getReal(c, vrOut, nOut, out);
        }
        tme[b] = (now() - t0) / repeat * 1e6;
        t0 = now();
        for (r = 0; r < repeat; r++) {
            for (j = 0; j < (int)nIn; j++)
                api.setReal(c, vrIn + j, 1, in + j);
            api.doStep(c, 0.0, 5e-5, fmi2True);
            for (j = 0; j < (int)nOut; j++)
                api.getReal(c, vrOut + j, 1, out + j);
        }
        tsc[b] = (now() - t0) / repeat * 1e6;
    }
    /* the FMU's forces are the kernel's: the first force and the right ski's Fn */
    fprintf(stderr, "bench: Fn kernel %.17g fmu %.17g\n", totals[3], out[nOut - 3]);
    api.freeInstance(c);

    for (i = 0; i < 10; i++)        /* warm-up: the allocator's pools reach their size */
        api.freeInstance(start(&api, token, uri, &cb));
    rss0 = rss_kb();
    for (i = 0; i < cycles; i++)
        api.freeInstance(start(&api, token, uri, &cb));
    rss1 = rss_kb();
    skc_model_free(model);
    k_us = median(tk, N_BATCHES);
    printf("{\"kernel_us\": %.3f, \"fmu_cs_us\": %.3f, \"fmu_me_us\": %.3f, "
           "\"fmu_scalar_us\": %.3f, \"n_inputs\": %lu, "
           "\"n_outputs\": %lu, \"same_forces\": %s, \"cycles\": %d, \"rss_before_kb\": %ld, "
           "\"rss_after_kb\": %ld, \"rss_growth_kb\": %ld, ", k_us,
           median(tcs, N_BATCHES), median(tme, N_BATCHES), median(tsc, N_BATCHES),
           (unsigned long)nIn,
           (unsigned long)nOut, totals[3] == out[nOut - 3] ? "true" : "false", cycles, rss0,
           rss1, rss1 - rss0);
    printf("\"tangent_us\": %.3f, \"tangent_ratio\": %.3f, \"fmu_dd_us\": %.3f, "
           "\"fmu_dd_ratio\": %.3f, ", median(tt1, N_BATCHES),
           median(tt1, N_BATCHES) / k_us, median(tdd, N_BATCHES), median(tdd, N_BATCHES) / k_us);
    print_map("tangents_us", MULTI, ttm, N_MULTI, 1.0);
    printf(", ");
    print_map("tangents_ratio", MULTI, ttm, N_MULTI, k_us);
    printf(", ");
    print_map("engine_us", ENGINE, tte, N_ENGINE, 1.0);
    printf(", ");
    print_map("engine_ratio", ENGINE, tte, N_ENGINE, k_us);
    printf("}\n");
    return 0;
}
