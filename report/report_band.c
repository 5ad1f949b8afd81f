/* report_band.c - the uncertainty band of a run (written by `bcsplan band DIR`): DIR/band.csv
 * (V/V0 lowest, median and highest over the parameter samples at each time) and DIR/band.json
 * (intervals of the dent depth and the nipple displacement, how the band is defined). */
#include <json-c/json.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bcs_fs.h"
#include "report_internal.h"

void rp_band_free(rp_band *b) {
  free(b->t), free(b->lo), free(b->med), free(b->hi);
  memset(b, 0, sizeof *b);
}

static double jnum(json_object *o, const char *k, const char *k2) {
  json_object *v = NULL, *w = NULL;
  if (!json_object_object_get_ex(o, k, &v)) return NAN;
  if (k2 && !json_object_object_get_ex(v, k2, &w)) return NAN;
  return json_object_get_double(k2 ? w : v);
}

int rp_band_read(const char *dir, rp_band *b) {
  memset(b, 0, sizeof *b);
  char path[4300], *text = NULL;
  size_t n;
  bcs_err e;
  if (!bcs_exists(bcs_path(path, sizeof path, dir, "band.csv"))) return 0;
  if (bcs_read_text(path, &text, &n, &e)) return 0;
  int cap = 0;
  for (const char *c = text; *c; c++) cap += *c == '\n';
  b->t = malloc(sizeof(double) * (cap + 1)), b->lo = malloc(sizeof(double) * (cap + 1));
  b->med = malloc(sizeof(double) * (cap + 1)), b->hi = malloc(sizeof(double) * (cap + 1));
  if (!b->t || !b->lo || !b->med || !b->hi) {
    free(text);
    rp_band_free(b);
    return 0;
  }
  for (char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
    double t, lo, md, hi;
    if (*l == '#' || sscanf(l, "%lf,%lf,%lf,%lf", &t, &lo, &md, &hi) != 4) continue;
    b->t[b->n] = t, b->lo[b->n] = lo, b->med[b->n] = md, b->hi[b->n++] = hi;
  }
  free(text);
  json_object *o = json_object_from_file(bcs_path(path, sizeof path, dir, "band.json"));
  if (o) {
    json_object *v = NULL;
    b->nsamples = (int)jnum(o, "samples", NULL);
    double nf = jnum(o, "failed_samples", NULL);
    b->nfailed = isfinite(nf) ? (int)nf : 0;
    b->dent[0] = jnum(o, "dent_depth_mm", "lo"), b->dent[1] = jnum(o, "dent_depth_mm", "hi");
    b->nipple[0] = jnum(o, "nipple_displacement_mm", "lo");
    b->nipple[1] = jnum(o, "nipple_displacement_mm", "hi");
    if (json_object_object_get_ex(o, "definition", &v))
      snprintf(b->definition, sizeof b->definition, "%s", json_object_get_string(v));
    json_object_put(o);
  }
  return b->n > 0;
}
