/* bcs_strbuf.c - see bcs_strbuf.h. */
#include "bcs_strbuf.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

void bcs_sb_printf(bcs_sbuf *b, const char *fmt, ...) {
  if (b->oom) return;
  for (;;) {
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(b->s ? b->s + b->n : NULL, b->s ? b->cap - b->n : 0, fmt, ap);
    va_end(ap);
    if (k < 0) {
      b->oom = 1;
      return;
    }
    if (b->s && b->n + (size_t)k < b->cap) {
      b->n += (size_t)k;
      return;
    }
    size_t nc = b->cap ? b->cap * 2 : 4096;
    while (nc < b->n + (size_t)k + 1) nc *= 2;
    char *ns = realloc(b->s, nc);
    if (!ns) {
      b->oom = 1;
      return;
    }
    b->s = ns;
    b->cap = nc;
  }
}

void bcs_sb_json_str(bcs_sbuf *b, const char *s) {
  bcs_sb_printf(b, "\"");
  for (const unsigned char *c = (const unsigned char *)s; *c; c++) {
    if (*c == '"' || *c == '\\') bcs_sb_printf(b, "\\%c", *c);
    else if (*c < 0x20) bcs_sb_printf(b, "\\u%04x", *c);
    else bcs_sb_printf(b, "%c", *c);
  }
  bcs_sb_printf(b, "\"");
}

const char *bcs_data_dir(void) {
  const char *d = getenv("BCS_DATA_DIR");
  if (d && *d) return d;
#ifdef BCS_DATA_DIR
  return BCS_DATA_DIR;
#else
  return "data";
#endif
}
