/* libFuzzer target for the generated C API of one model (default fatip3): arbitrary bytes -> doubles
 * -> every public function.  The property (docs/codegen.md, "Status codes"):
 *   - the status is one of the documented codes (OK, ERR_ARG, ERR_NONFINITE; ERR_NO_CONTACT from zmp);
 *   - OK: every output is finite;  ERR_ARG / ERR_NONFINITE: every output is NaN;
 *   - zmp ERR_NO_CONTACT: x_zmp is NaN and F_z is finite and <= 0;  OK: F_z > 0;
 *   - a non-finite input gives ERR_NONFINITE, a finite p refused by check_params gives ERR_ARG;
 *   - id_zmp (the combined call): the status of inverse_dynamics if that is not OK, else that of zmp;
 *     where it answers (OK, ERR_NO_CONTACT) the separate calls' outputs exactly, else every output NaN;
 * and no crash, no sanitizer report.  Any violation calls abort(), which libFuzzer reports as a crash.
 *
 * Input layout: byte 0 selects the decoding.  Odd: raw IEEE-754 doubles, 8 bytes each (NaN, Inf,
 * subnormals, 1e308 ...).  Even: 2 bytes per value mapped onto a physically plausible range, with a
 * few codes for 0, NaN, +-Inf and a huge value (so the OK and no-contact paths are reached often).
 * Missing bytes read as zero.  Build: tests/fuzz/run_generated.sh. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#ifndef MODEL
#define MODEL fatip3
#define MODEL_H "fatip3.h"
#define UP(x) FATIP3_##x
#endif
#include MODEL_H

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(x) CAT(MODEL, x)
#define NQ UP(NQ)
#define NP UP(NP)

typedef struct { const uint8_t *data; size_t size, pos; int raw; } reader;

static uint8_t byte_at(reader *r) { return r->pos < r->size ? r->data[r->pos++] : 0; }

/* lo..hi: the plausible range of this value (angles, rates, parameters) */
static double next(reader *r, double lo, double hi) {
  if (r->raw) {
    uint8_t b[8];
    double v;
    int i;
    for (i = 0; i < 8; ++i) b[i] = byte_at(r);
    memcpy(&v, b, sizeof v);
    return v;
  } else {
    unsigned code = (unsigned)byte_at(r) | ((unsigned)byte_at(r) << 8);
    switch (code) {
      case 0: return 0.0;
      case 1: return NAN;
      case 2: return INFINITY;
      case 3: return -INFINITY;
      case 4: return 1e300;
      case 5: return -1e-300;
      default: return lo + (hi - lo) * (code / 65535.0);
    }
  }
}

static int all_finite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* a and b equal, entry by entry (NaN equals NaN) */
static int same(const double *a, const double *b, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!(a[i] == b[i] || (isnan(a[i]) && isnan(b[i])))) return 0;
  return 1;
}

static int all_nan(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isnan(v[i])) return 0;
  return 1;
}

/* outputs (a, na) and (b, nb) against the status; inputs_finite: the non-p inputs of this call */
static void expect(int status, int inputs_finite, int p_finite, int p_valid, const double *a, int na,
                   const double *b, int nb) {
  if (!inputs_finite || !p_finite) {
    if (status != UP(ERR_NONFINITE)) abort();
  } else if (!p_valid) {
    if (status != UP(ERR_ARG)) abort();
  }
  if (status == UP(OK)) {
    if (!all_finite(a, na) || !all_finite(b, nb)) abort();
  } else if (status == UP(ERR_ARG) || status == UP(ERR_NONFINITE)) {
    if (!all_nan(a, na) || !all_nan(b, nb)) abort();
  } else {
    abort();                                   /* ERR_EVAL, ERR_NO_CONTACT or an undocumented code */
  }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  static const double p_lo[2] = {0.0, 0.0}, p_hi[2] = {12.0, 0.1};
  double q[NQ], qd[NQ], acc[NQ], p[NP], x[2 * NQ];
  double tau[NQ], u[NQ], qdd[NQ], xz, f[2], com[2], comv[2], H[NQ * NQ], bias[NQ], G[NQ];
  double A[4 * NQ * NQ], B[2 * NQ * NQ], tau2[NQ], u2[NQ], xz2, f2[2];
  reader r;
  int i, s, s_id, s_both, fin_q, fin_qd, fin_acc, fin_p, valid_p;
  r.data = data; r.size = size; r.pos = 0;
  r.raw = byte_at(&r) & 1;
  for (i = 0; i < NQ; ++i) q[i] = next(&r, -3.2, 3.2);
  for (i = 0; i < NQ; ++i) qd[i] = next(&r, -20.0, 20.0);
  for (i = 0; i < NQ; ++i) acc[i] = next(&r, -300.0, 300.0);
  for (i = 0; i < NP; ++i) p[i] = next(&r, i < 2 ? p_lo[i] : -0.5, i < 2 ? p_hi[i] : 6.0);
  for (i = 0; i < NQ; ++i) { x[2 * i] = q[i]; x[2 * i + 1] = qd[i]; }
  fin_q = all_finite(q, NQ); fin_qd = all_finite(qd, NQ); fin_acc = all_finite(acc, NQ);
  fin_p = all_finite(p, NP);
  valid_p = F(_check_params)(p) == -1;
  if (valid_p && !fin_p) abort();              /* check_params must refuse NaN and Inf */

  s = s_id = F(_inverse_dynamics)(q, qd, acc, p, tau, u);
  expect(s, fin_q && fin_qd && fin_acc, fin_p, valid_p, tau, NQ, u, NQ);
  s = F(_forward_dynamics)(q, qd, acc, p, qdd);
  expect(s, fin_q && fin_qd && fin_acc, fin_p, valid_p, qdd, NQ, qdd, 0);
  s = F(_com)(q, qd, p, com, comv);
  expect(s, fin_q && fin_qd, fin_p, valid_p, com, 2, comv, 2);
  s = F(_dynamics_terms)(q, qd, p, H, bias, G);
  expect(s, fin_q && fin_qd, fin_p, valid_p, H, NQ * NQ, bias, NQ);
  if (s == UP(OK) ? !all_finite(G, NQ) : !all_nan(G, NQ)) abort();
  s = F(_linearize)(x, acc, p, A, B);
  expect(s, fin_q && fin_qd && fin_acc, fin_p, valid_p, A, 4 * NQ * NQ, B, 2 * NQ * NQ);
  s = F(_zmp)(q, qd, acc, p, &xz, f);
  if (s == UP(ERR_NO_CONTACT)) {
    if (!fin_q || !fin_qd || !fin_acc || !valid_p) abort();
    if (!isnan(xz) || !all_finite(f, 2) || f[1] > 0.0) abort();
  } else {
    expect(s, fin_q && fin_qd && fin_acc, fin_p, valid_p, &xz, 1, f, 2);
    if (s == UP(OK) && !(f[1] > 0.0)) abort();
  }
  s_both = F(_id_zmp)(q, qd, acc, p, tau2, u2, &xz2, f2);
  if (s_both != (s_id != UP(OK) ? s_id : s)) abort();
  if (s_both == UP(OK) || s_both == UP(ERR_NO_CONTACT)) {
    if (!same(tau2, tau, NQ) || !same(u2, u, NQ) || !same(&xz2, &xz, 1) || !same(f2, f, 2)) abort();
  } else if (!all_nan(tau2, NQ) || !all_nan(u2, NQ) || !isnan(xz2) || !all_nan(f2, 2)) {
    abort();
  }
  return 0;
}
