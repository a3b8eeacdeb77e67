/* The whole experiment in a plain C importer: the paper's WC run (sledge on two WC skis on
 * their edges, 13 deg slope, heading 44 deg, 0.8 m/s) through the co-simulated system
 * SledgeOnSnow.fmu (FMI 2.0 Co-Simulation), stepped as an MBS tool steps an FMU.
 *
 *   system_host FMU_DIR [STOP_TIME [STEP]]      (or: examples/c_host/run_system.sh, which
 *                                                extracts the FMU, builds this and runs it)
 *   FMU_DIR:   the extracted SledgeOnSnow.fmu
 *   STOP_TIME: s, default the model description's DefaultExperiment stopTime (9.6 s, the WC
 *              run's time)
 *   STEP:      s, the communication step, default the DefaultExperiment stepSize (0.01 s)
 *
 * SledgeOnSnow.fmu is an FMPy container FMU: its binary (binaries/linux64/container_fmu.so,
 * FMPy's container library) loads its components SkiSnowContact.fmu and Sledge.fmu from its
 * resources, connects them (poses to the contact, loads back) and steps them at its own fixed
 * step (resources/container.json: fixedStepSize, 5e-5 s). One fmi2DoStep of the container runs
 * as many of those sub-steps as fit the communication step, so the communication step must be a
 * whole number of them (0.01 s = 200): the container refuses a doStep that does not start where
 * the last one ended. This host therefore checks STEP against container.json and computes the
 * communication points as FMPy's simulate_fmu does (k * STEP from 0, the last step cut at
 * STOP_TIME): with the same doStep calls the container takes the same sub-steps, so its result
 * is FMPy's to the bit.
 *
 * Parameters: none are set; every one keeps its start value from the model description, and
 * those ARE the WC experiment. Checked against what fmu_src/run.py::simulate_via_fmu("WC")
 * sets (runs/WC with its paper snow): law 2 (hypoplastic), H 4e8 N/m3, p_star 1.4e5 Pa, mu
 * 0.07, v_star 0.03 m/s, e1_ratio 0.89, e2_ratio 0.9, c_n 5e5 Pa.s/m, ski_left = ski_right =
 * WC, sledge default, slope_deg 13, edge_angle_deg 35, heading_deg 44, v0 0.8 m/s: the same;
 * n_sub (16) neither sets. What differs: simulate_via_fmu("WC") without stop_time stops when
 * the track reaches the run's 62 m; this host stops at STOP_TIME.
 *
 * While Sledge.fmu is a pythonfmu FMU (it embeds Python) it loads in a C process only with
 * libpython preloaded (its binary expects a Python host) and the built ski_fmu importable first
 * (the copy in its resources has no C kernel): tests/test_c_host.py arranges both; a native
 * Sledge.fmu needs neither.
 *
 * Output: progress every second of simulated time on stderr (with the FMU's logged messages),
 * then on stdout one machine-readable line
 *   end t=9.600000 track.x=... track.y=... track.length=... speed=... wall_s=...
 * (%.17g: the doubles to the bit, so that a test can compare them exactly) and
 *   libpython in this process: no|yes
 * (an FMU that embeds Python maps one; the native FMUs do not). Any FMI status but fmi2OK ends
 * the run: the call, its status, exit code 1. Exit code 0 needs fmi2OK throughout and no
 * libpython. */
#define _XOPEN_SOURCE 700       /* POSIX 2008 with realpath (fmi2_host.h), clock_gettime */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2_host.h"          /* the model description, the binary, the logger */

/* the outputs this host reads, by name */
static const char *const OUTPUTS[] = {"track.x", "track.y", "track.length", "speed"};
#define N_OUT 4

/* math.isclose(a, b) with its default rel_tol 1e-9, as FMPy's master compares times */
static int isclose(double a, double b) {
    return fabs(a - b) <= 1e-9 * fmax(fabs(a), fabs(b));
}

