/* mesh_import.c - gmsh I/O of imported volume meshes (issue 13): read a .msh (gmshOpen, then
 * physical groups, nodes and elements through the API) into a bcs_mesh with the validation
 * of bcs_mesher.h, write a bcs_mesh back as MSH 4.1 with the mesher's physical groups, and
 * the mesh stage of an imported mesh.  The pure steps are in mesh_boundary.c.
 */
#include <errno.h>
#include <fcntl.h>
#include <gmshc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bcs_fs.h"
#include "bcs_mesher.h"
#include "mesher_internal.h"

static const char *RNAME[5] = {"?", "breast", "cavity", "chest wall", "held-fixed"};

/* Region of a physical volume group name (0 if none); 4 for a Dirichlet surface name. */
static int name_region(const char *n) {
  static const struct {
    const char *name;
    int r;
  } T[] = {{"breast", BCS_REGION_BREAST}, {"cavity", BCS_REGION_CAVITY},
           {"chest", BCS_REGION_CHEST},   {"chest_wall", BCS_REGION_CHEST},
           {"chest wall", BCS_REGION_CHEST}, {"chest-wall", BCS_REGION_CHEST},
           {"chestwall", BCS_REGION_CHEST}, {"slab", BCS_REGION_CHEST},
           {"clamp", 4}, {"dirichlet", 4}, {"fixed", 4}};
  for (size_t i = 0; i < sizeof T / sizeof T[0]; i++)
    if (strcasecmp(n, T[i].name) == 0) return T[i].r;
  return 0;
}

/* Names of a held-fixed volume group without --fixed-region (the contralateral breast). */
static int is_fixed_name(const char *n) {
  static const char *F[] = {"contralateral", "contralateral_breast", "contralateral breast",
                            "contralateral-breast", "fixed_region", "held_fixed"};
  for (size_t i = 0; i < sizeof F / sizeof F[0]; i++)
    if (strcasecmp(n, F[i]) == 0) return 1;
  return 0;
}

typedef struct grp {
  int dim, tag, region; /* region 1..3 (volumes), 4 clamp (surfaces), 0 unmapped */
  char name[64];
} grp;

typedef struct raw {
  size_t *etag, *enodes; /* element tags, gmsh node tags [npe per element] */
  int *ereg;
  size_t ne, cap;
  size_t *ctri; /* clamp triangle corner node tags [3 per triangle] */
  size_t nct;
  int type; /* 4 or 11 */
} raw;

static void raw_free(raw *r) {
  free(r->etag);
  free(r->enodes);
  free(r->ereg);
  free(r->ctri);
}

/* Append the elements of volume entity ent (group g) to r. */
static int read_volume(const char *path, const grp *g, int ent, raw *r, bcs_err *e) {
  int ierr = 0, *types = NULL;
  size_t nt = 0;
  gmshModelMeshGetElementTypes(&types, &nt, 3, ent, &ierr);
  if (ierr) return bcs_gmsh_fail(e, "listing element types");
  int rc = BCS_OK;
  for (size_t i = 0; i < nt && rc == BCS_OK; i++) {
    int ty = types[i];
    if (ty != 4 && ty != 11) {
      char *nm = NULL;
      int d, ord, nn, np;
      double *lc = NULL;
      size_t nlc = 0;
      gmshModelMeshGetElementProperties(ty, &nm, &d, &ord, &nn, &lc, &nlc, &np, &ierr);
      rc = bcs_fail(e, BCS_EINPUT, "%s: volume entity %d (group '%s', tag %d, %s region) holds "
                    "%s elements (gmsh type %d): only tet4 and tet10 are supported; remesh with "
                    "tetrahedra", path, ent, g->name, g->tag, RNAME[g->region],
                    nm ? nm : "unknown", ty);
      gmshFree(nm);
      gmshFree(lc);
      break;
    }
    if (r->type && r->type != ty) {
      rc = bcs_fail(e, BCS_EINPUT, "%s: volume entity %d (group '%s') mixes tet4 and tet10 with "
                    "other entities: use one element order", path, ent, g->name);
      break;
    }
    r->type = ty;
    int npe = ty == 11 ? 10 : 4;
    size_t *et = NULL, *en = NULL, net = 0, nen = 0;
    gmshModelMeshGetElementsByType(ty, &et, &net, &en, &nen, ent, 0, 1, &ierr);
    if (ierr) {
      rc = bcs_gmsh_fail(e, "reading volume elements");
      break;
    }
    if (r->ne + net > r->cap) {
      size_t cap = 2 * (r->ne + net) + 16;
      size_t *a = realloc(r->etag, sizeof *a * cap), *b = a ? realloc(r->enodes, sizeof *b * cap * 10) : NULL;
      int *c = b ? realloc(r->ereg, sizeof *c * cap) : NULL;
      if (a) r->etag = a;
      if (b) r->enodes = b;
      if (c) r->ereg = c;
      if (!c) rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
      else r->cap = cap;
    }
    for (size_t k = 0; rc == BCS_OK && k < net; k++) {
      r->etag[r->ne] = et[k];
      memcpy(r->enodes + 10 * r->ne, en + (size_t)npe * k, sizeof *en * (size_t)npe);
      r->ereg[r->ne++] = g->region;
    }
    gmshFree(et);
    gmshFree(en);
  }
  gmshFree(types);
  return rc;
}

