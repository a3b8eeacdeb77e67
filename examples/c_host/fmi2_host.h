/* What the two plain C hosts here (host.c, system_host.c) share to load an FMI 2.0 FMU as an
 * MBS tool does: read what they need from the extracted FMU's modelDescription.xml, dlopen
 * binaries/linux64/<modelIdentifier>.so, look the FMI functions up by name, and log what the
 * FMU logs. Header-only (static functions): each host is one C file and this header, built with
 * one gcc line (run.sh, run_system.sh). The FMI headers come with the FMU (its sources/), or
 * from fmu_src/include. A host defines _XOPEN_SOURCE 700 before its first include (realpath,
 * dlopen: POSIX 2008, beyond C99). */
#ifndef FMI2_HOST_H
#define FMI2_HOST_H

#include <dlfcn.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"      /* the FMI 2.0 standard headers */

#ifndef PATH_MAX
#define PATH_MAX 4096
#endif

static const char *fmi2_status_name(fmi2Status s) {
    switch (s) {
    case fmi2OK: return "fmi2OK";
    case fmi2Warning: return "fmi2Warning";
    case fmi2Discard: return "fmi2Discard";
    case fmi2Error: return "fmi2Error";
    case fmi2Fatal: return "fmi2Fatal";
    case fmi2Pending: return "fmi2Pending";
    }
    return "(not an fmi2Status)";
}

/* The FMI 2.0 logger; componentEnvironment is the FILE * to write to (NULL: stderr), so each
 * host puts the FMU's messages beside its own output. The message is printed as it comes and
 * not used as a printf format, though FMI 2.0 says it is one: an FMPy container forwards its
 * components' messages already formatted, and one with a '%' in it would then read arguments
 * that were never passed. (The native contact FMU doubles its '%', so it reads right either
 * way.) */
static void fmi2_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    FILE *out = env ? (FILE *)env : stderr;
    fprintf(out, "[%s, %s, %s] %s\n", name ? name : "?", fmi2_status_name(status),
            category ? category : "", message ? message : "");
    fflush(out);
}

static char *read_text(const char *path) {
    FILE *f = fopen(path, "rb");
    char *text;
    long n;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    rewind(f);
    text = n < 0 ? NULL : malloc((size_t)n + 1);
    if (text && fread(text, 1, (size_t)n, f) != (size_t)n) { free(text); text = NULL; }
    if (text) text[n] = '\0';
    fclose(f);
    return text;
}

/* The value of attribute `attr` in the first XML element that contains `key` and has that
 * attribute; key is an element's start ("<CoSimulation") or an attribute (" name=\"x\"": an
 * enumeration's Item may have a variable's name, so the search goes on past elements without
 * the attribute). The element reaches from the '<' before the key to the next '>'. Enough for
 * the model descriptions FMU exporters write (no '>' inside attribute values, no entities in
 * the values read here); not an XML parser. */
static int xml_attribute(const char *xml, const char *key, const char *attr, char *out,
                         size_t n) {
    char want[128];
    const char *p, *start, *end, *a, *q;
    snprintf(want, sizeof want, " %s=\"", attr);
    for (p = strstr(xml, key); p; p = strstr(p + 1, key)) {
        for (start = p; start > xml && *start != '<'; start--) {}
        end = strchr(p, '>');
        if (!end) break;
        for (a = strstr(start, want); a && a < end; a = strstr(a + 1, want)) {
            a += strlen(want);
            q = strchr(a, '"');
            if (!q || q > end) break;
            snprintf(out, n, "%.*s", (int)(q - a), a);
            return 1;
        }
    }
    return 0;
}

/* the value reference of the variable `name`; exits if there is none (a host cannot go on) */
static fmi2ValueReference vr_of(const char *xml, const char *name) {
    char key[160], buf[32];
    snprintf(key, sizeof key, " name=\"%s\"", name);
    if (!xml_attribute(xml, key, "valueReference", buf, sizeof buf)) {
        fprintf(stderr, "no variable %s in modelDescription.xml\n", name);
        exit(1);
    }
    return (fmi2ValueReference)strtoul(buf, NULL, 10);
}

/* an extracted FMU: its model description, the resources URI, the loaded binary, the FMI 2.0
 * functions the hosts call */
