/*
 * model.c -- the hooks of the native SkierSchedule FMU (see model.h): a schedule table read
 * from the String parameter `schedule` (a CSV path; empty: resources/schedule.csv, the table
 * built in by ski-fmu build), played as the outputs edge_angle_deg and lean_m.
 *
 * The file format and its checks are DESIGN 7's, as ski_fmu.schedule.load_schedule reads them
 * (the same rules and messages that name the file and the line): a header naming t_s,
 * edge_angle_deg and lean_m (any order, other columns ignored), '#' lines and blank lines
 * skipped, one row of three finite numbers per time, t_s strictly increasing from 0, |edge| <=
 * 80 deg, |lean| <= 0.5 m, the first edge angle > 0. Quoted CSV cells are not read (the
 * format's numbers need none). The value at time t is numpy.interp's: linear between rows
 * (slope * (t - t_k) + v_k, the row's own value at its time), the first row's before it and
 * the last row's after it; tests/test_schedule_fmu.py checks it against Schedule.at to the bit.
 *
 * After initialisation the outputs are the table at t = 0; a doStep from t of h sets them to
 * the table at t + h, so that a fixed-step master hands the Sledge the value at the start of
 * each of its steps.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define BUILT_IN "schedule.csv"          /* the table in resources/ */
#define MAX_EDGE_DEG 80.0                /* ski_fmu.schedule.MAX_EDGE_DEG */
#define MAX_LEAN_M 0.5                   /* ski_fmu.schedule.MAX_LEAN_M */
#define MAX_CELLS 64                     /* columns of a line read */
#define LINE_MAX_LEN 4096

static const char *const COLUMNS[3] = {"t_s", "edge_angle_deg", "lean_m"};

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

/* ------------------------------------------------------------------------------ the table */

void freeModelPhysics(ModelInstance *comp)
{
    ModelPhysics *ph = &comp->physics;
    free(ph->t);
    free(ph->edge);
    free(ph->lean);
    ph->t = ph->edge = ph->lean = NULL;
    ph->n = 0;
    ph->source[0] = '\0';
}

static bool blank(const char *s)
{
    while (*s == ' ' || *s == '\t' || *s == '\r')
        s++;
    return *s == '\0';
}

/* cells of a line, split at commas in place, each stripped of white space */
static int cells(char *line, char *cell[], int max)
{
    int n = 0;
    char *p = line;
    for (;;) {
        char *comma = strchr(p, ','), *end;
        if (comma != NULL)
            *comma = '\0';
        while (*p == ' ' || *p == '\t')
            p++;
        end = p + strlen(p);
        while (end > p && (end[-1] == ' ' || end[-1] == '\t' || end[-1] == '\r'))
            *--end = '\0';
        if (n < max)
            cell[n++] = p;
        if (comma == NULL)
            return n;
        p = comma + 1;
    }
}

/* a cell as a number, as Python's float(): the whole cell */
static bool number(const char *s, double *x)
{
    char *end;
    if (*s == '\0')
        return false;
    *x = strtod(s, &end);
    return *end == '\0';
}

