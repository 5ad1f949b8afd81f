/* bcs_error.h - status codes and error messages shared by every stage.
 *
 * Convention (PETSc-like): every fallible function returns an int status
 * (BCS_OK == 0 on success) and, on failure, fills a bcs_err with a message
 * that says what failed, where, and what the user can do.  Nothing below the
 * driver calls exit() or abort().
 */
#ifndef BCS_ERROR_H
#define BCS_ERROR_H

#include <stddef.h>

enum bcs_status {
  BCS_OK = 0,
  BCS_EINPUT = 2,   /* bad user input (field, range, reason in msg) */
  BCS_EIO = 3,      /* file missing, unreadable or unwritable */
  BCS_ENOMEM = 4,   /* allocation failed */
  BCS_ELIB = 5,     /* a library (gmsh, HDF5, CHOLMOD, ...) reported failure */
  BCS_ENUM = 6,     /* numerical failure: no convergence, inverted element, NaN */
  BCS_EMESH = 7,    /* mesh rejected (quality, topology) */
  BCS_ESTATE = 8,   /* run folder incomplete or inconsistent */
  BCS_ESTOPPED = 9  /* stopped on request (SIGINT/SIGTERM) after saving a checkpoint */
};

#define BCS_ERR_MSG 2048

typedef struct bcs_err {
  int code;
  char msg[BCS_ERR_MSG];
} bcs_err;

/* Clear an error record. */
void bcs_err_clear(bcs_err *e);

/* Set e (may be NULL) to code and a printf-style message; returns code. */
int bcs_fail(bcs_err *e, int code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Prefix the existing message with context ("while meshing: ..."); returns e->code. */
int bcs_err_context(bcs_err *e, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Human name of a status code. */
const char *bcs_status_name(int code);

/* Propagate a failing status. */
#define BCS_TRY(expr)            \
  do {                           \
    int bcs_try_s_ = (expr);     \
    if (bcs_try_s_) return bcs_try_s_; \
  } while (0)

#endif