/* Append the triangle corners of surface entity ent to r->ctri. */
static int read_surface(const char *path, const grp *g, int ent, raw *r, bcs_err *e) {
  int ierr = 0, *types = NULL;
  size_t nt = 0;
  gmshModelMeshGetElementTypes(&types, &nt, 2, ent, &ierr);
  if (ierr) return bcs_gmsh_fail(e, "listing surface element types");
  int rc = BCS_OK;
  for (size_t i = 0; i < nt && rc == BCS_OK; i++) {
    int ty = types[i], nn = ty == 2 ? 3 : ty == 9 ? 6 : 0;
    if (!nn) {
      rc = bcs_fail(e, BCS_EINPUT, "%s: surface entity %d of the Dirichlet group '%s' (tag %d) "
                    "holds gmsh element type %d: only triangles (tri3, tri6) are supported",
                    path, ent, g->name, g->tag, ty);
      break;
    }
    size_t *et = NULL, *en = NULL, net = 0, nen = 0;
    gmshModelMeshGetElementsByType(ty, &et, &net, &en, &nen, ent, 0, 1, &ierr);
    if (ierr) {
      rc = bcs_gmsh_fail(e, "reading surface elements");
      break;
    }
    size_t *a = realloc(r->ctri, sizeof *a * 3 * (r->nct + net + 1));
    if (!a) rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
    else r->ctri = a;
    for (size_t k = 0; rc == BCS_OK && k < net; k++, r->nct++)
      memcpy(r->ctri + 3 * r->nct, en + (size_t)nn * k, 3 * sizeof *en);
    gmshFree(et);
    gmshFree(en);
  }
  gmshFree(types);
  return rc;
}

