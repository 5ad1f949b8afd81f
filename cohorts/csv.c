/* csv.c - the CSV of table designs (reading) and of cohort.csv (field quoting). */
#include <stdlib.h>
#include <string.h>

#include "bcs_cohort.h"
#include "bcs_strbuf.h"

const char *bcs_csv_get(const bcs_csv_table *t, int row, int col) {
  if (row < 0 || row > t->nrows || col < 0 || col >= t->ncols) return "";
  return t->cell[(size_t)row * t->ncols + col];
}

void bcs_csv_free(bcs_csv_table *t) {
  free(t->cell);
  free(t->line);
  free(t->store);
  memset(t, 0, sizeof *t);
}

/* Cells are copied into store (never longer than the text) and NUL-terminated; a pass over
 * the text records each row's cells, then rows are checked against the header's width. */
int bcs_csv_parse(const char *text, const char *what, bcs_csv_table *t, bcs_err *e) {
  memset(t, 0, sizeof *t);
  size_t len = strlen(text);
  t->store = malloc(len + 1);
  size_t cap = 64, ncell = 0, rcap = 16;
  char **cells = malloc(cap * sizeof *cells);
  int *rowlen = malloc(rcap * sizeof *rowlen), *rowline = malloc(rcap * sizeof *rowline);
  if (!t->store || !cells || !rowlen || !rowline) {
    free(cells), free(rowlen), free(rowline), bcs_csv_free(t);
    return bcs_fail(e, BCS_ENOMEM, "%s: out of memory", what);
  }
  size_t w = 0, i = 0;
  int nrows = 0, line = 1, rc = BCS_OK;
  while (i < len && rc == BCS_OK) {
    /* skip blank lines */
    if (text[i] == '\n' || (text[i] == '\r' && text[i + 1] == '\n')) {
      i += text[i] == '\r' ? 2 : 1;
      line++;
      continue;
    }
    int start_line = line, n = 0;
    for (;;) { /* one row */
      char *cell = t->store + w;
      if (text[i] == '"') {
        i++;
        for (;;) {
          if (i >= len) {
            rc = bcs_fail(e, BCS_EINPUT, "%s line %d: a quoted field is not closed", what, start_line);
            break;
          }
          if (text[i] == '"') {
            if (text[i + 1] == '"') t->store[w++] = '"', i += 2;
            else { i++; break; }
          } else {
            if (text[i] == '\n') line++;
            t->store[w++] = text[i++];
          }
        }
        if (rc) break;
        if (i < len && text[i] != ',' && text[i] != '\n' && text[i] != '\r') {
          rc = bcs_fail(e, BCS_EINPUT, "%s line %d: text after a closing quote (a quote inside a "
                        "field is written \"\")", what, line);
          break;
        }
      } else {
        while (i < len && (text[i] == ' ' || text[i] == '\t')) i++;
        while (i < len && text[i] != ',' && text[i] != '\n' && !(text[i] == '\r' && text[i + 1] == '\n'))
          t->store[w++] = text[i++];
        /* trim surrounding spaces of unquoted cells */
        while (w > (size_t)(cell - t->store) && (t->store[w - 1] == ' ' || t->store[w - 1] == '\t')) w--;
      }
      t->store[w++] = '\0';
      if (ncell == cap) {
        cap *= 2;
        char **nc = realloc(cells, cap * sizeof *cells);
        if (!nc) { rc = bcs_fail(e, BCS_ENOMEM, "%s: out of memory", what); break; }
        cells = nc;
      }
      cells[ncell++] = cell;
      n++;
      if (i < len && text[i] == ',') { i++; continue; }
      if (i < len) i += text[i] == '\r' ? 2 : 1, line++;
      break;
    }
    if (rc) break;
    if (nrows == (int)rcap) {
      rcap *= 2;
      int *a = realloc(rowlen, rcap * sizeof *rowlen), *b = a ? realloc(rowline, rcap * sizeof *rowline) : NULL;
      if (a) rowlen = a;
      if (b) rowline = b;
      if (!a || !b) { rc = bcs_fail(e, BCS_ENOMEM, "%s: out of memory", what); break; }
    }
    rowlen[nrows] = n;
    rowline[nrows++] = start_line;
  }
  if (rc == BCS_OK && nrows == 0) rc = bcs_fail(e, BCS_EINPUT, "%s is empty: the first line must "
                                                "name the columns (patient keys or parameter names)", what);
  for (int r = 1; rc == BCS_OK && r < nrows; r++)
    if (rowlen[r] != rowlen[0])
      rc = bcs_fail(e, BCS_EINPUT, "%s line %d has %d fields, the header (line %d) %d: every row "
                    "needs one value per column (leave a cell empty to use the default)", what,
                    rowline[r], rowlen[r], rowline[0], rowlen[0]);
  if (rc) {
    free(cells), free(rowlen), free(rowline), bcs_csv_free(t);
    return rc;
  }
  t->ncols = rowlen[0];
  t->nrows = nrows - 1;
  t->cell = cells;
  t->line = rowline;
  free(rowlen);
  return BCS_OK;
}

void bcs_csv_field(bcs_sbuf *b, const char *s) {
  if (!strpbrk(s, ",\"\r\n")) {
    bcs_sb_printf(b, "%s", s);
    return;
  }
  bcs_sb_printf(b, "\"");
  for (const char *c = s; *c; c++) bcs_sb_printf(b, *c == '"' ? "\"\"" : "%c", *c);
  bcs_sb_printf(b, "\"");
}
