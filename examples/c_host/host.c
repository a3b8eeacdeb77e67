/* A minimal C host for SkiSnowContact.fmu (FMI 2.0 co-simulation), as an MBS tool would load it.
 *
 *   host LIB RESOURCES_URI GUID VR_FN VR_POSZ
 *
 * LIB: binaries/linux64/SkiSnowContact.so of the extracted FMU; VR_FN: value reference of
 * ski[2].Fn; VR_POSZ: value reference of ski[2].seg[0].pos.z (the pose inputs are 13 values per
 * segment: pos 3, quat 4, vel 3, omega 3, so seg[i].pos.z is VR_POSZ + 13 i). run.sh finds them.
 * The FMU runs Python inside the host process: start the host with LD_PRELOAD=<libpython3.11.so>
 * (run.sh does), or link the host against libpython. The host initialises the FMU with its
 * default start values (two WC skis on their edges at the snow surface), lowers the right ski by
 * 1 mm through its z inputs and prints the right ski's total normal force before and after. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

typedef void *(*inst_t)(const char *, int, const char *, const char *, const void *, int, int);
typedef int (*fn1_t)(void *);
typedef int (*setup_t)(void *, int, double, double, int, double);
typedef int (*getr_t)(void *, const unsigned *, size_t, double *);
typedef int (*setr_t)(void *, const unsigned *, size_t, const double *);
typedef struct { void *logger, *alloc, *freem, *stepFinished, *env; } callbacks_t;

static void logger(void *env, const char *name, int status, const char *cat, const char *msg, ...) {
    (void)env; (void)cat;
    printf("[%s, status %d] %s\n", name, status, msg);
}

int main(int argc, char **argv) {
    if (argc != 6) { fprintf(stderr, "usage: host LIB RESOURCES_URI GUID VR_FN VR_POSZ\n"); return 2; }
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen failed: %s\n", dlerror()); return 1; }
    callbacks_t cb = {(void *)logger, (void *)calloc, (void *)free, NULL, NULL};
    void *c = ((inst_t)dlsym(h, "fmi2Instantiate"))("contact", 1, argv[3], argv[2], &cb, 0, 0);
    if (!c) { printf("fmi2Instantiate failed\n"); return 1; }
    ((setup_t)dlsym(h, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 0, 0.0);
    ((fn1_t)dlsym(h, "fmi2EnterInitializationMode"))(c);
    ((fn1_t)dlsym(h, "fmi2ExitInitializationMode"))(c);
    getr_t get = (getr_t)dlsym(h, "fmi2GetReal");
    setr_t set = (setr_t)dlsym(h, "fmi2SetReal");
    unsigned vr_fn = (unsigned)atoi(argv[4]), vr_z[19];
    double fn_before, fn_after, z[19];
    get(c, &vr_fn, 1, &fn_before);
    for (int i = 0; i < 19; i++) vr_z[i] = (unsigned)atoi(argv[5]) + 13u * (unsigned)i;
    get(c, vr_z, 19, z);
    for (int i = 0; i < 19; i++) z[i] -= 0.001;
    if (set(c, vr_z, 19, z) != 0) { printf("fmi2SetReal failed\n"); return 1; }
    get(c, &vr_fn, 1, &fn_after);          /* feedthrough: outputs follow the inputs at once */
    printf("ski[2].Fn = %.3f N at the start pose, %.3f N 1 mm deeper\n", fn_before, fn_after);
    double bad = 0.0 / 0.0;                 /* a NaN input is refused with fmi2Error and a message */
    printf("fmi2SetReal(NaN) returned %d\n", set(c, vr_z, 1, &bad));
    ((fn1_t)dlsym(h, "fmi2Terminate"))(c);
    ((void (*)(void *))dlsym(h, "fmi2FreeInstance"))(c);
    /* Known issue (seen here): when a process that embeds Python this way runs its exit handlers,
       the destructor of scipy's bundled libgfortran (loaded by numba through scipy) aborts
       ("free(): corrupted unsorted chunks") after Python's finalisation. A host that has
       finished its FMI work can leave with _exit(), which skips those handlers. */
    fflush(stdout);
    _exit(fn_after > fn_before ? 0 : 1);
}
