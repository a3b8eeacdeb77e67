/*
 * ski_json.c -- the ski JSON reader of the native contact FMU (see ski_json.h).
 *
 * Two passes over the text: the first checks the JSON syntax of the whole file (with the
 * messages of Python's json module, so a broken file reads the same from the FMU as from
 * ski_fmu.ski), the second walks the parsed-and-valid text for the fields the contact needs,
 * in ski_fmu.ski's order of checks. There is no tree: a value is an offset into the text.
 */
#include "ski_json.h"

#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_FILE_BYTES (64L * 1024L * 1024L)  /* a ski file is a few kB; refuse the absurd */
#define MAX_DEPTH 256                 /* nesting limit, so the recursion stays shallow */
#define MAX_KEY 64                    /* longest key compared (ours are short and ASCII) */
#define SHOWN_CHARS 60                /* how much of an offending value a message quotes */
#define NUMBER_CHARS 64               /* a number's text up to this long is read without malloc */
#define FIRST_READ 8192               /* the first read of a file (a ski file is about 7 kB) */
#define N_FIELDS 3

static const char *const FIELDS[N_FIELDS] = {"length_m", "width_front_m", "width_rear_m"};

typedef struct {
    const char *text;
    size_t len;
    const char *error;               /* the syntax error (Python's wording), or NULL */
    size_t error_pos;
} Parser;

static int message(char *msg, size_t size, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(msg, size, format, args);
    va_end(args);
    return -1;
}

/* ------------------------------------------------------------------ pass 1: the syntax */

static size_t skip_ws(const Parser *p, size_t i)
{
    while (i < p->len && (p->text[i] == ' ' || p->text[i] == '\t' || p->text[i] == '\n'
                          || p->text[i] == '\r'))
        i++;
    return i;
}

static int is_digit(char c)
{
    return c >= '0' && c <= '9';
}

static int is_hex(char c)
{
    return is_digit(c) || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
}

static int fail(Parser *p, const char *error, size_t pos)
{
    p->error = error;
    p->error_pos = pos;
    return 0;
}

static int starts(const Parser *p, size_t i, const char *word)
{
    size_t n = strlen(word);
    return i + n <= p->len && memcmp(p->text + i, word, n) == 0;
}

/* A string starting at the quote at i; *end is after the closing quote. */
static int parse_string(Parser *p, size_t i, size_t *end)
{
    size_t start = i++;
    while (i < p->len) {
        unsigned char c = (unsigned char)p->text[i];
        if (c == '"') {
            *end = i + 1;
            return 1;
        }
        if (c < 0x20)
            return fail(p, "Invalid control character at", i);
        if (c == '\\') {
            char e;
            if (i + 1 >= p->len)
                break;
            e = p->text[i + 1];
            if (e == 'u') {
                int k;
                for (k = 0; k < 4; k++)
                    if (i + 2 + k >= p->len || !is_hex(p->text[i + 2 + k]))
                        return fail(p, "Invalid \\uXXXX escape", i + 1);
                i += 6;
                continue;
            }
            if (strchr("\"\\/bfnrt", e) == NULL || e == '\0')
                return fail(p, "Invalid \\escape", i);
            i += 2;
            continue;
        }
        i++;
    }
    return fail(p, "Unterminated string starting at", start);
}

/* A number at i (JSON's grammar; also NaN, Infinity, -Infinity as Python's json reads them);
 * 0 if there is none (the caller reports "Expecting value"). */
static size_t number_end(const Parser *p, size_t i)
{
    size_t j = i;
    if (starts(p, i, "NaN"))
        return i + 3;
    if (starts(p, i, "Infinity"))
        return i + 8;
    if (starts(p, i, "-Infinity"))
        return i + 9;
    if (j < p->len && p->text[j] == '-')
        j++;
    if (j >= p->len || !is_digit(p->text[j]))
        return 0;
    if (p->text[j] == '0')
        j++;
    else
        while (j < p->len && is_digit(p->text[j]))
            j++;
    if (j + 1 < p->len && p->text[j] == '.' && is_digit(p->text[j + 1])) {
        j++;
        while (j < p->len && is_digit(p->text[j]))
            j++;
    }
    if (j < p->len && (p->text[j] == 'e' || p->text[j] == 'E')) {
        size_t k = j + 1;
        if (k < p->len && (p->text[k] == '+' || p->text[k] == '-'))
            k++;
        if (k < p->len && is_digit(p->text[k])) {
            while (k < p->len && is_digit(p->text[k]))
                k++;
            j = k;
        }
    }
    return j;
}

