/*
 * ski_json.h -- reads what the contact needs from a ski definition (DESIGN 3, the JSON format
 * of ski_fmu/ski.py): the name and the 19 segments' length_m, width_front_m and width_rear_m.
 *
 * The checks and messages are those of ski_fmu.ski.load_ski as far as these fields go (the
 * joints, masses and binding segments are the multibody model's and are not read here). A
 * message names the file and the field, e.g.
 *   "my_ski.json: segments[3].width_rear_m must be positive, got -0.07"
 *   "unknown ski 'NOPE': not a shipped ski (WC, XT) and no such file"
 * C99 and libc only; no global state.
 */
#ifndef SKI_JSON_H
#define SKI_JSON_H

#include <stddef.h>

#include "ski_contact.h"

#define SKI_JSON_MESSAGE_MAX 1024    /* enough for a message quoting a long path */

/* The ski `name_or_path`: a shipped name (one of shipped[0 .. n_shipped-1], read from
 * <resource_dir><name>.json; resource_dir ends in a separator, may be NULL) or the path of a
 * ski JSON file. Returns 0 and fills *ski, or -1 with a one-line message in msg. */
int ski_json_load(const char *name_or_path, const char *resource_dir,
                  const char *const shipped[], int n_shipped, skc_ski *ski, char *msg,
                  size_t msg_size);

/* The same from the text of a file (len bytes, need not be terminated); `where` names it in
 * messages (a path, or "ski 'WC'"). */
int ski_json_parse(const char *text, size_t len, const char *where, skc_ski *ski, char *msg,
                   size_t msg_size);

#endif /* SKI_JSON_H */
