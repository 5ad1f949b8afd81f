/* rotation.c - a rotation given as three angles (Euler / Tait-Bryan), turned into the
 * axis-angle form the mesher uses.
 *
 * Convention (that of scipy.spatial.transform.Rotation.from_euler, so a user can check a value
 * there): the sequence names the axes in the order the rotations are applied.  Lower case
 * ("xyz") is extrinsic: about the fixed x, then the fixed y, then the fixed z axis, i.e.
 * R = Rz(c) Ry(b) Rx(a).  Upper case ("XYZ") is intrinsic: about x, then the once-rotated y,
 * then the twice-rotated z, i.e. R = Rx(a) Ry(b) Rz(c).  Every rotation is right-handed.
 * Tait-Bryan sequences (three different axes) and proper Euler sequences ("zxz") are both
 * accepted; two consecutive equal axes are not (they are one rotation, not two).
 *
 * The product is formed on unit quaternions (exact composition, no matrix orthogonality to
 * repair), then q and -q are identified so that the angle lies in 0..180 degrees.
 */
#include "bcs_pipeline.h"

#include <ctype.h>
#include <math.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

static void qmul(const double a[4], const double b[4], double r[4]) {
  double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
  r[0] = w, r[1] = x, r[2] = y, r[3] = z;
}

int bcs_euler_sequence_valid(const char *seq) {
  if (!seq || strlen(seq) != 3) return 0;
  int upper = isupper((unsigned char)seq[0]) != 0;
  for (int i = 0; i < 3; i++) {
    int c = (unsigned char)seq[i];
    if ((isupper(c) != 0) != upper) return 0;
    c = tolower(c);
    if (c != 'x' && c != 'y' && c != 'z') return 0;
    if (i > 0 && tolower((unsigned char)seq[i - 1]) == c) return 0;
  }
  return 1;
}

int bcs_euler_to_axis_angle(const char *seq, const double deg[3], double axis[3],
                            double *angle_deg) {
  if (!bcs_euler_sequence_valid(seq)) return 0;
  int intrinsic = isupper((unsigned char)seq[0]) != 0;
  double q[4] = {1, 0, 0, 0};
  for (int i = 0; i < 3; i++) {
    double h = 0.5 * deg[i] * (PI / 180.0), qi[4] = {cos(h), 0, 0, 0}, r[4];
    qi[1 + tolower((unsigned char)seq[i]) - 'x'] = sin(h);
    /* extrinsic: each new rotation acts after the previous ones (left product);
     * intrinsic: about the rotated frame (right product) */
    if (intrinsic) qmul(q, qi, r);
    else qmul(qi, q, r);
    memcpy(q, r, sizeof q);
  }
  if (q[0] < 0)
    for (int k = 0; k < 4; k++) q[k] = -q[k];
  double s = sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(s > 1e-15)) { /* the identity: any axis; z by convention */
    axis[0] = axis[1] = 0, axis[2] = 1;
    *angle_deg = 0;
    return 1;
  }
  for (int k = 0; k < 3; k++) axis[k] = q[k + 1] / s;
  /* rounded to 1e-9 degree: a single-axis sequence then gives exactly its angle (63, not
   * 62.999999999999993), so the two forms write the same patient.json */
  *angle_deg = round(2.0 * atan2(s, q[0]) * (180.0 / PI) * 1e9) / 1e9;
  return 1;
}