static int parse_value(Parser *p, size_t i, int depth, size_t *end);

static int parse_object(Parser *p, size_t i, int depth, size_t *end)
{
    i = skip_ws(p, i + 1);
    if (i < p->len && p->text[i] == '}') {
        *end = i + 1;
        return 1;
    }
    for (;;) {
        if (i >= p->len || p->text[i] != '"')
            return fail(p, "Expecting property name enclosed in double quotes", i);
        if (!parse_string(p, i, &i))
            return 0;
        i = skip_ws(p, i);
        if (i >= p->len || p->text[i] != ':')
            return fail(p, "Expecting ':' delimiter", i);
        if (!parse_value(p, skip_ws(p, i + 1), depth + 1, &i))
            return 0;
        i = skip_ws(p, i);
        if (i < p->len && p->text[i] == '}') {
            *end = i + 1;
            return 1;
        }
        if (i >= p->len || p->text[i] != ',')
            return fail(p, "Expecting ',' delimiter", i);
        i = skip_ws(p, i + 1);
    }
}

static int parse_array(Parser *p, size_t i, int depth, size_t *end)
{
    i = skip_ws(p, i + 1);
    if (i < p->len && p->text[i] == ']') {
        *end = i + 1;
        return 1;
    }
    for (;;) {
        if (!parse_value(p, i, depth + 1, &i))
            return 0;
        i = skip_ws(p, i);
        if (i < p->len && p->text[i] == ']') {
            *end = i + 1;
            return 1;
        }
        if (i >= p->len || p->text[i] != ',')
            return fail(p, "Expecting ',' delimiter", i);
        i = skip_ws(p, i + 1);
    }
}

/* a value starting at i (no leading white space); *end is just after it */
static int parse_value(Parser *p, size_t i, int depth, size_t *end)
{
    size_t j;
    if (depth > MAX_DEPTH)
        return fail(p, "nested too deeply", i);
    if (i >= p->len)
        return fail(p, "Expecting value", i);
    switch (p->text[i]) {
    case '{': return parse_object(p, i, depth, end);
    case '[': return parse_array(p, i, depth, end);
    case '"': return parse_string(p, i, end);
    default: break;
    }
    if (starts(p, i, "true") || starts(p, i, "null")) {
        *end = i + 4;
        return 1;
    }
    if (starts(p, i, "false")) {
        *end = i + 5;
        return 1;
    }
    j = number_end(p, i);
    if (j == 0)
        return fail(p, "Expecting value", i);
    *end = j;
    return 1;
}

static int line_of(const Parser *p, size_t pos)
{
    int line = 1;
    size_t i;
    for (i = 0; i < pos && i < p->len; i++)
        if (p->text[i] == '\n')
            line++;
    return line;
}

/* ------------------------------------------------------- pass 2: the fields, on valid text */

/* where the value at i ends (the text is valid: the syntax pass cannot fail here) */
static size_t value_end(const Parser *p, size_t i)
{
    Parser q = *p;
    size_t end = i;
    parse_value(&q, i, 0, &end);
    return end;
}

/* The decoded text of the string at i (ASCII escapes and \u00XX; longer code points become
 * '?': keys compared here are ASCII). Returns the decoded length (may exceed size - 1: then it
 * is cut). */
