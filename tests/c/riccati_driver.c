/* riccati_driver.c: a main() around the riccati core's sip_solve (ocp/c/riccati_kkt.c + riccati_ip.c) for the
 * sanitizer build of tests/test_riccati_c.py.  Compiled with the C that ocp/riccati.py generates
 * for a problem's stage functions (which ends with the core), under -fsanitize=address,undefined.
 *
 * Input file (little-endian, as written by the test):
 *   int32 magic 0x52494331 ("RIC1"), int32 dims[7] (N, nx, nu, ng, ngN, npk, npg),
 *   then 14 arrays in sip_solve's order: jmask, pk, pg, lbz, ubz, lbg, ubg, z, lam, y, lam_z, g_out,
 *   opts, stats; each an int64 count and that many doubles (count -1: a NULL pointer).
 * Each array is malloc'ed with exactly its count (so a read past it is a sanitizer report).
 * Output file: int32 magic, int32 the returned status, then the 14 arrays after the call (same form).
 * Exit 0 when the call returned (whatever its status); 2 on a malformed input file. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int sip_solve(const int *dims, const double *jmask, const double *pk, const double *pg, const double *lbz,
              const double *ubz, const double *lbg, const double *ubg, double *z, double *lam, double *y,
              double *lam_z, double *g_out, const double *opts, double *stats);

#define N_ARRAYS 14
#define MAGIC 0x52494331
#define MAX_COUNT 100000000LL

static int read_exact(FILE *fh, void *buf, size_t size) { return fread(buf, 1, size, fh) == size; }

int main(int argc, char **argv) {
  if (argc != 3) { fprintf(stderr, "usage: %s input output\n", argv[0]); return 2; }
  FILE *in = fopen(argv[1], "rb");
  if (!in) { fprintf(stderr, "%s: cannot open\n", argv[1]); return 2; }
  int32_t magic = 0, dims32[7];
  if (!read_exact(in, &magic, 4) || magic != MAGIC || !read_exact(in, dims32, sizeof(dims32))) {
    fprintf(stderr, "%s: not a driver input (magic or dims)\n", argv[1]);
    fclose(in);
    return 2;
  }
  int dims[7];
  for (int i = 0; i < 7; i++) dims[i] = dims32[i];
  double *arr[N_ARRAYS] = {0};
  int64_t count[N_ARRAYS];
  for (int a = 0; a < N_ARRAYS; a++) {
    if (!read_exact(in, &count[a], 8) || count[a] < -1 || count[a] > MAX_COUNT) {
      fprintf(stderr, "%s: array %d: bad count\n", argv[1], a);
      fclose(in);
      return 2;
    }
    if (count[a] < 0) continue;
    arr[a] = malloc(count[a] > 0 ? (size_t)count[a] * sizeof(double) : 1);
    if (!arr[a] || !read_exact(in, arr[a], (size_t)count[a] * sizeof(double))) {
      fprintf(stderr, "%s: array %d: short file\n", argv[1], a);
      fclose(in);
      return 2;
    }
  }
  fclose(in);
  int status = sip_solve(dims, arr[0], arr[1], arr[2], arr[3], arr[4], arr[5], arr[6], arr[7], arr[8], arr[9],
                         arr[10], arr[11], arr[12], arr[13]);
  FILE *out = fopen(argv[2], "wb");
  if (!out) { fprintf(stderr, "%s: cannot write\n", argv[2]); return 2; }
  int32_t st32 = status;
  fwrite(&magic, 4, 1, out);
  fwrite(&st32, 4, 1, out);
  for (int a = 0; a < N_ARRAYS; a++) {
    fwrite(&count[a], 8, 1, out);
    if (count[a] > 0) fwrite(arr[a], sizeof(double), (size_t)count[a], out);
    free(arr[a]);
  }
  return fclose(out) == 0 ? 0 : 2;
}
