/* runlock.c - the run-folder lock of bcs_runlock.h. */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_runlock.h"

/* The holder's line from the lock file (best effort: "" if it cannot be read yet). */
static void holder_line(int fd, char *out, size_t n) {
  out[0] = '\0';
  ssize_t k = pread(fd, out, n - 1, 0);
  if (k <= 0) {
    out[0] = '\0';
    return;
  }
  out[k] = '\0';
  out[strcspn(out, "\n")] = '\0';
}

int bcs_runlock_acquire(bcs_runlock *l, const char *dir, const char *command, bcs_err *e) {
  char path[4200];
  bcs_path(path, sizeof path, dir, BCS_RUNLOCK_FILE);
  l->fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (l->fd < 0)
    return bcs_fail(e, BCS_EIO, "cannot open the run-folder lock %s: %s", path, strerror(errno));
  struct flock fl;
  memset(&fl, 0, sizeof fl);
  fl.l_type = F_WRLCK;
  fl.l_whence = SEEK_SET;
  if (fcntl(l->fd, F_SETLK, &fl) != 0) {
    int err = errno;
    char who[512];
    holder_line(l->fd, who, sizeof who);
    struct flock q = fl;
    long pid = (fcntl(l->fd, F_GETLK, &q) == 0 && q.l_type != F_UNLCK) ? (long)q.l_pid : 0;
    close(l->fd);
    l->fd = -1;
    if (err != EACCES && err != EAGAIN)
      return bcs_fail(e, BCS_EIO, "cannot lock %s: %s", path, strerror(err));
    if (who[0])
      return bcs_fail(e, BCS_ESTATE, "run folder %s is in use by another bcsplan (%s); wait "
                      "for it to end or stop it (kill %ld), then run this again", dir, who, pid);
    return bcs_fail(e, BCS_ESTATE, "run folder %s is in use by another bcsplan (pid %ld, just "
                    "started); wait for it to end, then run this again", dir, pid);
  }
  char line[512], when[64];
  time_t now = time(NULL);
  struct tm tm;
  gmtime_r(&now, &tm);
  strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S UTC", &tm);
  int n = snprintf(line, sizeof line, "pid %ld, %s, started %s\n", (long)getpid(),
                   command, when);
  /* the line is information for others; failing to write it does not release the lock */
  if (ftruncate(l->fd, 0) != 0 || pwrite(l->fd, line, (size_t)n, 0) != (ssize_t)n)
    fprintf(stderr, "bcsplan: warning: could not record the holder in %s: %s\n", path,
            strerror(errno));
  return BCS_OK;
}

void bcs_runlock_release(bcs_runlock *l) {
  if (l->fd >= 0) close(l->fd);
  l->fd = -1;
}