static size_t decode_string(const Parser *p, size_t i, char *out, size_t size)
{
    size_t n = 0;
    i++;
    while (p->text[i] != '"') {
        char c = p->text[i];
        if (c == '\\') {
            char e = p->text[i + 1];
            if (e == 'u') {
                char hex[5];
                unsigned long code;
                memcpy(hex, p->text + i + 2, 4);
                hex[4] = '\0';
                code = strtoul(hex, NULL, 16);
                c = code < 0x80 ? (char)code : '?';
                i += 6;
            } else {
                static const char from[] = "\"\\/bfnrt", to[] = "\"\\/\b\f\n\r\t";
                c = to[strchr(from, e) - from];
                i += 2;
            }
        } else {
            i++;
        }
        if (n + 1 < size)
            out[n] = c;
        n++;
    }
    if (size > 0)
        out[n < size ? n : size - 1] = '\0';
    return n;
}

/* The value of the last member `key` of the object at i (Python's json keeps the last of
 * duplicate keys), or 0 if there is none. */
static size_t member(const Parser *p, size_t i, const char *key)
{
    size_t found = 0;
    i = skip_ws(p, i + 1);
    while (p->text[i] == '"') {
        char name[MAX_KEY];
        size_t n = decode_string(p, i, name, sizeof name);
        size_t v = skip_ws(p, skip_ws(p, value_end(p, i)) + 1);
        if (n < sizeof name && strcmp(name, key) == 0)
            found = v;
        i = skip_ws(p, value_end(p, v));
        if (p->text[i] == ',')
            i = skip_ws(p, i + 1);
    }
    return found;
}

/* the elements of the array at i: their count, and the offsets of the first `max` of them */
static int elements(const Parser *p, size_t i, size_t *at, int max)
{
    int n = 0;
    i = skip_ws(p, i + 1);
    while (p->text[i] != ']') {
        if (n < max)
            at[n] = i;
        n++;
        i = skip_ws(p, value_end(p, i));
        if (p->text[i] == ',')
            i = skip_ws(p, i + 1);
    }
    return n;
}

/* the Python type name of the value at i, as ski_fmu.ski's messages give it */
static const char *type_name(const Parser *p, size_t i)
{
    size_t j, end;
    switch (p->text[i]) {
    case '{': return "dict";
    case '[': return "list";
    case '"': return "str";
    case 't': case 'f': return "bool";
    case 'n': return "NoneType";
    default: break;
    }
    end = value_end(p, i);
    for (j = i; j < end; j++)
        if (strchr(".eENI", p->text[j]) != NULL)
            return "float";
    return "int";
}

/* the value at i the way Python's repr shows it, cut to SHOWN_CHARS */
static const char *shown(const Parser *p, size_t i, char *buf, size_t size)
{
    size_t end = value_end(p, i), n = end - i;
    const char *dots = n > SHOWN_CHARS ? "..." : "";
    if (n > SHOWN_CHARS)
        n = SHOWN_CHARS;
    if (starts(p, i, "true"))
        snprintf(buf, size, "True");
    else if (starts(p, i, "false"))
        snprintf(buf, size, "False");
    else if (starts(p, i, "null"))
        snprintf(buf, size, "None");
    else if (starts(p, i, "NaN"))
        snprintf(buf, size, "nan");
    else if (starts(p, i, "Infinity"))
        snprintf(buf, size, "inf");
    else if (starts(p, i, "-Infinity"))
        snprintf(buf, size, "-inf");
    else if (p->text[i] == '"') {
        char s[SHOWN_CHARS + 1];
        size_t len = decode_string(p, i, s, sizeof s);
        snprintf(buf, size, "'%s%s'", s, len > SHOWN_CHARS ? "..." : "");
    } else
        snprintf(buf, size, "%.*s%s", (int)n, p->text + i, dots);
    return buf;
}

/* The number at i, read in the C locale's format whatever the host's locale (strtod follows
 * LC_NUMERIC: a host running with a decimal comma would read "0.15" as 0). */