/* Reads the table of `path`; an Error naming the file and the line. */
static Status readTable(ModelInstance *comp, const char *path)
{
    ModelPhysics *ph = &comp->physics;
    FILE *f = fopen(path, "r");
    char line[LINE_MAX_LEN], copy[LINE_MAX_LEN];
    int idx[3] = {-1, -1, -1}, lineNo = 0, cap = 0, n = 0, header = 0, k;
    double *t = NULL, *b = NULL, *lean = NULL;
    Status status = OK;
    if (f == NULL) {
        logError(comp, "schedule: %s: cannot read the schedule (no such file, or not readable)",
                 path);
        return Error;
    }
    while (status == OK && fgets(line, sizeof line, f) != NULL) {
        char *cell[MAX_CELLS];
        int nc, i;
        lineNo++;
        line[strcspn(line, "\n")] = '\0';
        snprintf(copy, sizeof copy, "%s", line);
        nc = cells(line, cell, MAX_CELLS);
        for (i = 0; i < nc && blank(cell[i]); i++)
            ;
        if (i == nc || cell[0][0] == '#')
            continue;                       /* a blank line or a comment */
        if (!header) {
            header = 1;
            for (k = 0; k < 3; k++)
                for (i = 0; i < nc && idx[k] < 0; i++)
                    if (strcmp(cell[i], COLUMNS[k]) == 0)
                        idx[k] = i;
            if (idx[0] < 0 || idx[1] < 0 || idx[2] < 0) {
                logError(comp, "schedule: %s: the header must name t_s, edge_angle_deg, lean_m; "
                         "missing %s%s%s", path, idx[0] < 0 ? "t_s " : "",
                         idx[1] < 0 ? "edge_angle_deg " : "", idx[2] < 0 ? "lean_m" : "");
                status = Error;
            }
            continue;
        }
        if (n == cap) {
            double *t2, *b2, *l2;
            cap = cap ? 2 * cap : 64;
            t2 = (double *)realloc(t, (size_t)cap * sizeof(double));
            t = t2 != NULL ? t2 : t;
            b2 = (double *)realloc(b, (size_t)cap * sizeof(double));
            b = b2 != NULL ? b2 : b;
            l2 = (double *)realloc(lean, (size_t)cap * sizeof(double));
            lean = l2 != NULL ? l2 : lean;
            if (t2 == NULL || b2 == NULL || l2 == NULL) {
                logError(comp, "schedule: %s: out of memory", path);
                status = Error;
                break;
            }
        }
        if (idx[0] >= nc || idx[1] >= nc || idx[2] >= nc || !number(cell[idx[0]], &t[n])
                || !number(cell[idx[1]], &b[n]) || !number(cell[idx[2]], &lean[n])) {
            logError(comp, "schedule: %s: line %d: three numbers t_s,edge_angle_deg,lean_m "
                     "expected, got '%s'", path, lineNo, copy);
            status = Error;
        } else if (!(isfinite(t[n]) && isfinite(b[n]) && isfinite(lean[n]))) {
            logError(comp, "schedule: %s: line %d: values must be finite", path, lineNo);
            status = Error;
        }
        n++;
    }
    fclose(f);
    if (status == OK && !header) {
        logError(comp, "schedule: %s: empty (needs the header t_s,edge_angle_deg,lean_m and "
                 "rows)", path);
        status = Error;
    } else if (status == OK && n == 0) {
        logError(comp, "schedule: %s: no rows after the header", path);
        status = Error;
    }
    /* the table's rules (ski_fmu.schedule.Schedule) */
    if (status == OK && t[0] != 0.0) {
        logError(comp, "schedule: %s: the first row must be at t_s = 0, got %g", path, t[0]);
        status = Error;
    }
    for (k = 1; status == OK && k < n; k++)
        if (!(t[k] > t[k - 1])) {
            logError(comp, "schedule: %s: t_s must increase strictly (row %d: %g after %g)", path,
                     k + 1, t[k], t[k - 1]);
            status = Error;
        }
    for (k = 0; status == OK && k < n; k++) {
        if (fabs(b[k]) > MAX_EDGE_DEG) {
            logError(comp, "schedule: %s: |edge_angle_deg| must be <= %g, got %g", path,
                     MAX_EDGE_DEG, b[k]);
            status = Error;
        } else if (fabs(lean[k]) > MAX_LEAN_M) {
            logError(comp, "schedule: %s: |lean_m| must be <= %g m, got %g", path, MAX_LEAN_M,
                     lean[k]);
            status = Error;
        }
    }
    if (status == OK && !(b[0] > 0.0)) {
        logError(comp, "schedule: %s: the run starts on the skis' left edges (edge_angle_deg > 0 "
                 "at t_s = 0, got %g); mirror the schedule for a right turn first", path, b[0]);
        status = Error;
    }
    if (status != OK) {
        free(t);
        free(b);
        free(lean);
        return status;
    }
    freeModelPhysics(comp);
    ph->t = t;
    ph->edge = b;
    ph->lean = lean;
    ph->n = n;
    snprintf(ph->source, sizeof ph->source, "%s", path);
    logEvent(comp, "schedule: read %d rows from %s", n, path);
    return OK;
}

