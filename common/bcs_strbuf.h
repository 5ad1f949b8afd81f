/* bcs_strbuf.h - a growable text buffer for the JSON and canonical texts the stages write.
 *
 * A zero-initialised bcs_sbuf is empty; bcs_sb_printf appends, and on a failed allocation sets
 * oom and ignores everything after (the writer checks oom once at the end and frees s).
 */
#ifndef BCS_STRBUF_H
#define BCS_STRBUF_H

#include <stddef.h>

typedef struct bcs_sbuf {
  char *s;
  size_t n, cap;
  int oom;
} bcs_sbuf;

void bcs_sb_printf(bcs_sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Append s as a JSON string literal (quotes, backslashes and control characters escaped). */
void bcs_sb_json_str(bcs_sbuf *b, const char *s);

/* The folder of the project's run-time data: $BCS_DATA_DIR, else the build's data folder. */
const char *bcs_data_dir(void);

#endif