static double read_number(const Parser *p, size_t i)
{
    char small[NUMBER_CHARS];
    char *buf = small;
    size_t n = value_end(p, i) - i, k;
    const char *point = localeconv()->decimal_point;
    double v;
    if (starts(p, i, "NaN"))
        return NAN;
    if (starts(p, i, "Infinity"))
        return INFINITY;
    if (starts(p, i, "-Infinity"))
        return -INFINITY;
    if (n >= sizeof small && (buf = (char *)malloc(n + 1)) == NULL)
        return NAN;                 /* out of memory: refused as "must be finite" */
    memcpy(buf, p->text + i, n);
    buf[n] = '\0';
    if (point != NULL && point[0] != '\0' && point[0] != '.')
        for (k = 0; k < n; k++)
            if (buf[k] == '.')
                buf[k] = point[0];
    v = strtod(buf, NULL);          /* overflow gives HUGE_VAL: "must be finite", as Python */
    if (buf != small)
        free(buf);
    return v;
}

/* ski_fmu.ski.check_number(..., positive=True) */
static int positive_number(const Parser *p, size_t i, const char *where, int seg,
                           const char *field, double *out, char *msg, size_t size)
{
    char b[SHOWN_CHARS + 8];
    double v;
    char c = p->text[i];
    if (!(c == '-' || is_digit(c) || c == 'N' || c == 'I'))
        return message(msg, size, "%s: segments[%d].%s must be a number, got %s", where, seg,
                       field, shown(p, i, b, sizeof b));
    v = read_number(p, i);
    if (!isfinite(v))
        return message(msg, size, "%s: segments[%d].%s must be finite, got %s", where, seg,
                       field, isnan(v) ? "nan" : v > 0 ? "inf" : "-inf");
    if (v <= 0.0)
        return message(msg, size, "%s: segments[%d].%s must be positive, got %s", where, seg,
                       field, shown(p, i, b, sizeof b));
    *out = v;
    return 0;
}