/* the table's file: the parameter, or the built-in table */
static Status tableFile(ModelInstance *comp, char *path, size_t size)
{
    const char *name = M(strings)[SLOT_SCHEDULE];
    while (*name == ' ')
        name++;
    if (*name != '\0' && !blank(name)) {
        if (strlen(name) >= size)
            return Error;
        strcpy(path, name);        /* a relative path: from the host's working directory */
        return OK;
    }
    if (comp->resourcePath == NULL) {
        logError(comp, "schedule: empty, and the host gave no resource location for the "
                 "built-in table");
        return Error;
    }
    if (strlen(comp->resourcePath) + sizeof BUILT_IN > size)
        return Error;
    strcpy(path, comp->resourcePath);
    strcat(path, BUILT_IN);
    return OK;
}

static Status ensureTable(ModelInstance *comp)
{
    char path[STRING_MAX_LEN + 64];
    if (tableFile(comp, path, sizeof path) != OK)
        return Error;
    if (comp->physics.n > 0 && strcmp(path, comp->physics.source) == 0)
        return OK;
    return readTable(comp, path);
}

/* numpy.interp(x, t, v) for the table's column v */
static double interp(const ModelPhysics *ph, const double *v, double x)
{
    int lo = 0, hi = ph->n - 1;
    double slope;
    if (!(x > ph->t[0]))
        return v[0];
    if (x >= ph->t[hi])
        return v[hi];
    while (hi - lo > 1) {                   /* t[lo] <= x < t[hi] */
        const int mid = (lo + hi) / 2;
        if (ph->t[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    if (x == ph->t[lo])
        return v[lo];
    slope = (v[lo + 1] - v[lo]) / (ph->t[lo + 1] - ph->t[lo]);
    return slope * (x - ph->t[lo]) + v[lo];
}

static void play(ModelInstance *comp, double t)
{
    M(real)[SLOT_EDGE_ANGLE_DEG] = interp(&comp->physics, comp->physics.edge, t);
    M(real)[SLOT_LEAN_M] = interp(&comp->physics, comp->physics.lean, t);
}

/* in initialisation: the table (read again when `schedule` changed) at t = 0 */
Status calculateValues(ModelInstance *comp)
{
    if (comp->state & (Instantiated | InitializationMode)) {
        if (ensureTable(comp) != OK)
            return Error;
        play(comp, 0.0);
    }
    comp->isDirtyValues = false;
    return OK;
}

Status stepModel(ModelInstance *comp, double t, double h)
{
    if (comp->physics.n == 0) {
        logError(comp, "DoStep before the schedule was read (initialise the FMU first)");
        return Error;
    }
    play(comp, t + h);
    return OK;
}

Status restoredModelData(ModelInstance *comp)
{
    return ensureTable(comp);      /* the state's `schedule`; its outputs come with ModelData */
}

/* ------------------------------------------------------------------ no discrete state */

bool hasDiscreteState(ModelInstance *comp)
{
    UNUSED(comp);
    return false;
}

Status advanceDiscreteState(ModelInstance *comp)
{
    UNUSED(comp);
    return OK;
}

void clearDiscreteState(ModelInstance *comp)
{
    UNUSED(comp);
}

size_t discreteStateSize(ModelInstance *comp)
{
    UNUSED(comp);
    return 0;
}

void saveDiscreteState(ModelInstance *comp, void *dest)
{
    UNUSED(comp);
    UNUSED(dest);
}

Status restoreDiscreteState(ModelInstance *comp, const void *src, size_t size)
{
    UNUSED(comp);
    UNUSED(src);
    return size == 0 ? OK : Error;
}

bool validDiscreteState(void *src, size_t size)
{
    UNUSED(src);
    return size == 0;
}