/* Physical groups of the model, mapped by o and the name rules; checks the mapping. */
static int map_groups(const char *path, const bcs_import_opts *o, grp **out, size_t *nout,
                      bcs_import_info *ii, bcs_err *e) {
  int ierr = 0, *dt = NULL;
  size_t ndt = 0;
  gmshModelGetPhysicalGroups(&dt, &ndt, -1, &ierr);
  if (ierr) return bcs_gmsh_fail(e, "listing physical groups");
  size_t n = ndt / 2;
  grp *g = calloc(n + 1, sizeof *g);
  if (!g) {
    gmshFree(dt);
    return bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  }
  char list[1024] = "";
  size_t ll = 0;
  for (size_t i = 0; i < n; i++) {
    g[i].dim = dt[2 * i], g[i].tag = dt[2 * i + 1];
    char *nm = NULL;
    gmshModelGetPhysicalName(g[i].dim, g[i].tag, &nm, &ierr);
    snprintf(g[i].name, sizeof g[i].name, "%s", nm ? nm : "");
    gmshFree(nm);
    if (g[i].dim == 3 && ll < sizeof list - 80)
      ll += (size_t)snprintf(list + ll, sizeof list - ll, "%s%d '%s'", ll ? ", " : "", g[i].tag,
                             g[i].name);
  }
  gmshFree(dt);
  int rc = BCS_OK;
  for (int k = 1; k <= 3 && rc == BCS_OK; k++)
    for (int j = -1; j < o->nextra[k] && rc == BCS_OK; j++) { /* the first tag, the extra ones */
      int tag = j < 0 ? o->region_tag[k] : o->extra_tag[k][j], found = 0;
      for (size_t i = 0; i < n; i++) found |= g[i].dim == 3 && g[i].tag == tag;
      if (tag && !found)
        rc = bcs_fail(e, BCS_EINPUT, "%s: --region %s=%d: there is no physical volume group %d "
                      "(volume groups: %s)", path, k == 3 ? "chest" : RNAME[k], tag, tag,
                      ll ? list : "none");
    }
  for (size_t i = 0; i < n && rc == BCS_OK; i++) {
    int byname = name_region(g[i].name);
    if (g[i].dim == 3) {
      int r = 0;
      for (int k = 1; k <= 3; k++)
        if (bcs_import_has_tag(o, k, g[i].tag)) r = k;
      if (!r && byname >= 1 && byname <= 3 && !o->region_tag[byname]) r = byname;
      /* --fixed-region TAG|NAME, else a group named like the contralateral breast */
      if (o->fixed_tag ? g[i].tag == o->fixed_tag
                       : o->fixed_name[0] ? !strcasecmp(g[i].name, o->fixed_name)
                                          : is_fixed_name(g[i].name))
        r = BCS_REGION_FIXED_TMP;
      g[i].region = r;
      if (!r) {
        rc = bcs_fail(e, BCS_EINPUT, "%s: physical volume group %d '%s' is not mapped to breast, "
                      "cavity or chest wall: rename it or give --region breast|cavity|chest=%d",
                      path, g[i].tag, g[i].name, g[i].tag);
        break;
      }
    } else if (g[i].dim == 2) {
      if (o->clamp_tag ? bcs_import_has_tag(o, 4, g[i].tag) : byname == 4) g[i].region = 4;
    }
  }
  for (int k = 1; k <= 3 && rc == BCS_OK; k++) {
    int found = 0;
    for (size_t i = 0; i < n; i++) found |= g[i].dim == 3 && g[i].region == k;
    if (!found && (k != BCS_REGION_CAVITY || !o->intact))
      rc = bcs_fail(e, BCS_EINPUT, "%s: no %s region: no physical volume group is named %s or "
                    "mapped with --region %s=TAG (volume groups: %s)", path, RNAME[k],
                    k == 1 ? "\"breast\"" : k == 2 ? "\"cavity\"" :
                    "\"chest\", \"chest_wall\" or \"slab\"", k == 3 ? "chest" : RNAME[k],
                    ll ? list : "none");
    else if (found && k == BCS_REGION_CAVITY && o->intact)
      rc = bcs_fail(e, BCS_EINPUT, "%s: --intact was given but the mesh has a cavity region",
                    path);
  }
  if (rc == BCS_OK && (o->fixed_tag || o->fixed_name[0])) {
    int found = 0;
    for (size_t i = 0; i < n; i++) found |= g[i].dim == 3 && g[i].region == BCS_REGION_FIXED_TMP;
    if (!found) {
      char t[80];
      if (o->fixed_tag) snprintf(t, sizeof t, "%d", o->fixed_tag);
      else snprintf(t, sizeof t, "%s", o->fixed_name);
      rc = bcs_fail(e, BCS_EINPUT, "%s: --fixed-region %s: there is no physical volume group "
                    "%s%s%s (volume groups: %s)", path, t, o->fixed_tag ? "" : "named '", t,
                    o->fixed_tag ? "" : "'", ll ? list : "none");
    }
  }
  if (rc == BCS_OK && o->clamp_tag) {
    int found = 0;
    for (size_t i = 0; i < n; i++) found |= g[i].region == 4;
    if (!found)
      rc = bcs_fail(e, BCS_EINPUT, "%s: --region clamp=%d: there is no physical surface group %d",
                    path, o->clamp_tag, o->clamp_tag);
  }
  if (rc == BCS_OK && ii) {
    size_t k = 0;
    ii->groups[0] = '\0';
    for (size_t i = 0; i < n && k < sizeof ii->groups - 80; i++)
      if (g[i].region)
        k += (size_t)snprintf(ii->groups + k, sizeof ii->groups - k, "%s%s=%d ('%s')",
                              k ? ", " : "", g[i].dim == 2 ? "clamp" : g[i].region == 4 ?
                              "fixed" : g[i].region == 3 ? "chest" : RNAME[g[i].region],
                              g[i].tag, g[i].name);
  }
  if (rc) free(g);
  else *out = g, *nout = n;
  return rc;
}