int ski_json_parse(const char *text, size_t len, const char *where, skc_ski *ski, char *msg,
                   size_t msg_size)
{
    Parser p;
    size_t root, end, name, segs, at[SKC_N_SEGMENTS];
    const char *const keys[2] = {"name", "segments"};
    int k, i, n;
    p.text = text;
    p.len = len;
    p.error = NULL;
    p.error_pos = 0;
    root = skip_ws(&p, 0);
    if (parse_value(&p, root, 0, &end) && skip_ws(&p, end) < len)
        fail(&p, "Extra data", skip_ws(&p, end));
    if (p.error != NULL)
        return message(msg, msg_size, "%s: not valid JSON (line %d: %s)", where,
                       line_of(&p, p.error_pos), p.error);
    if (text[root] != '{')
        return message(msg, msg_size, "%s: the top level must be a JSON object", where);
    for (k = 0; k < 2; k++)
        if (member(&p, root, keys[k]) == 0)
            return message(msg, msg_size, "%s: missing key '%s'", where, keys[k]);
    name = member(&p, root, "name");
    if (text[name] != '"' || text[name + 1] == '"')
        return message(msg, msg_size, "%s: 'name' must be a non-empty string", where);
    segs = member(&p, root, "segments");
    n = text[segs] == '[' ? elements(&p, segs, at, SKC_N_SEGMENTS) : -1;
    if (n != SKC_N_SEGMENTS) {
        char got[16];
        if (n >= 0)
            snprintf(got, sizeof got, "%d", n);
        return message(msg, msg_size, "%s: 'segments' must list %d segments (seg[0] shovel, "
                       "then 18 front to tail), got %s", where, SKC_N_SEGMENTS,
                       n >= 0 ? got : type_name(&p, segs));
    }
    for (i = 0; i < SKC_N_SEGMENTS; i++) {
        double *dest[N_FIELDS];
        dest[0] = &ski->length[i];
        dest[1] = &ski->width_front[i];
        dest[2] = &ski->width_rear[i];
        if (text[at[i]] != '{')
            return message(msg, msg_size, "%s: segments[%d] must be an object", where, i);
        for (k = 0; k < N_FIELDS; k++) {
            size_t v = member(&p, at[i], FIELDS[k]);
            if (v == 0)
                return message(msg, msg_size, "%s: segments[%d] is missing '%s'", where, i,
                               FIELDS[k]);
            if (positive_number(&p, v, where, i, FIELDS[k], dest[k], msg, msg_size) != 0)
                return -1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------------------ files */

static int read_file(FILE *file, const char *where, char **text, size_t *len, char *msg,
                     size_t size)
{
    size_t cap = FIRST_READ, n = 0;
    char *buf = (char *)malloc(cap);
    while (buf != NULL) {
        size_t got = fread(buf + n, 1, cap - n, file);
        n += got;
        if (got == 0 || n < cap)
            break;
        if ((long)cap >= MAX_FILE_BYTES) {
            free(buf);
            return message(msg, size, "%s: cannot read ski file (larger than %ld bytes)",
                           where, MAX_FILE_BYTES);
        }
        cap *= 2;
        {
            char *bigger = (char *)realloc(buf, cap);
            if (bigger == NULL)
                free(buf);
            buf = bigger;
        }
    }
    if (buf == NULL)
        return message(msg, size, "%s: cannot read ski file (out of memory)", where);
    if (ferror(file)) {
        int e = errno;
        free(buf);
        return message(msg, size, "%s: cannot read ski file (%s)", where, strerror(e));
    }
    *text = buf;
    *len = n;
    return 0;
}

/* ski_fmu.datafile.read_data_json: a bare name that is shipped, else a path */
static int is_shipped(const char *name, const char *const shipped[], int n_shipped)
{
    size_t len = strlen(name);
    int i;
    if (strchr(name, '/') != NULL || strchr(name, '\\') != NULL
            || (len >= 5 && strcmp(name + len - 5, ".json") == 0))
        return 0;
    for (i = 0; i < n_shipped; i++)
        if (strcmp(name, shipped[i]) == 0)
            return 1;
    return 0;
}

int ski_json_load(const char *name_or_path, const char *resource_dir,
                  const char *const shipped[], int n_shipped, skc_ski *ski, char *msg,
                  size_t msg_size)
{
    char where[SKI_JSON_MESSAGE_MAX / 2];
    char *path = NULL, *text = NULL;
    FILE *file;
    size_t len = 0;
    int status;
    if (is_shipped(name_or_path, shipped, n_shipped)) {
        size_t n;
        if (resource_dir == NULL)
            return message(msg, msg_size, "ski '%s' is shipped in the FMU's resources, but the "
                           "host gave no resource location", name_or_path);
        n = strlen(resource_dir) + strlen(name_or_path) + sizeof ".json";
        path = (char *)malloc(n);
        if (path == NULL)
            return message(msg, msg_size, "ski '%s': out of memory", name_or_path);
        snprintf(path, n, "%s%s.json", resource_dir, name_or_path);
        snprintf(where, sizeof where, "ski '%s'", name_or_path);
    } else {
        snprintf(where, sizeof where, "%s", name_or_path);
    }
    errno = 0;
    file = fopen(path != NULL ? path : name_or_path, "rb");
    if (file == NULL) {
        int e = errno;
        if (path == NULL && (e == ENOENT || e == 0 || name_or_path[0] == '\0')) {
            char names[SKI_JSON_MESSAGE_MAX / 4] = "";
            int i;
            for (i = 0; i < n_shipped; i++) {
                size_t used = strlen(names);
                snprintf(names + used, sizeof names - used, "%s%s", i > 0 ? ", " : "",
                         shipped[i]);
            }
            return message(msg, msg_size, "unknown ski '%s': not a shipped ski (%s) and no "
                           "such file", name_or_path, names);
        }
        if (path != NULL)
            status = message(msg, msg_size, "%s: cannot read ski file %s (%s)", where, path,
                             strerror(e));
        else
            status = message(msg, msg_size, "%s: cannot read ski file (%s)", where,
                             strerror(e));
        free(path);
        return status;
    }
    status = read_file(file, where, &text, &len, msg, msg_size);
    fclose(file);
    free(path);
    if (status != 0)
        return status;
    status = ski_json_parse(text, len, where, ski, msg, msg_size);
    free(text);
    return status;
}
