/* bcs_runlock.h - one writer per run folder (issue 12).
 *
 * plan, mesh, stiffness, solve and report take DIR/bcsplan.lock before they write anything in
 * DIR and hold it until the process ends.  The lock is a POSIX record lock (fcntl F_SETLK,
 * write lock on the whole file) on that file kept open for the life of the process, so the
 * kernel releases it whenever the holder ends, however it ends (SIGKILL included): a stale
 * lock file is never a stale lock.  The holder writes one line into the file,
 *   pid <pid>, <command line>, started <UTC time>
 * which a refused second process quotes.  The file itself stays (removing it would let two
 * processes lock two different files of the same name).
 */
#ifndef BCS_RUNLOCK_H
#define BCS_RUNLOCK_H

#include "bcs_error.h"

#define BCS_RUNLOCK_FILE "bcsplan.lock"

typedef struct bcs_runlock {
  int fd; /* -1: not held */
} bcs_runlock;

/* Take the lock of run folder dir (which must exist) for command (the command line, quoted
 * to others).  BCS_ESTATE if another process holds it: the message names dir and quotes the
 * holder's line (pid, command, start time); BCS_EIO if the lock file cannot be opened. */
int bcs_runlock_acquire(bcs_runlock *l, const char *dir, const char *command, bcs_err *e);

/* Release (closes the file; also happens at process exit). */
void bcs_runlock_release(bcs_runlock *l);

#endif