/* Read everything the mesh needs from the open gmsh model into r and the node arrays. */
static int read_model(const char *path, const bcs_import_opts *o, raw *r, size_t **ntag,
                      size_t *nn, double **coord, bcs_import_info *ii, bcs_err *e) {
  grp *g = NULL;
  size_t ng = 0;
  BCS_TRY(map_groups(path, o, &g, &ng, ii, e));
  int rc = BCS_OK, ierr = 0;
  /* every 3-D entity must belong to a mapped volume group */
  int *ents = NULL;
  size_t nents = 0;
  gmshModelGetEntities(&ents, &nents, 3, &ierr);
  if (ierr) rc = bcs_gmsh_fail(e, "listing volumes");
  for (size_t i = 0; rc == BCS_OK && i + 1 < nents; i += 2) {
    int *pt = NULL;
    size_t npt = 0;
    gmshModelGetPhysicalGroupsForEntity(3, ents[i + 1], &pt, &npt, &ierr);
    if (npt == 0) {
      int *ty = NULL;
      size_t nty = 0;
      gmshModelMeshGetElementTypes(&ty, &nty, 3, ents[i + 1], &ierr);
      if (nty)
        rc = bcs_fail(e, BCS_EINPUT, "%s: volume entity %d has elements but is in no physical "
                      "volume group: put it in breast, cavity or chest wall", path, ents[i + 1]);
      gmshFree(ty);
    }
    gmshFree(pt);
  }
  gmshFree(ents);
  size_t count[5] = {0};
  for (size_t i = 0; rc == BCS_OK && i < ng; i++) {
    if (!g[i].region) continue;
    int *et = NULL;
    size_t net = 0;
    gmshModelGetEntitiesForPhysicalGroup(g[i].dim, g[i].tag, &et, &net, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "listing the entities of a physical group");
    size_t before = g[i].dim == 3 ? r->ne : r->nct;
    for (size_t k = 0; rc == BCS_OK && k < net; k++)
      rc = g[i].dim == 3 ? read_volume(path, &g[i], et[k], r, e)
                         : read_surface(path, &g[i], et[k], r, e);
    gmshFree(et);
    size_t got = (g[i].dim == 3 ? r->ne : r->nct) - before;
    count[g[i].region] += got;
    if (rc == BCS_OK && got == 0)
      rc = bcs_fail(e, BCS_EINPUT, "%s: physical %s group %d '%s' (%s) is empty: it has no %s",
                    path, g[i].dim == 3 ? "volume" : "surface", g[i].tag, g[i].name,
                    g[i].dim == 2 ? "Dirichlet faces" : RNAME[g[i].region],
                    g[i].dim == 3 ? "tetrahedra" : "triangles");
  }
  free(g);
  if (rc) return rc;
  double *par = NULL;
  size_t ncoord = 0, npar = 0;
  gmshModelMeshGetNodes(ntag, nn, coord, &ncoord, &par, &npar, -1, -1, 0, 0, &ierr);
  gmshFree(par);
  if (ierr) return bcs_gmsh_fail(e, "reading the nodes");
  return BCS_OK;
}

/* Everything read through gmsh: initialise, open path, read the groups, elements and nodes
 * (read_model), finalise. */
