/* mesher_internal.h - gmsh helpers shared by mesher.c and mesh_import.c (not public). */
#ifndef BCS_MESHER_INTERNAL_H
#define BCS_MESHER_INTERNAL_H

#include "bcs_error.h"

/* BCS_ELIB with gmsh's last error message: "gmsh failed while <what>: ...". */
int bcs_gmsh_fail(bcs_err *e, const char *what);
/* gmshOptionSetNumber with a BCS_ELIB status on refusal. */
int bcs_gmsh_opt(const char *name, double v, bcs_err *e);

#endif
