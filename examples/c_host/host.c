/* A minimal C host for the native SkiSnowContact.fmu (FMI 2.0 Co-Simulation), as an MBS tool
 * loads it: dlopen the binary, look up the FMI functions, no Python anywhere in the process.
 *
 *   host FMU_DIR        (FMU_DIR: the extracted FMU; run.sh extracts and builds)
 *
 * It reads the GUID and the value references it needs from FMU_DIR/modelDescription.xml (by
 * variable name), initialises the FMU with its start values (two WC skis on their edges at the
 * snow surface), lowers the right ski by 1 mm through its pos.z inputs, steps once and prints
 * the right ski's total normal force before and after; a NaN input is refused with fmi2Error
 * and a message naming the variable; finally it checks that no libpython is mapped. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"      /* the FMI 2.0 standard headers (in the FMU's sources/) */

#define N_SEG 19

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env; (void)category;
    printf("[%s, status %d] %s\n", name, (int)status, message);
}

static char *read_text(const char *path) {
    FILE *f = fopen(path, "rb");
    char *text;
    long n;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    rewind(f);
    text = malloc((size_t)n + 1);
    if (text && fread(text, 1, (size_t)n, f) != (size_t)n) { free(text); text = NULL; }
    if (text) text[n] = '\0';
    fclose(f);
    return text;
}

/* the value of attribute `attr` in the XML element that has name="name" (NULL: the root) */
static int attribute(const char *xml, const char *name, const char *attr, char *out, size_t n) {
    char key[128];
    const char *p, *end, *a;
    if (name) snprintf(key, sizeof key, "name=\"%s\"", name);
    p = strstr(xml, name ? key : "<fmiModelDescription");
    if (!p) return 0;
    end = strchr(p, '>');
    snprintf(key, sizeof key, " %s=\"", attr);
    a = strstr(p, key);
    if (!a || (end && a > end)) return 0;
    a += strlen(key);
    snprintf(out, n, "%.*s", (int)(strchr(a, '"') - a), a);
    return 1;
}

static fmi2ValueReference vr_of(const char *xml, const char *name) {
    char buf[32];
    if (!attribute(xml, name, "valueReference", buf, sizeof buf)) {
        printf("no variable %s in modelDescription.xml\n", name);
        exit(1);
    }
    return (fmi2ValueReference)strtoul(buf, NULL, 10);
}

/* look up an FMI function (POSIX: dlsym's object pointer may be stored into a function
 * pointer this way) */
#define FN(type, name) type *name; \
    *(void **)&name = dlsym(lib, #name); if (!name) { printf("missing %s\n", #name); return 1; }

int main(int argc, char **argv) {
    char path[4096], uri[4200], guid[128], var[64], line[512];
    char *xml;
    void *lib;
    fmi2Component c;
    fmi2ValueReference vr_fn, vr_z[N_SEG];
    fmi2Real fn_before, fn_after, z[N_SEG], bad = 0.0;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int i, python = 0;
    FILE *maps;
    if (argc != 2) { fprintf(stderr, "usage: host FMU_DIR\n"); return 2; }
    snprintf(path, sizeof path, "%s/modelDescription.xml", argv[1]);
    if (!(xml = read_text(path))) { printf("cannot read %s\n", path); return 1; }
    attribute(xml, NULL, "guid", guid, sizeof guid);
    vr_fn = vr_of(xml, "ski[2].Fn");
    for (i = 0; i < N_SEG; i++) {
        snprintf(var, sizeof var, "ski[2].seg[%d].pos.z", i);
        vr_z[i] = vr_of(xml, var);
    }
    snprintf(path, sizeof path, "%s/binaries/linux64/SkiSnowContact.so", argv[1]);
    if (!(lib = dlopen(path, RTLD_NOW | RTLD_LOCAL))) { printf("dlopen: %s\n", dlerror()); return 1; }
    {
        FN(fmi2InstantiateTYPE, fmi2Instantiate)
        FN(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
        FN(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
        FN(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
        FN(fmi2GetRealTYPE, fmi2GetReal)
        FN(fmi2SetRealTYPE, fmi2SetReal)
        FN(fmi2DoStepTYPE, fmi2DoStep)
        FN(fmi2TerminateTYPE, fmi2Terminate)
        FN(fmi2FreeInstanceTYPE, fmi2FreeInstance)
        snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
        c = fmi2Instantiate("contact", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
        if (!c) { printf("fmi2Instantiate failed\n"); return 1; }
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
        fmi2ExitInitializationMode(c);
        fmi2GetReal(c, &vr_fn, 1, &fn_before);          /* outputs are valid after init */
        fmi2GetReal(c, vr_z, N_SEG, z);
        for (i = 0; i < N_SEG; i++) z[i] -= 0.001;
        if (fmi2SetReal(c, vr_z, N_SEG, z) != fmi2OK) { printf("fmi2SetReal failed\n"); return 1; }
        fmi2DoStep(c, 0.0, 5e-5, fmi2True);
        fmi2GetReal(c, &vr_fn, 1, &fn_after);
        printf("ski[2].Fn = %.3f N at the start pose, %.3f N 1 mm deeper\n", fn_before, fn_after);
        bad = bad / bad;                                  /* NaN: refused, nothing is stored */
        printf("fmi2SetReal(NaN) returned %d\n", (int)fmi2SetReal(c, vr_z, 1, &bad));
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    maps = fopen("/proc/self/maps", "r");
    while (maps && fgets(line, sizeof line, maps))
        if (strstr(line, "libpython")) python = 1;
    if (maps) fclose(maps);
    printf("libpython in this process: %s\n", python ? "yes" : "no");
    free(xml);
    dlclose(lib);
    return fn_after > fn_before && !python ? 0 : 1;
}