static int gmsh_read(const char *path, const bcs_import_opts *o, raw *r, size_t **ntag,
                     size_t *nn, double **coord, bcs_import_info *ii, bcs_err *e) {
  int ierr = 0;
  gmshInitialize(0, NULL, 0, &ierr);
  if (ierr) return bcs_fail(e, BCS_ELIB, "gmsh could not be initialised");
  int rc = bcs_gmsh_opt("General.Terminal", 0, e);
  if (rc == BCS_OK) rc = bcs_gmsh_opt("General.Verbosity", 1, e);
  if (rc == BCS_OK) {
    gmshOpen(path, &ierr);
    if (ierr) {
      bcs_gmsh_fail(e, "reading");
      rc = bcs_fail(e, BCS_EINPUT, "%s: not a gmsh mesh gmsh can read (.msh 4.1 or 2.2): %s",
                    path, e->msg);
    }
  }
  if (rc == BCS_OK) rc = read_model(path, o, r, ntag, nn, coord, ii, e);
  gmshFinalize(&ierr);
  return rc;
}

/* gmsh 4.8's reader (Debian libgmsh4.8) can crash on a malformed file: a double free or a
 * SEGV while it frees the half-read model (in gmshOpen's clean-up or gmshFinalize; found by
 * tests/fuzz/fuzz_mesh_import, e.g. a "$Nodes" header line with trailing bytes).  So the file
 * is first read by gmsh_read in a child process: if the child dies, the file is refused with
 * an input error; if gmsh rejects the file, the child's error is returned (gmsh is never run
 * on it in this process); only a file the child read completely is read here.  Costs one
 * more read of a valid mesh (fractions of a second for the meshes bcsplan takes).  Shared by
 * --mesh (here) and the .msh surfaces of --surface (mesh_surface.c): mesher_internal.h. */
/* The --mesh reader as a bcs_gmsh_probe callback. */
static int import_reader(const char *path, void *ctx, bcs_err *e) {
  raw r;
  memset(&r, 0, sizeof r);
  size_t *ntag = NULL, nn = 0;
  double *coord = NULL;
  bcs_import_info ii;
  memset(&ii, 0, sizeof ii);
  return gmsh_read(path, (const bcs_import_opts *)ctx, &r, &ntag, &nn, &coord, &ii, e);
}

int bcs_gmsh_probe(const char *path, int (*reader)(const char *, void *, bcs_err *), void *ctx,
                   bcs_err *e) {
  int fds[2];
  if (pipe(fds) != 0) return BCS_OK; /* no pipe: read in this process as before */
  fflush(NULL);
  pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    return BCS_OK;
  }
  if (pid == 0) {
    close(fds[0]);
    int devnull = open("/dev/null", O_WRONLY);
    if (devnull >= 0) dup2(devnull, 2); /* gmsh's or a sanitizer's last words stay quiet */
    bcs_err ce;
    memset(&ce, 0, sizeof ce); /* the whole struct goes through the pipe: no uninitialised bytes */
    bcs_err_clear(&ce);
    ce.code = reader(path, ctx, &ce);
    ssize_t w = write(fds[1], &ce, sizeof ce);
    _exit(w == (ssize_t)sizeof ce ? 0 : 1);
  }
  close(fds[1]);
  bcs_err ce;
  size_t got = 0;
  while (got < sizeof ce) {
    ssize_t k = read(fds[0], (char *)&ce + got, sizeof ce - got);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) break;
    got += (size_t)k;
  }
  close(fds[0]);
  int st = 0;
  while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  if (WIFSIGNALED(st) || got != sizeof ce)
    return bcs_fail(e, BCS_EINPUT, "%s: gmsh's reader crashed on this file (%s %d): it is not a "
                    "well-formed gmsh .msh 4.1 or 2.2 file; re-export it from gmsh or the tool "
                    "that wrote it", path, WIFSIGNALED(st) ? "signal" : "status",
                    WIFSIGNALED(st) ? WTERMSIG(st) : WEXITSTATUS(st));
  if (ce.code != BCS_OK) {
    ce.msg[sizeof ce.msg - 1] = '\0';
    return bcs_fail(e, ce.code, "%s", ce.msg);
  }
  return BCS_OK;
}

