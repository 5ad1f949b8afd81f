/* slurm.c - DIR/cohort.sbatch: a Slurm job array over the rows of a study.  Task t runs the
 * per-row command for rows t*K .. t*K+K-1 (K = --chunk, default 1):
 *   bcsplan cohort DIR/design.json --out DIR --row I
 * which is resumable, so a preempted and requeued task continues from each row's checkpoint.
 * The script is plain text with absolute paths; `bcsplan cohort --collect DIR` gathers the
 * results afterwards (or at any time). */
#define _XOPEN_SOURCE 700 /* realpath */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bcs_cohort.h"
#include "bcs_fs.h"
#include "bcs_strbuf.h"

/* s in single quotes for the shell. */
static void sq(bcs_sbuf *b, const char *s) {
  bcs_sb_printf(b, "'");
  for (const char *c = s; *c; c++) bcs_sb_printf(b, *c == '\'' ? "'\\''" : "%c", *c);
  bcs_sb_printf(b, "'");
}

int bcs_cohort_write_sbatch(const bcs_design *d, const bcs_cohort_opts *o, bcs_err *e) {
  char exe[4096] = "", *out = realpath(o->out, NULL);
  if (!out) return bcs_fail(e, BCS_EIO, "cannot resolve the study folder %s", o->out);
  if (o->exe[0]) snprintf(exe, sizeof exe, "%s", o->exe);
  else {
    ssize_t k = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (k > 0) exe[k] = '\0';
    char *del = strstr(exe, " (deleted)"); /* rebuilt while running: the new file */
    if (del && !del[10]) *del = '\0';
  }
  int chunk = o->chunk > 0 ? o->chunk : 1, ntask = (d->nrows + chunk - 1) / chunk;
  int cpus = o->cpus > 0 ? o->cpus : 2;
  bcs_sbuf b = {0};
  bcs_sb_printf(&b, "#!/bin/bash\n# bcsplan cohort: %d rows of ", d->nrows);
  bcs_sb_printf(&b, "%s", d->path);
  bcs_sb_printf(&b, " in %d array task(s) of %d row(s)\n", ntask, chunk);
  bcs_sb_printf(&b, "#SBATCH --job-name=bcsplan-cohort\n#SBATCH --array=0-%d\n", ntask - 1);
  bcs_sb_printf(&b, "#SBATCH --cpus-per-task=%d\n#SBATCH --ntasks=1\n", cpus);
  if (o->time[0]) bcs_sb_printf(&b, "#SBATCH --time=%s\n", o->time);
  if (o->partition[0]) bcs_sb_printf(&b, "#SBATCH --partition=%s\n", o->partition);
  bcs_sb_printf(&b, "#SBATCH --output=%s/slurm/task-%%A_%%a.out\n#SBATCH --requeue\n", out);
  bcs_sb_printf(&b, "# each row is resumable: a requeued task continues from the checkpoints\n");
  bcs_sb_printf(&b, "BCSPLAN=");
  sq(&b, exe);
  bcs_sb_printf(&b, "\nSTUDY=");
  sq(&b, out);
  bcs_sb_printf(&b, "\nCHUNK=%d\nNROWS=%d\n", chunk, d->nrows);
  bcs_sb_printf(&b, "first=$(( SLURM_ARRAY_TASK_ID * CHUNK ))\nlast=$(( first + CHUNK ))\n"
                    "(( last > NROWS )) && last=$NROWS\nstatus=0\n"
                    "for (( i = first; i < last; i++ )); do\n"
                    "  \"$BCSPLAN\" cohort \"$STUDY/design.json\" --out \"$STUDY\" --row \"$i\" || status=1\n"
                    "done\nexit $status\n");
  free(out);
  char path[4300], sl[4300];
  int rc = b.oom ? bcs_fail(e, BCS_ENOMEM, "cohort.sbatch: out of memory") : BCS_OK;
  if (!rc) rc = bcs_mkdirs(bcs_path(sl, sizeof sl, o->out, "slurm"), e);
  if (!rc) rc = bcs_write_text(bcs_path(path, sizeof path, o->out, "cohort.sbatch"), b.s, e);
  free(b.s);
  return rc;
}
