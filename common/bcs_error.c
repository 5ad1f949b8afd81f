#include "bcs_error.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

void bcs_err_clear(bcs_err *e) {
  if (!e) return;
  e->code = BCS_OK;
  e->msg[0] = '\0';
}

int bcs_fail(bcs_err *e, int code, const char *fmt, ...) {
  if (!e) return code;
  e->code = code;
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(e->msg, sizeof e->msg, fmt, ap);
  va_end(ap);
  return code;
}

int bcs_err_context(bcs_err *e, const char *fmt, ...) {
  if (!e) return BCS_ELIB;
  char ctx[512], old[BCS_ERR_MSG];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(ctx, sizeof ctx, fmt, ap);
  va_end(ap);
  memcpy(old, e->msg, sizeof old);
  size_t n = strlen(ctx);
  if (n > sizeof e->msg - 3) n = sizeof e->msg - 3;
  memcpy(e->msg, ctx, n);
  e->msg[n] = ':';
  e->msg[n + 1] = ' ';
  size_t rest = sizeof e->msg - n - 3, m = strlen(old);
  if (m > rest) m = rest;
  memcpy(e->msg + n + 2, old, m);
  e->msg[n + 2 + m] = '\0';
  return e->code;
}

const char *bcs_status_name(int code) {
  switch (code) {
    case BCS_OK: return "ok";
    case BCS_EINPUT: return "input error";
    case BCS_EIO: return "I/O error";
    case BCS_ENOMEM: return "out of memory";
    case BCS_ELIB: return "library error";
    case BCS_ENUM: return "numerical failure";
    case BCS_EMESH: return "mesh error";
    case BCS_ESTATE: return "run folder error";
    case BCS_ESTOPPED: return "stopped (checkpoint saved)";
    default: return "error";
  }
}