int bcs_mesh_import(const char *path, const bcs_import_opts *o, bcs_mesh *m,
                    bcs_import_info *ii, bcs_err *e) {
  size_t pl = strlen(path);
  if (pl > 7 && !strcasecmp(path + pl - 7, ".mphtxt")) /* COMSOL text mesh: mesh_mphtxt.c */
    return bcs_mesh_import_mphtxt(path, o, m, ii, e);
  memset(m, 0, sizeof *m);
  bcs_import_info local;
  if (!ii) ii = &local;
  memset(ii, 0, sizeof *ii);
  FILE *f = fopen(path, "rb");
  if (!f) return bcs_fail(e, BCS_EINPUT, "--mesh '%s': cannot read it: %s", path, strerror(errno));
  fclose(f);
  int rc = bcs_gmsh_probe(path, import_reader, (void *)o, e);
  if (rc) return rc;
  raw r;
  memset(&r, 0, sizeof r);
  size_t *ntag = NULL, nn = 0;
  double *coord = NULL;
  rc = gmsh_read(path, o, &r, &ntag, &nn, &coord, ii, e);
  int64_t *idx = NULL;
  size_t maxtag = 0;
  for (size_t i = 0; i < nn; i++)
    if (ntag[i] > maxtag) maxtag = ntag[i];
  int npe = r.type == 11 ? 10 : 4;
  /* nodes are indexed by tag: refuse tags far beyond the node count (gmsh hands a negative tag
   * in the file over as a huge size_t; found by fuzz_mesh_import) */
  if (rc == BCS_OK && maxtag > 64 * (size_t)nn + 1000000)
    rc = bcs_fail(e, BCS_EINPUT, "%s: node tag %zu for %zu nodes: tags must be positive and at "
                  "most 64 x the node count + 10^6 (renumber the mesh in gmsh: Mesh.RenumberNodes)",
                  path, maxtag, nn);
  if (rc == BCS_OK && !(idx = malloc(sizeof *idx * (maxtag + 1))))
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  int64_t nused = 0;
  if (rc == BCS_OK) {
    /* nodes used by tets, numbered in increasing gmsh tag order (as the mesher does) */
    int64_t *pos = idx;
    for (size_t t = 0; t <= maxtag; t++) pos[t] = -2; /* -2 unknown tag, -1 unused */
    for (size_t i = 0; i < nn; i++) pos[ntag[i]] = -1;
    for (size_t k = 0; rc == BCS_OK && k < r.ne * (size_t)npe; k++) {
      size_t t = r.enodes[10 * (k / (size_t)npe) + k % (size_t)npe];
      if (t > maxtag || pos[t] == -2)
        rc = bcs_fail(e, BCS_EINPUT, "%s: element %zu refers to node %zu, which the file does "
                      "not define", path, r.etag[k / (size_t)npe], t);
      else pos[t] = 0;
    }
    for (size_t t = 0; rc == BCS_OK && t <= maxtag; t++)
      if (pos[t] == 0) pos[t] = ++nused;
    for (size_t t = 0; t <= maxtag; t++) pos[t] = pos[t] > 0 ? pos[t] - 1 : -1;
  }
  if (rc == BCS_OK) rc = bcs_mesh_alloc(m, npe == 10 ? 2 : 1, nused, (int64_t)r.ne, 0, e);
  if (rc == BCS_OK) {
    for (size_t i = 0; i < nn; i++)
      if (idx[ntag[i]] >= 0) memcpy(m->x + 3 * idx[ntag[i]], coord + 3 * i, 3 * sizeof *coord);
    /* region order breast, cavity, chest (file order within each), as the mesher writes */
    int64_t k = 0;
    for (int reg = 1; reg <= 4; reg++)
      for (size_t j = 0; j < r.ne; j++) {
        if (r.ereg[j] != reg) continue;
        int64_t *c = m->cells + (size_t)k * npe;
        for (int a = 0; a < npe; a++) c[a] = idx[r.enodes[10 * j + a]];
        if (npe == 10) { /* gmsh 8:(2,3) 9:(1,3) -> VTK 8:(1,3) 9:(2,3) */
          int64_t s = c[8];
          c[8] = c[9], c[9] = s;
        }
        m->region[k] = reg;
        k++;
      }
  }
  size_t *etag_sorted = NULL;
  if (rc == BCS_OK && !(etag_sorted = malloc(sizeof *etag_sorted * (r.ne + 1))))
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  if (rc == BCS_OK) {
    size_t k = 0;
    for (int reg = 1; reg <= 4; reg++)
      for (size_t j = 0; j < r.ne; j++)
        if (r.ereg[j] == reg) etag_sorted[k++] = r.etag[j];
  }
  int64_t *ct = NULL;
  if (rc == BCS_OK && !(ct = malloc(sizeof *ct * (3 * r.nct + 3))))
    rc = bcs_fail(e, BCS_ENOMEM, "out of memory reading %s", path);
  for (size_t i = 0; rc == BCS_OK && i < 3 * r.nct; i++) {
    size_t t = r.ctri[i];
    if (t > maxtag || idx[t] < 0)
      rc = bcs_fail(e, BCS_EINPUT, "%s: a Dirichlet surface triangle uses node %zu, which is "
                    "not a node of any tetrahedron", path, t);
    else ct[i] = idx[t];
  }
  if (rc == BCS_OK) rc = bcs_mesh_import_units(m, path, o->scale, o->units, &ii->extent_mm, e);
  if (rc == BCS_OK) rc = bcs_mesh_import_check_elements(m, etag_sorted, path, e);
  if (rc == BCS_OK) rc = bcs_mesh_import_check_folds(m, etag_sorted, path, e);
  if (rc == BCS_OK && o->remesh) {
    rc = bcs_mesh_remesh_volume(m, ct, (int64_t)r.nct, path, e);
    if (rc == BCS_OK) rc = bcs_mesh_import_check_folds(m, NULL, path, e);
    size_t gl = strlen(ii->groups);
    if (rc == BCS_OK)
      snprintf(ii->groups + gl, sizeof ii->groups - gl, "; re-meshed by gmsh (--remesh): %lld "
               "tetrahedra", (long long)m->nelem);
  }
  if (rc == BCS_OK)
    rc = bcs_mesh_import_check_quality(m, o->remesh ? NULL : etag_sorted, path,
                                       BCS_IMPORT_QUALITY_FLOOR, e);
  if (rc == BCS_OK) /* boundary rules, and the held-fixed region (mesh_validate.c) */
    rc = bcs_mesh_import_fixed(m, ct, (int64_t)r.nct, o, path, ii->clamp_rule,
                               sizeof ii->clamp_rule, e);
  if (rc == BCS_OK) rc = bcs_mesh_orient_tris(m, e);
  free(ct);
  free(etag_sorted);
  free(idx);
  gmshFree(ntag);
  gmshFree(coord);
  raw_free(&r);
  if (rc) bcs_mesh_free(m);
  return rc;
}

