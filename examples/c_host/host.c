/* A minimal C host for the native SkiSnowContact.fmu (FMI 2.0 Co-Simulation), as an MBS tool
 * loads it: dlopen the binary, look up the FMI functions, no Python anywhere in the process.
 *
 *   host FMU_DIR [MEMORY]   (FMU_DIR: the extracted FMU; run.sh extracts and builds;
 *                            MEMORY: the parameter memory, 0 (default) or 1)
 *
 * It reads the GUID and the value references it needs from FMU_DIR/modelDescription.xml (by
 * variable name), sets memory before initialising, initialises the FMU with its start values
 * (two WC skis on their edges at the snow surface), lowers the right ski by 1 mm through its
 * pos.z inputs, steps once and prints the right ski's total normal force before and after; then
 * it lifts the ski by 0.5 mm in place and steps again: with memory = 1 the snow remembers the
 * 1 mm groove and the ski unloads against it (the force falls to nearly 0). A NaN input is
 * refused with fmi2Error and a message naming the variable; finally it checks that no
 * libpython is mapped. Loading, the model description and the logger: fmi2_host.h, shared with
 * system_host.c (the whole experiment through the container SledgeOnSnow.fmu). */
#define _XOPEN_SOURCE 700       /* POSIX 2008 with realpath (fmi2_host.h) */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_host.h"          /* the model description, the binary, the logger */

#define N_SEG 19

int main(int argc, char **argv) {
    char var[64];
    Fmi2Fmu f;
    fmi2Component c;
    fmi2ValueReference vr_fn, vr_z[N_SEG], vr_memory;
    fmi2Real fn_before, fn_after, fn_lifted, z[N_SEG], bad = 0.0;
    fmi2Integer memory = argc > 2 ? atoi(argv[2]) : 0;
    /* componentEnvironment: the FMU's messages go to stdout, beside this host's lines */
    fmi2CallbackFunctions cb = {fmi2_logger, calloc, free, NULL, NULL};
    int i, python, ok;
    if (argc != 2 && argc != 3) { fprintf(stderr, "usage: host FMU_DIR [MEMORY]\n"); return 2; }
    cb.componentEnvironment = stdout;
    if (!fmi2_open(&f, argv[1])) return 1;
    vr_fn = vr_of(f.xml, "ski[2].Fn");
    vr_memory = vr_of(f.xml, "memory");
    for (i = 0; i < N_SEG; i++) {
        snprintf(var, sizeof var, "ski[2].seg[%d].pos.z", i);
        vr_z[i] = vr_of(f.xml, var);
    }
    c = f.fmi2Instantiate("contact", fmi2CoSimulation, f.guid, f.uri, &cb, fmi2False, fmi2False);
    if (!c) { printf("fmi2Instantiate failed\n"); return 1; }
    if (f.fmi2SetInteger(c, &vr_memory, 1, &memory) != fmi2OK) {
        printf("fmi2SetInteger(memory = %d) failed\n", (int)memory);
        return 1;
    }
    f.fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    f.fmi2EnterInitializationMode(c);
    f.fmi2ExitInitializationMode(c);
    f.fmi2GetReal(c, &vr_fn, 1, &fn_before);          /* outputs are valid after init */
    f.fmi2GetReal(c, vr_z, N_SEG, z);
    for (i = 0; i < N_SEG; i++) z[i] -= 0.001;
    if (f.fmi2SetReal(c, vr_z, N_SEG, z) != fmi2OK) { printf("fmi2SetReal failed\n"); return 1; }
    f.fmi2GetReal(c, &vr_fn, 1, &fn_after);             /* the outputs at t = 0 */
    f.fmi2DoStep(c, 0.0, 5e-5, fmi2True);             /* memory = 1: remembers the 1 mm */
    printf("ski[2].Fn = %.3f N at the start pose, %.3f N 1 mm deeper\n", fn_before, fn_after);
    for (i = 0; i < N_SEG; i++) z[i] += 0.0005;
    f.fmi2SetReal(c, vr_z, N_SEG, z);
    f.fmi2GetReal(c, &vr_fn, 1, &fn_lifted);
    f.fmi2DoStep(c, 5e-5, 5e-5, fmi2True);
    printf("memory = %d: ski[2].Fn = %.3f N lifted 0.5 mm in place\n", (int)memory, fn_lifted);
    bad = bad / bad;                                  /* NaN: refused, nothing is stored */
    printf("fmi2SetReal(NaN) returned %d\n", (int)f.fmi2SetReal(c, vr_z, 1, &bad));
    f.fmi2Terminate(c);
    f.fmi2FreeInstance(c);
    python = libpython_mapped();
    printf("libpython in this process: %s\n", python ? "yes" : "no");
    fmi2_close(&f);
    /* lifted in place: with the memory the ski unloads against its 1 mm groove */
    ok = fn_after > fn_before && (memory == 0 || fn_lifted < 0.1 * fn_after);
    return ok && !python ? 0 : 1;
}