/* x is a whole number, but for rounding */
static int whole(double x) {
    return fabs(x - floor(x + 0.5)) <= 1e-6 * fmax(1.0, fabs(x));
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* a number from the command line or the model description: finite and > 0, else 0 */
static double positive(const char *text) {
    char *end;
    double x = text ? strtod(text, &end) : 0.0;
    return text && end != text && *end == '\0' && isfinite(x) && x > 0.0 ? x : 0.0;
}

/* The container's fixed step from resources/container.json (FMPy writes "fixedStepSize": x);
 * 0 if the FMU is no FMPy container (then any communication step is the FMU's business). */
static double container_step(const char *fmu_dir) {
    char path[PATH_MAX + 64];
    char *json, *p;
    double h = 0.0;
    snprintf(path, sizeof path, "%s/resources/container.json", fmu_dir);
    if (!(json = read_text(path))) return 0.0;
    if ((p = strstr(json, "\"fixedStepSize\"")) && (p = strchr(p, ':'))) h = strtod(p + 1, NULL);
    free(json);
    return isfinite(h) && h > 0.0 ? h : 0.0;
}

/* A status other than fmi2OK: say which call returned what, and end the instance (after
 * fmi2Fatal nothing may be called, not even fmi2FreeInstance). */
static int failed(Fmi2Fmu *f, fmi2Component c, const char *call, fmi2Status s) {
    fprintf(stderr, "%s returned %s (%d): stopping\n", call, fmi2_status_name(s), (int)s);
    printf("failed %s status=%s\n", call, fmi2_status_name(s));
    if (c && s != fmi2Fatal) f->fmi2FreeInstance(c);
    return 1;
}

#define CHECK(call, name) \
    do { fmi2Status s_ = (call); if (s_ != fmi2OK) return failed(&f, c, name, s_); } while (0)

int main(int argc, char **argv) {
    char stop_text[64], step_text[64];
    Fmi2Fmu f;
    fmi2Component c = NULL;
    fmi2ValueReference vr[N_OUT];
    fmi2Real y[N_OUT];
    /* componentEnvironment: the FMU's logged messages (its components', which the container
     * passes on) go to stderr, beside the progress; stdout keeps the result lines. (FMPy
     * 0.3.32's container prints its own errors, e.g. a refused doStep, to stdout itself.) */
    fmi2CallbackFunctions cb = {fmi2_logger, calloc, free, NULL, NULL};
    double stop, step, fixed, t, t_next, next_report = 1.0, wall0, wall_init, wall;
    long k;
    int i, python;
    if (argc < 2 || argc > 4) {
        fprintf(stderr, "usage: system_host FMU_DIR [STOP_TIME [STEP]]\n");
        return 2;
    }
    cb.componentEnvironment = stderr;
    if (!fmi2_open(&f, argv[1])) return 1;
    for (i = 0; i < N_OUT; i++) vr[i] = vr_of(f.xml, OUTPUTS[i]);
    /* defaults: the model description's DefaultExperiment, else the WC run's 9.6 s in 0.01 s */
    if (argc <= 2 && !xml_attribute(f.xml, "<DefaultExperiment", "stopTime", stop_text,
                                    sizeof stop_text))
        strcpy(stop_text, "9.6");
    if (argc <= 3 && !xml_attribute(f.xml, "<DefaultExperiment", "stepSize", step_text,
                                    sizeof step_text))
        strcpy(step_text, "0.01");
    stop = positive(argc > 2 ? argv[2] : stop_text);
    step = positive(argc > 3 ? argv[3] : step_text);
    if (stop == 0.0 || step == 0.0) {
        fprintf(stderr, "STOP_TIME and STEP must be numbers > 0\n");
        return 2;
    }
    /* a step that is no whole number of the container's sub-steps overruns the communication
     * point (the container steps until it has reached it), and the next doStep is refused;
     * a stop time likewise would end the last step past it */
    fixed = container_step(argv[1]);
    if (fixed > 0.0 && (!whole(step / fixed) || !whole(stop / fixed))) {
        fprintf(stderr, "STEP (%g s) and STOP_TIME (%g s) must be whole numbers of the "
                "container's fixed step (%g s)\n", step, stop, fixed);
        return 2;
    }
    fprintf(stderr, "%s (%s): to t = %g s in communication steps of %g s", argv[1],
            f.model_identifier, stop, step);
    if (fixed > 0.0) fprintf(stderr, ", %.0f container sub-steps each", step / fixed);
    fprintf(stderr, "\n");

    wall0 = now();
    c = f.fmi2Instantiate("sledgeOnSnow", fmi2CoSimulation, f.guid, f.uri, &cb, fmi2False,
                          fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        printf("failed fmi2Instantiate status=NULL\n");
        return 1;
    }
    /* no start values are set: the model description's are the WC run (see the top) */
    CHECK(f.fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop), "fmi2SetupExperiment");
    CHECK(f.fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode");
    CHECK(f.fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode");
    wall_init = now() - wall0;

    /* FMPy's simulateCS loop: t_k = k * step; the last step ends at stop */
    t = 0.0;
    for (k = 0; !(t > stop || isclose(t, stop)); k++) {
        t_next = (double)(k + 1) * step;
        if (t_next > stop && !isclose(t_next, stop)) t_next = stop;
        CHECK(f.fmi2DoStep(c, t, t_next - t, fmi2True), "fmi2DoStep");
        t = t_next;
        if (t >= next_report - 1e-9) {
            CHECK(f.fmi2GetReal(c, vr, N_OUT, y), "fmi2GetReal");
            fprintf(stderr, "t = %5.2f s  track (%8.3f, %8.3f) m  length %7.3f m  speed %6.3f "
                    "m/s  wall %7.1f s\n", t, y[0], y[1], y[2], y[3], now() - wall0);
            next_report += 1.0;
        }
    }
    CHECK(f.fmi2GetReal(c, vr, N_OUT, y), "fmi2GetReal");
    wall = now() - wall0;
    /* looked at while the components are loaded: an FMU that embeds Python maps its libpython
     * when it is instantiated */
    python = libpython_mapped();
    CHECK(f.fmi2Terminate(c), "fmi2Terminate");
    f.fmi2FreeInstance(c);
    fprintf(stderr, "%ld steps; wall %.3f s (instantiate + initialise %.3f s)\n", k, wall,
            wall_init);
    printf("end t=%.6f track.x=%.17g track.y=%.17g track.length=%.17g speed=%.17g wall_s=%.3f\n",
           t, y[0], y[1], y[2], y[3], wall);
    printf("libpython in this process: %s\n", python ? "yes" : "no");
    fflush(stdout);
    fmi2_close(&f);
    return python ? 1 : 0;
}