int bcs_mesh_write_msh(const bcs_mesh *m, const char *path, bcs_err *e) {
  int ierr = 0;
  gmshInitialize(0, NULL, 0, &ierr);
  if (ierr) return bcs_fail(e, BCS_ELIB, "gmsh could not be initialised");
  int rc = bcs_gmsh_opt("General.Terminal", 0, e);
  if (rc == BCS_OK) rc = bcs_gmsh_opt("Mesh.MshFileVersion", 4.1, e);
  if (rc == BCS_OK) rc = bcs_gmsh_opt("Mesh.Binary", 0, e);
  if (rc == BCS_OK) rc = bcs_gmsh_opt("Mesh.SaveAll", 0, e);
  size_t *tags = NULL, *en = NULL, *et = NULL;
  size_t ncap = (size_t)(m->npe * m->nelem + m->tri_npe * m->ntri + 1);
  if (rc == BCS_OK) {
    gmshModelAdd("bcsplan-imported", &ierr);
    tags = malloc(sizeof *tags * (size_t)(m->nnodes + 1));
    en = malloc(sizeof *en * ncap);
    et = malloc(sizeof *et * (size_t)(m->nelem + m->ntri + 1));
    if (!tags || !en || !et) rc = bcs_fail(e, BCS_ENOMEM, "out of memory writing %s", path);
  }
  static const char *VN[4] = {"", "breast", "cavity", "chest_wall"};
  static const char *SN[5] = {"", "skin", "cavity_surface", "clamp", "slab_top"};
  for (int d = 3; rc == BCS_OK && d >= 2; d--)
    for (int g = 1; g <= (d == 3 ? 3 : 4); g++) {
      gmshModelAddDiscreteEntity(d, g, NULL, 0, &ierr);
      if (ierr) rc = bcs_gmsh_fail(e, "adding a discrete entity");
    }
  if (rc == BCS_OK) {
    for (int64_t i = 0; i < m->nnodes; i++) tags[i] = (size_t)i + 1;
    gmshModelMeshAddNodes(3, 1, tags, (size_t)m->nnodes, m->x, (size_t)(3 * m->nnodes), NULL, 0,
                          &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "adding nodes");
  }
  size_t next = 1;
  for (int pass = 0; rc == BCS_OK && pass < 2; pass++)
    for (int g = 1; rc == BCS_OK && g <= (pass ? 4 : 3); g++) {
      size_t n = 0, k = 0;
      int npe = pass ? m->tri_npe : m->npe;
      int64_t cnt = pass ? m->ntri : m->nelem;
      for (int64_t i = 0; i < cnt; i++) {
        if ((pass ? m->tri_tag[i] : m->region[i]) != g) continue;
        const int64_t *c = (pass ? m->tris : m->cells) + (size_t)i * npe;
        for (int a = 0; a < npe; a++) en[k + a] = (size_t)c[a] + 1;
        if (!pass && npe == 10) { /* VTK -> gmsh edge order */
          size_t s = en[k + 8];
          en[k + 8] = en[k + 9], en[k + 9] = s;
        }
        k += (size_t)npe;
        et[n++] = next++;
      }
      if (!n) continue;
      int type = pass ? (npe == 6 ? 9 : 2) : (npe == 10 ? 11 : 4);
      gmshModelMeshAddElementsByType(g, type, et, n, en, k, &ierr);
      if (ierr) rc = bcs_gmsh_fail(e, "adding elements");
      int gt = g;
      if (rc == BCS_OK) gmshModelAddPhysicalGroup(pass ? 2 : 3, &gt, 1, g, &ierr);
      if (rc == BCS_OK && !ierr) gmshModelSetPhysicalName(pass ? 2 : 3, g, pass ? SN[g] : VN[g], &ierr);
      if (rc == BCS_OK && ierr) rc = bcs_gmsh_fail(e, "adding a physical group");
    }
  if (rc == BCS_OK) {
    gmshWrite(path, &ierr);
    if (ierr) rc = bcs_gmsh_fail(e, "writing the .msh file");
  }
  free(tags);
  free(en);
  free(et);
  gmshFinalize(&ierr);
  return rc;
}