typedef struct {
    char *xml;                  /* modelDescription.xml */
    char guid[128];
    char model_identifier[128];
    char uri[3 * PATH_MAX + 16]; /* file:// URI of the resources folder, as fmi2Instantiate wants */
    void *lib;
    fmi2InstantiateTYPE *fmi2Instantiate;
    fmi2SetupExperimentTYPE *fmi2SetupExperiment;
    fmi2EnterInitializationModeTYPE *fmi2EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *fmi2ExitInitializationMode;
    fmi2GetRealTYPE *fmi2GetReal;
    fmi2SetRealTYPE *fmi2SetReal;
    fmi2SetIntegerTYPE *fmi2SetInteger;
    fmi2DoStepTYPE *fmi2DoStep;
    fmi2TerminateTYPE *fmi2Terminate;
    fmi2FreeInstanceTYPE *fmi2FreeInstance;
} Fmi2Fmu;

/* file:// URI of an absolute path: bytes other than unreserved ones and '/' percent-encoded
 * (RFC 3986), since a path may hold spaces and an importer parses the URI strictly */
static void file_uri(const char *path, char *out, size_t n) {
    static const char hex[] = "0123456789ABCDEF";
    size_t j = (size_t)snprintf(out, n, "file://");
    const unsigned char *p;
    for (p = (const unsigned char *)path; *p && j + 4 < n; p++) {
        if ((*p >= 'A' && *p <= 'Z') || (*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9') ||
            strchr("-._~/", *p)) {
            out[j++] = (char)*p;
        } else {
            out[j++] = '%';
            out[j++] = hex[*p >> 4];
            out[j++] = hex[*p & 15];
        }
    }
    out[j] = '\0';
}

/* POSIX: dlsym's object pointer may be stored into a function pointer this way */
#define FMI2_LOOKUP(f, name) \
    if (!(*(void **)&(f)->name = dlsym((f)->lib, #name))) { \
        fprintf(stderr, "the FMU's binary has no %s\n", #name); \
        return 0; \
    }

/* Read FMU_DIR/modelDescription.xml (FMI 2.0, Co-Simulation), load the binary of its
 * modelIdentifier and look the functions up: 1, or 0 with the reason on stderr. */
static int fmi2_open(Fmi2Fmu *f, const char *fmu_dir) {
    char dir[PATH_MAX], path[PATH_MAX + 256], version[16];
    memset(f, 0, sizeof *f);
    if (!realpath(fmu_dir, dir)) { fprintf(stderr, "no folder %s\n", fmu_dir); return 0; }
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    if (!(f->xml = read_text(path))) { fprintf(stderr, "cannot read %s\n", path); return 0; }
    if (!xml_attribute(f->xml, "<fmiModelDescription", "fmiVersion", version, sizeof version) ||
        strcmp(version, "2.0") != 0) {
        fprintf(stderr, "%s: not an FMI 2.0 model description\n", path);
        return 0;
    }
    xml_attribute(f->xml, "<fmiModelDescription", "guid", f->guid, sizeof f->guid);
    if (!xml_attribute(f->xml, "<CoSimulation", "modelIdentifier", f->model_identifier,
                       sizeof f->model_identifier)) {
        fprintf(stderr, "%s: no CoSimulation interface\n", path);
        return 0;
    }
    snprintf(path, sizeof path, "%s/resources", dir);
    file_uri(path, f->uri, sizeof f->uri);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, f->model_identifier);
    if (!(f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL))) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 0;
    }
    FMI2_LOOKUP(f, fmi2Instantiate)
    FMI2_LOOKUP(f, fmi2SetupExperiment)
    FMI2_LOOKUP(f, fmi2EnterInitializationMode)
    FMI2_LOOKUP(f, fmi2ExitInitializationMode)
    FMI2_LOOKUP(f, fmi2GetReal)
    FMI2_LOOKUP(f, fmi2SetReal)
    FMI2_LOOKUP(f, fmi2SetInteger)
    FMI2_LOOKUP(f, fmi2DoStep)
    FMI2_LOOKUP(f, fmi2Terminate)
    FMI2_LOOKUP(f, fmi2FreeInstance)
    return 1;
}

static void fmi2_close(Fmi2Fmu *f) {
    if (f->lib) dlclose(f->lib);
    free(f->xml);
    memset(f, 0, sizeof *f);
}

/* 1 if a libpython is mapped into this process (an FMU that embeds Python brings one) */
static int libpython_mapped(void) {
    char line[4096 + 256];
    int found = 0;
    FILE *maps = fopen("/proc/self/maps", "r");
    while (maps && fgets(line, sizeof line, maps))
        if (strstr(line, "libpython")) found = 1;
    if (maps) fclose(maps);
    return found;
}

#endif