int bcs_mesher_run_imported(const bcs_patient *p, const bcs_mesh *m, const char *dir,
                            bcs_mesh_info *info, bcs_err *e) {
  bcs_mesh_info local;
  if (!info) info = &local;
  memset(info, 0, sizeof *info);
  double t0 = bcs_wtime();
  BCS_TRY(bcs_mesher_check(p, m, info, e));
  snprintf(info->fidelity, sizeof info->fidelity, "imported");
  info->geometry_key = bcs_patient_geometry_hash(p);
  char path[4200], tmp[4200];
  BCS_TRY(bcs_mkdirs(dir, e));
  bcs_path(tmp, sizeof tmp, dir, "mesh.tmp.msh"); /* gmsh picks the format from the name */
  int rc = bcs_mesh_write_msh(m, tmp, e);
  if (rc) remove(tmp);
  if (rc == BCS_OK) rc = bcs_commit_file(tmp, bcs_path(path, sizeof path, dir, "mesh.msh"), e);
  if (rc == BCS_OK) rc = bcs_mesh_write_h5(m, bcs_path(path, sizeof path, dir, "mesh.h5"), e);
  if (rc == BCS_OK)
    rc = bcs_mesh_write_xdmf(m, "mesh.h5", bcs_path(path, sizeof path, dir, "mesh.xdmf"), e);
  info->t_mesh_s = bcs_wtime() - t0;
  if (rc == BCS_OK)
    rc = bcs_mesh_info_write_json(info, bcs_path(path, sizeof path, dir, "mesh.json"), e);
  if (rc) return bcs_err_context(e, "mesh stage, imported mesh (writing to %s)", dir);
  return BCS_OK;
}
