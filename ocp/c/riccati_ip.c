/* riccati_ip.c: a primal-dual interior-point method for stage-wise NLPs whose KKT systems are solved
 * by a Riccati recursion over the stages (ocp/riccati.py, docs/solvers.md "riccati").
 *
 *   min  sum_k f_k(z_k) + f_N(x_N),      z_k = (x_k, u_k), k = 0 .. N-1
 *   s.t. x_k+1 = F_k(z_k)                (the gap rows; multiplier lam_k+1)
 *        lbg <= g_k(z_k) <= ubg,  lbg <= g_N(x_N) <= ubg      (path rows, with slacks s)
 *        lbz <= z <= ubz                 (bounds; lbz == ubz: a fixed variable)
 *
 * This file is not compiled alone: ocp/riccati.py appends it to the C that CasADi generates for the
 * stage functions sip_stage_eval, sip_stage_fg, sip_stage_hess, sip_term_eval, sip_term_fg and
 * sip_term_hess (one translation unit, one shared library in the disk cache of ocp/cache.py).
 *
 * The method is Ipopt's (Waechter & Biegler 2006) in its basic form: a barrier on the bounds of the
 * variables and slacks, the monotone (Fiacco-McCormick) update of mu, the primal-dual Newton step
 * with the slacks and bound multipliers eliminated, inertia correction (delta_w added to the
 * Hessian until the recursion's factorizations are positive definite), the fraction-to-the-boundary
 * rule and a filter line search with second-order corrections.  Its linear algebra: for each
 * iteration one Riccati factorisation (cost N (nx + nu)^3, not the sparse LDL^T of the whole KKT
 * system); fixed variables of x_0 and of the controls are removed from the recursion; fixed
 * variables of a later state (the terminal posture) are equality rows solved by a Schur complement
 * of one backward and forward pass each.  No global state: one call, one workspace, thread-safe.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <limits.h>
#include <float.h>

#define SIP_FILTER 512
#define SIP_MAX_NZ 256            /* the largest stage (nx + nu) the core takes */
#define SIP_N_OPTS 13
enum { O_TOL, O_MAXIT, O_MU_INIT, O_PUSH, O_WARM, O_MULT_PUSH, O_RHO, O_ACC_TOL, O_ACC_ITER, O_MU_MIN, O_KAPPA_MU,
       O_THETA_MU, O_RELAX };
#define SIP_N_STATS 19
enum { S_ITER, S_STATUS, S_OBJ, S_INF_PR, S_INF_DU, S_COMPL, S_MU, S_REG, S_T_EVAL, S_T_TOTAL, S_N_REG, S_N_SOC,
       S_WORST, S_LS_FAIL, S_UNUSED, S_T_FACTOR, S_T_SCHUR, S_T_SOLVE, S_T_LS };
/* status */
enum { SIP_SOLVED = 0, SIP_MAXITER = 1, SIP_LS_FAIL = 2, SIP_FIXED_INFEASIBLE = 3, SIP_EVAL_ERROR = 4,
       SIP_BAD_INPUT = 5, SIP_NO_MEMORY = 6, SIP_REG_FAIL = 7, SIP_ACCEPTABLE = 8 };

typedef struct {
  int N, nx, nu, nz, ng, ngN, npk, npg, nw, ngt, nlam;
  const double *pk, *pg;
  /* evaluations at the iterate */
  double *f, *grad, *F, *JF, *g, *Jg, *H;
  /* the step's system */
  double *Hm, *q, *b, *P, *K, *Lr, *p, *kff, *L0, *t1, *t2;
  double *dz, *dlam, *ds;
  /* Schur complement of the later fixed variables */
  int m, m_implied, *fix_idx, schur_ready, schur_rank;
  double *hp, *hk, *hx, *qh, *M, *nuv;
  int *jcol, *jrow;
  /* CasADi's work */
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  double t_eval, t_schur, t_solve;
} sip_ws;

static double sip_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* the number of entries of a CasADi sparsity pattern (nrow, ncol, ...): its dense size */
static long long sip_numel(const casadi_int *sp) {
  return sp ? (long long)sp[0] * (long long)sp[1] : -1;
}

/* ---- dense helpers (column-major, leading dimension = rows) ------------------------------------ */
/* C (m x n) = A' (k x m)' B (k x n) + beta C */
static void mtm(int m, int n, int k, const double *A, int lda, const double *B, int ldb, double *C, int ldc, double beta) {
  for (int j = 0; j < n; j++)
    for (int i = 0; i < m; i++) {
      double s = 0.0;
      const double *a = A + i * lda, *bb = B + j * ldb;
      for (int l = 0; l < k; l++) s += a[l] * bb[l];
      C[i + j * ldc] = beta * C[i + j * ldc] + s;
    }
}
/* C (m x n) = A (m x k) B (k x n) */
static void mm(int m, int n, int k, const double *A, int lda, const double *B, int ldb, double *C, int ldc) {
  for (int j = 0; j < n; j++) {
    double *c = C + j * ldc;
    for (int i = 0; i < m; i++) c[i] = 0.0;
    for (int l = 0; l < k; l++) {
      double blj = B[l + j * ldb];
      const double *a = A + l * lda;
      for (int i = 0; i < m; i++) c[i] += a[i] * blj;
    }
  }
}
/* y (m) = A (m x n) x + beta y */
static void mv(int m, int n, const double *A, int lda, const double *x, double *y, double beta) {
  for (int i = 0; i < m; i++) y[i] *= beta;
  for (int j = 0; j < n; j++) {
    double xj = x[j];
    const double *a = A + j * lda;
    for (int i = 0; i < m; i++) y[i] += a[i] * xj;
  }
}
/* y (n) = A' (m x n)' x + beta y */
static void mtv(int m, int n, const double *A, int lda, const double *x, double *y, double beta) {
  for (int j = 0; j < n; j++) {
    double s = 0.0;
    const double *a = A + j * lda;
    for (int i = 0; i < m; i++) s += a[i] * x[i];
    y[j] = beta * y[j] + s;
  }
}
/* Cholesky A = L L' in place (lower triangle); 0 when positive definite */
static int chol(int n, double *A, int lda) {
  for (int j = 0; j < n; j++) {
    double d = A[j + j * lda];
    for (int l = 0; l < j; l++) d -= A[j + l * lda] * A[j + l * lda];
    if (!(d > 0.0)) return -1;
    d = sqrt(d);
    A[j + j * lda] = d;
    for (int i = j + 1; i < n; i++) {
      double s = A[i + j * lda];
      for (int l = 0; l < j; l++) s -= A[i + l * lda] * A[j + l * lda];
      A[i + j * lda] = s / d;
    }
  }
  return 0;
}
/* solve L L' x = b in place (b: n x nrhs) */
static void chol_solve(int n, const double *L, int ldl, double *B, int ldb, int nrhs) {
  for (int r = 0; r < nrhs; r++) {
    double *x = B + r * ldb;
    for (int i = 0; i < n; i++) {
      double s = x[i];
      for (int l = 0; l < i; l++) s -= L[i + l * ldl] * x[l];
      x[i] = s / L[i + i * ldl];
    }
    for (int i = n - 1; i >= 0; i--) {
      double s = x[i];
      for (int l = i + 1; l < n; l++) s -= L[l + i * ldl] * x[l];
      x[i] = s / L[i + i * ldl];
    }
  }
}

/* ---- evaluations --------------------------------------------------------------------------- */
static int sip_finite(const double *v, int n) {
  for (int i = 0; i < n; i++)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* f, grad, F, JF, g, Jg at z (all stages); 0 when every number is finite */
static int sip_eval(sip_ws *W, const double *z) {
  double t0 = sip_now();
  int nz = W->nz, nx = W->nx, ng = W->ng, N = W->N;
  for (int k = 0; k < N; k++) {
    W->arg[0] = z + k * nz; W->arg[1] = z + k * nz + nx; W->arg[2] = W->pk + k * W->npk; W->arg[3] = W->pg;
    W->res[0] = W->f + k; W->res[1] = W->grad + k * nz; W->res[2] = W->F + k * nx; W->res[3] = W->JF + (size_t)k * nx * nz;
    W->res[4] = W->g + k * ng; W->res[5] = W->Jg + (size_t)k * ng * nz;
    if (sip_stage_eval(W->arg, W->res, W->iw, W->w, 0)) return -1;
  }
  W->arg[0] = z + N * nz; W->arg[1] = W->pk + N * W->npk; W->arg[2] = W->pg;
  W->res[0] = W->f + N; W->res[1] = W->grad + N * nz; W->res[2] = W->g + N * ng; W->res[3] = W->Jg + (size_t)N * ng * nz;
  if (sip_term_eval(W->arg, W->res, W->iw, W->w, 0)) return -1;
  W->t_eval += sip_now() - t0;
  return (sip_finite(W->f, N + 1) && sip_finite(W->grad, W->nw) && sip_finite(W->F, N * nx) &&
          sip_finite(W->g, W->ngt) && sip_finite(W->JF, N * nx * nz) && sip_finite(W->Jg, N * ng * nz + W->ngN * nx)) ? 0 : -1;
}

/* objective, gap F and path g only (a trial point): into fobj, Ft (N nx), gt (ngt) */
static int sip_eval_fg(sip_ws *W, const double *z, double *fobj, double *Ft, double *gt) {
  double t0 = sip_now();
  int nz = W->nz, nx = W->nx, ng = W->ng, N = W->N;
  double fk, tot = 0.0;
  for (int k = 0; k < N; k++) {
    W->arg[0] = z + k * nz; W->arg[1] = z + k * nz + nx; W->arg[2] = W->pk + k * W->npk; W->arg[3] = W->pg;
    W->res[0] = &fk; W->res[1] = Ft + k * nx; W->res[2] = gt + k * ng;
    if (sip_stage_fg(W->arg, W->res, W->iw, W->w, 0)) return -1;
    tot += fk;
  }
  W->arg[0] = z + N * nz; W->arg[1] = W->pk + N * W->npk; W->arg[2] = W->pg;
  W->res[0] = &fk; W->res[1] = gt + N * ng;
  if (sip_term_fg(W->arg, W->res, W->iw, W->w, 0)) return -1;
  tot += fk;
  *fobj = tot;
  W->t_eval += sip_now() - t0;
  return (isfinite(tot) && sip_finite(Ft, N * nx) && sip_finite(gt, W->ngt)) ? 0 : -1;
}

/* the Hessian of the Lagrangian, stage blocks, at z with multipliers lam (gap) and y (path) */
static int sip_hess(sip_ws *W, const double *z, const double *lam, const double *y) {
  double t0 = sip_now();
  int nz = W->nz, nx = W->nx, ng = W->ng, N = W->N;
  double sigma = 1.0;
  for (int k = 0; k < N; k++) {
    W->arg[0] = z + k * nz; W->arg[1] = z + k * nz + nx; W->arg[2] = W->pk + k * W->npk; W->arg[3] = W->pg;
    W->arg[4] = &sigma; W->arg[5] = lam + k * nx; W->arg[6] = y + k * ng;
    W->res[0] = W->H + (size_t)k * nz * nz;
    if (sip_stage_hess(W->arg, W->res, W->iw, W->w, 0)) return -1;
  }
  W->arg[0] = z + N * nz; W->arg[1] = W->pk + N * W->npk; W->arg[2] = W->pg; W->arg[3] = &sigma; W->arg[4] = y + N * ng;
  W->res[0] = W->H + (size_t)N * nz * nz;
  if (sip_term_hess(W->arg, W->res, W->iw, W->w, 0)) return -1;
  W->t_eval += sip_now() - t0;
  return sip_finite(W->H, N * nz * nz + nx * nx) ? 0 : -1;
}

/* ---- the Riccati recursion ------------------------------------------------------------------ */
/* The gap Jacobian's structural pattern (the same at every stage; CasADi's): column c of
 * (A B) has rows W->jrow[W->jcol[c] .. W->jcol[c+1]-1].  Products with A and B skip its zeros
 * (the chain-of-integrators A of a collocation has a fifth of its entries). */

/* C (nx x n) = P (nx x nx) X_cols, X = columns c0 .. c0+n-1 of JF_k (sparse) */
static void sp_mm(const sip_ws *W, const double *P, const double *JF, int c0, int n, double *C) {
  int nx = W->nx;
  for (int j = 0; j < n; j++) {
    double *c = C + j * nx;
    for (int i = 0; i < nx; i++) c[i] = 0.0;
    for (int e = W->jcol[c0 + j]; e < W->jcol[c0 + j + 1]; e++) {
      int l = W->jrow[e];
      double a = JF[l + (c0 + j) * nx];
      const double *pl = P + l * nx;
      for (int i = 0; i < nx; i++) c[i] += pl[i] * a;
    }
  }
}
/* C (n x m) += X' Y, X = columns c0 .. c0+n-1 of JF_k (sparse), Y (nx x m) */
static void sp_tm(const sip_ws *W, const double *JF, int c0, int n, const double *Y, int m, double *C, int ldc) {
  int nx = W->nx;
  for (int i = 0; i < n; i++)
    for (int e = W->jcol[c0 + i]; e < W->jcol[c0 + i + 1]; e++) {
      int l = W->jrow[e];
      double a = JF[l + (c0 + i) * nx];
      for (int j = 0; j < m; j++) C[i + j * ldc] += a * Y[l + j * nx];
    }
}
/* y (nx) += X v, X = columns c0 .. c0+n-1 of JF_k */
static void sp_mv(const sip_ws *W, const double *JF, int c0, int n, const double *v, double *y) {
  int nx = W->nx;
  for (int j = 0; j < n; j++) {
    double vj = v[j];
    if (vj == 0.0) continue;
    for (int e = W->jcol[c0 + j]; e < W->jcol[c0 + j + 1]; e++) y[W->jrow[e]] += JF[W->jrow[e] + (c0 + j) * nx] * vj;
  }
}

/* factorise the stage-wise KKT system of Hm (modified Hessian blocks), JF; fixed: the fixed mask
 * of z.  0, or -1 when a factorisation is not positive definite (the inertia is wrong).
 * Per stage: R = Huu + B'PB = L L'; Y = L^-1 S (S = Hux + B'PA); K = -L'^-1 Y; P = Q - Y'Y. */
static int sip_factor(sip_ws *W, const unsigned char *fixed) {
  int N = W->N, nx = W->nx, nu = W->nu, nz = W->nz;
  double *PA = W->t1, *PB = W->t2;
  for (int j = 0; j < nx; j++)
    for (int i = 0; i < nx; i++) W->P[(size_t)N * nx * nx + i + j * nx] = W->Hm[(size_t)N * nz * nz + i + j * nx];
  for (int k = N - 1; k >= 0; k--) {
    const double *Pn = W->P + (size_t)(k + 1) * nx * nx, *JF = W->JF + (size_t)k * nx * nz;
    const double *Hk = W->Hm + (size_t)k * nz * nz;
    double *Pk = W->P + (size_t)k * nx * nx, *Kk = W->K + (size_t)k * nu * nx, *R = W->Lr + (size_t)k * nu * nu;
    const unsigned char *fu = fixed + k * nz + nx;
    sp_mm(W, Pn, JF, 0, nx, PA);                           /* P A */
    sp_mm(W, Pn, JF, nx, nu, PB);                          /* P B */
    for (int j = 0; j < nx; j++)                           /* Q = Hxx + A' P A */
      for (int i = 0; i < nx; i++) Pk[i + j * nx] = Hk[i + j * nz];
    sp_tm(W, JF, 0, nx, PA, nx, Pk, nx);
    for (int j = 0; j < nx; j++)                           /* S = Hux + B' P A, into K */
      for (int i = 0; i < nu; i++) Kk[i + j * nu] = Hk[nx + i + j * nz];
    sp_tm(W, JF, nx, nu, PA, nx, Kk, nu);
    for (int j = 0; j < nu; j++)                           /* R = Huu + B' P B */
      for (int i = 0; i < nu; i++) R[i + j * nu] = Hk[nx + i + (nx + j) * nz];
    sp_tm(W, JF, nx, nu, PB, nu, R, nu);
    for (int i = 0; i < nu; i++)
      if (fu[i]) {                                         /* a fixed control: du_i = 0 */
        for (int j = 0; j < nu; j++) R[i + j * nu] = R[j + i * nu] = 0.0;
        R[i + i * nu] = 1.0;
        for (int j = 0; j < nx; j++) Kk[i + j * nu] = 0.0;
      }
    if (chol(nu, R, nu)) return -1;
    for (int j = 0; j < nx; j++) {                         /* Y = L^-1 S (in K) */
      double *y = Kk + j * nu;
      for (int i = 0; i < nu; i++) {
        double s = y[i];
        for (int l = 0; l < i; l++) s -= R[i + l * nu] * y[l];
        y[i] = s / R[i + i * nu];
      }
    }
    for (int j = 0; j < nx; j++)                           /* P = Q - Y'Y, symmetric */
      for (int i = j; i < nx; i++) {
        double s = 0.0;
        for (int l = 0; l < nu; l++) s += Kk[l + i * nu] * Kk[l + j * nu];
        double v = 0.5 * (Pk[i + j * nx] + Pk[j + i * nx]) - s;
        Pk[i + j * nx] = Pk[j + i * nx] = v;
      }
    for (int j = 0; j < nx; j++) {                         /* K = -L'^-1 Y */
      double *y = Kk + j * nu;
      for (int i = nu - 1; i >= 0; i--) {
        double s = y[i];
        for (int l = i + 1; l < nu; l++) s -= R[l + i * nu] * y[l];
        y[i] = s / R[i + i * nu];
      }
      for (int i = 0; i < nu; i++) y[i] = -y[i];
    }
  }
  /* x_0: the free components from P_0 */
  memcpy(W->L0, W->P, sizeof(double) * nx * nx);
  for (int i = 0; i < nx; i++)
    if (fixed[i]) {
      for (int j = 0; j < nx; j++) W->L0[i + j * nx] = W->L0[j + i * nx] = 0.0;
      W->L0[i + i * nx] = 1.0;
    }
  return chol(nx, W->L0, nx);
}

/* one solve with the factorisation: gradient q (nw), gap residuals b (N nx; NULL: zero) -> dz (nw),
 * lam (N nx: the gap rows' new multipliers; NULL: not wanted) */
static void sip_backsolve(sip_ws *W, const unsigned char *fixed, const double *q, const double *b, double *dz, double *lam) {
  int N = W->N, nx = W->nx, nu = W->nu, nz = W->nz;
  double *t = W->t1, *ru = W->t2;
  memcpy(W->p + (size_t)N * nx, q + (size_t)N * nz, sizeof(double) * nx);
  for (int k = N - 1; k >= 0; k--) {
    const double *Pn = W->P + (size_t)(k + 1) * nx * nx, *pn = W->p + (size_t)(k + 1) * nx;
    const double *JF = W->JF + (size_t)k * nx * nz, *R = W->Lr + (size_t)k * nu * nu;
    const double *Kk = W->K + (size_t)k * nu * nx;
    double *pk = W->p + (size_t)k * nx, *kf = W->kff + (size_t)k * nu;
    const unsigned char *fu = fixed + k * nz + nx;
    for (int i = 0; i < nx; i++) t[i] = pn[i];
    if (b) mv(nx, nx, Pn, nx, b + k * nx, t, 1.0);       /* t = P b + p */
    for (int i = 0; i < nu; i++) ru[i] = q[k * nz + nx + i];
    sp_tm(W, JF, nx, nu, t, 1, ru, nu);                    /* ru = qu + B' t */
    for (int i = 0; i < nu; i++)
      if (fu[i]) ru[i] = 0.0;
    for (int i = 0; i < nu; i++) kf[i] = ru[i];
    chol_solve(nu, R, nu, kf, nu, 1);
    for (int i = 0; i < nu; i++) kf[i] = -kf[i];           /* kff = -R^-1 ru */
    for (int i = 0; i < nx; i++) pk[i] = q[k * nz + i];
    sp_tm(W, JF, 0, nx, t, 1, pk, nx);                     /* rx = qx + A' t */
    mtv(nu, nx, Kk, nu, ru, pk, 1.0);                      /* p = rx + S' kff = rx + K' ru */
  }
  for (int i = 0; i < nx; i++) dz[i] = fixed[i] ? 0.0 : -W->p[i];      /* dx_0 on the free components */
  chol_solve(nx, W->L0, nx, dz, nx, 1);
  for (int i = 0; i < nx; i++)
    if (fixed[i]) dz[i] = 0.0;
  for (int k = 0; k < N; k++) {
    const double *JF = W->JF + (size_t)k * nx * nz, *Kk = W->K + (size_t)k * nu * nx;
    double *dx = dz + k * nz, *du = dx + nx, *dxn = dz + (k + 1) * nz;
    for (int i = 0; i < nu; i++) du[i] = W->kff[k * nu + i];
    mv(nu, nx, Kk, nu, dx, du, 1.0);
    for (int i = 0; i < nx; i++) dxn[i] = b ? b[k * nx + i] : 0.0;
    sp_mv(W, JF, 0, nx, dx, dxn);
    sp_mv(W, JF, nx, nu, du, dxn);
    if (lam) {
      const double *Pn = W->P + (size_t)(k + 1) * nx * nx, *pn = W->p + (size_t)(k + 1) * nx;
      double *l = lam + k * nx;
      for (int i = 0; i < nx; i++) l[i] = pn[i];
      mv(nx, nx, Pn, nx, dxn, l, 1.0);                     /* lam_k+1 = P dx_k+1 + p */
    }
  }
}

/* The Schur matrix of the fixed later-state rows: column j = the fixed rows of the step for a unit
 * gradient on fixed variable j (b = 0, q = e_j), all m columns in one backward and one forward pass,
 * and only up to the last fixed stage.  Mout[i + j m] = dz^j[idx_i]. */
static void sip_schur_columns(sip_ws *W, const unsigned char *fixed, double *Mout) {
  int nx = W->nx, nu = W->nu, nz = W->nz, m = W->m;
  int klast = W->fix_idx[m - 1] / nz;
  double *Pm = W->hp, *Kf = W->hk, *dx = W->hx, *dxn = W->hx + (size_t)nx * m, *du = W->hx + 2 * (size_t)nx * m;
  memset(Pm, 0, sizeof(double) * (size_t)(klast + 1) * nx * m);
  for (int j = 0; j < m; j++) Pm[(size_t)(W->fix_idx[j] / nz) * nx * m + W->fix_idx[j] % nz + (size_t)j * nx] = 1.0;
  for (int k = klast - 1; k >= 0; k--) {
    const double *pn = Pm + (size_t)(k + 1) * nx * m, *JF = W->JF + (size_t)k * nx * nz;
    const double *R = W->Lr + (size_t)k * nu * nu, *Kk = W->K + (size_t)k * nu * nx;
    double *pk = Pm + (size_t)k * nx * m, *kf = Kf + (size_t)k * nu * m;
    const unsigned char *fu = fixed + k * nz + nx;
    for (int i = 0; i < nu * m; i++) kf[i] = 0.0;
    sp_tm(W, JF, nx, nu, pn, m, kf, nu);                   /* ru = B' p */
    for (int i = 0; i < nu; i++)
      if (fu[i]) for (int j = 0; j < m; j++) kf[i + j * nu] = 0.0;
    sp_tm(W, JF, 0, nx, pn, m, pk, nx);                    /* p += A' p_next ... */
    mtm(nx, m, nu, Kk, nu, kf, nu, pk, nx, 1.0);           /* ... + K' ru */
    chol_solve(nu, R, nu, kf, nu, m);
    for (int i = 0; i < nu * m; i++) kf[i] = -kf[i];       /* kff = -R^-1 ru */
  }
  for (int j = 0; j < m; j++)
    for (int i = 0; i < nx; i++) dx[i + j * nx] = fixed[i] ? 0.0 : -Pm[i + (size_t)j * nx];
  chol_solve(nx, W->L0, nx, dx, nx, m);
  for (int j = 0; j < m; j++)
    for (int i = 0; i < nx; i++) if (fixed[i]) dx[i + j * nx] = 0.0;
  int next = 0;                                            /* the next fixed row to record */
  for (int k = 0; k < klast; k++) {
    const double *JF = W->JF + (size_t)k * nx * nz, *Kk = W->K + (size_t)k * nu * nx, *kf = Kf + (size_t)k * nu * m;
    mm(nu, m, nx, Kk, nu, dx, nx, du, nu);
    for (int i = 0; i < nu * m; i++) du[i] += kf[i];
    for (int j = 0; j < m; j++) {
      double *y = dxn + (size_t)j * nx;
      for (int i = 0; i < nx; i++) y[i] = 0.0;
      sp_mv(W, JF, 0, nx, dx + (size_t)j * nx, y);
      sp_mv(W, JF, nx, nu, du + (size_t)j * nu, y);
    }
    while (next < m && W->fix_idx[next] / nz == k + 1) {
      int c = W->fix_idx[next] % nz;
      for (int j = 0; j < m; j++) Mout[next + j * m] = dxn[c + (size_t)j * nx];
      next++;
    }
    double *tmp = dx; dx = dxn; dxn = tmp;
  }
}

/* pivoted Cholesky of the m x m positive semi-definite A (in place): rank, perm; pivots below
 * tol * max diagonal are dropped (a redundant fixed row) */
static int pchol(int m, double *A, int *perm, double tol) {
  double dmax = 0.0;
  for (int i = 0; i < m; i++) { perm[i] = i; if (A[i + i * m] > dmax) dmax = A[i + i * m]; }
  int r = 0;
  for (; r < m; r++) {
    int best = r;
    for (int i = r + 1; i < m; i++) if (A[i + i * m] > A[best + best * m]) best = i;
    if (!(A[best + best * m] > tol * dmax) || dmax <= 0.0) break;
    if (best != r) {                                       /* symmetric swap of r and best */
      for (int i = 0; i < m; i++) { double v = A[r + i * m]; A[r + i * m] = A[best + i * m]; A[best + i * m] = v; }
      for (int i = 0; i < m; i++) { double v = A[i + r * m]; A[i + r * m] = A[i + best * m]; A[i + best * m] = v; }
      int t = perm[r]; perm[r] = perm[best]; perm[best] = t;
    }
    double d = sqrt(A[r + r * m]);
    A[r + r * m] = d;
    for (int i = r + 1; i < m; i++) A[i + r * m] /= d;
    for (int j = r + 1; j < m; j++)                      /* the whole trailing block: it stays symmetric */
      for (int i = r + 1; i < m; i++) A[i + j * m] -= A[i + r * m] * A[j + r * m];
  }
  return r;
}

/* the step of the system (W->q, W->b): dz, dlam (the gap rows' new multipliers) with the later
 * fixed variables held.  Their multipliers nu solve the Schur system -M nu = dz0_fixed (M: the
 * fixed rows of the unit-gradient solves, once per factorisation); the step is then one more
 * solve with the gradient q + E' nu.  *worst: the largest fixed row left after it (0 when met) */
static int sip_step(sip_ws *W, const unsigned char *fixed, double *worst) {
  int nw = W->nw, m = W->m;
  *worst = 0.0;
  sip_backsolve(W, fixed, W->q, W->b, W->dz, W->dlam);
  if (m == 0) {
    for (int i = 0; i < W->m_implied; i++) {
      double v = fabs(W->dz[W->fix_idx[i]]);
      W->dz[W->fix_idx[i]] = 0.0;
      if (v > *worst) *worst = v;
    }
    return 0;
  }
  int *perm = (int *)(W->nuv + m);
  if (!W->schur_ready) {                                 /* once per factorisation */
    double t0 = sip_now();
    sip_schur_columns(W, fixed, W->M);
    for (int i = 0; i < m * m; i++) W->M[i] = -W->M[i];
    for (int j = 0; j < m; j++)
      for (int i = j + 1; i < m; i++) {
        double v = 0.5 * (W->M[i + j * m] + W->M[j + i * m]);
        W->M[i + j * m] = W->M[j + i * m] = v;
      }
    W->schur_rank = pchol(m, W->M, perm, 1e-13);
    W->schur_ready = 1;
    W->t_schur += sip_now() - t0;
  }
  int r = W->schur_rank;
  double *rhs = W->nuv;
  for (int i = 0; i < m; i++) rhs[i] = W->dz[W->fix_idx[perm[i]]];
  for (int i = 0; i < r; i++) {                          /* L L' v = rhs on the first r (permuted) rows */
    double s = rhs[i];
    for (int l = 0; l < i; l++) s -= W->M[i + l * m] * rhs[l];
    rhs[i] = s / W->M[i + i * m];
  }
  for (int i = r - 1; i >= 0; i--) {
    double s = rhs[i];
    for (int l = i + 1; l < r; l++) s -= W->M[l + i * m] * rhs[l];
    rhs[i] = s / W->M[i + i * m];
  }
  for (int i = r; i < m; i++) rhs[i] = 0.0;
  memcpy(W->qh, W->q, sizeof(double) * nw);
  for (int i = 0; i < m; i++) W->qh[W->fix_idx[perm[i]]] += rhs[i];
  sip_backsolve(W, fixed, W->qh, W->b, W->dz, W->dlam);
  /* refinement: the fixed rows' residual through the same Schur factor, twice at most (an
   * ill-conditioned M, e.g. bounds a hair apart) */
  for (int pass = 0; pass < 2; pass++) {
    double res = 0.0, scale = 0.0;
    for (int i = 0; i < m; i++) res = fmax(res, fabs(W->dz[W->fix_idx[i]]));
    for (int i = 0; i < nw; i++) scale = fmax(scale, fabs(W->dz[i]));
    if (!(res > 1e-12 * fmax(1.0, scale))) break;
    for (int i = 0; i < m; i++) rhs[i] = W->dz[W->fix_idx[perm[i]]];
    for (int i = 0; i < r; i++) {
      double s2 = rhs[i];
      for (int l = 0; l < i; l++) s2 -= W->M[i + l * m] * rhs[l];
      rhs[i] = s2 / W->M[i + i * m];
    }
    for (int i = r - 1; i >= 0; i--) {
      double s2 = rhs[i];
      for (int l = i + 1; l < r; l++) s2 -= W->M[l + i * m] * rhs[l];
      rhs[i] = s2 / W->M[i + i * m];
    }
    for (int i = r; i < m; i++) rhs[i] = 0.0;
    for (int i = 0; i < m; i++) W->qh[W->fix_idx[perm[i]]] += rhs[i];
    sip_backsolve(W, fixed, W->qh, W->b, W->dz, W->dlam);
  }
  double wr = 0.0;
  for (int i = 0; i < m + W->m_implied; i++) {           /* the Schur rows, then the implied ones */
    double v = fabs(W->dz[W->fix_idx[i]]);
    W->dz[W->fix_idx[i]] = 0.0;
    if (!(v <= wr)) wr = v;                              /* NaN propagates */
  }
  *worst = wr;
  return 0;
}


/* ---- the interior-point method ---------------------------------------------------------------- */
static double frac_to_boundary(int n, const double *x, const double *dx, const double *lo, const double *hi,
                               const unsigned char *hl, const unsigned char *hu, double tau) {
  double a = 1.0;
  for (int i = 0; i < n; i++) {
    if (hl[i] && dx[i] < 0.0) { double t = -tau * (x[i] - lo[i]) / dx[i]; if (t < a) a = t; }
    if (hu[i] && dx[i] > 0.0) { double t = tau * (hi[i] - x[i]) / dx[i]; if (t < a) a = t; }
  }
  return a;
}
static double frac_mult(int n, const double *v, const double *dv, const unsigned char *has, double tau) {
  double a = 1.0;
  for (int i = 0; i < n; i++)
    if (has[i] && dv[i] < 0.0) { double t = -tau * v[i] / dv[i]; if (t < a) a = t; }
  return a;
}

/* barrier objective of (z, s) given the objective value */
static double barrier(int n, const double *x, const double *lo, const double *hi, const unsigned char *hl,
                      const unsigned char *hu, double mu) {
  double s = 0.0;
  for (int i = 0; i < n; i++) {
    if (hl[i]) s -= mu * log(x[i] - lo[i]);
    if (hu[i]) s -= mu * log(hi[i] - x[i]);
  }
  return s;
}

/* l1 norm of the constraint residuals: gaps F_k - x_k+1 and path g - s */
static double theta_of(sip_ws *W, const double *z, const double *Fv, const double *gv, const double *s) {
  double t = 0.0;
  int N = W->N, nx = W->nx, nz = W->nz;
  for (int k = 0; k < N; k++)
    for (int i = 0; i < nx; i++) t += fabs(Fv[k * nx + i] - z[(k + 1) * nz + i]);
  for (int i = 0; i < W->ngt; i++) t += fabs(gv[i] - s[i]);
  return t;
}

/* q = grad phi_z + Jg' (Sigma_s (gv - sv) + grad phi_s)  (the condensed system's gradient) */
static void sip_rhs(sip_ws *W, const double *gpz, const double *gps, const double *sig, const double *gv,
                    const double *sv, double *scratch) {
  int N = W->N, nz = W->nz, ng = W->ng, nx = W->nx;
  for (int i = 0; i < W->nw; i++) W->q[i] = gpz[i];
  for (int i = 0; i < W->ngt; i++) scratch[i] = sig[i] * (gv[i] - sv[i]) + gps[i];
  for (int k = 0; k < N; k++) mtv(ng, nz, W->Jg + (size_t)k * ng * nz, ng, scratch + k * ng, W->q + k * nz, 1.0);
  mtv(W->ngN, nx, W->Jg + (size_t)N * ng * nz, W->ngN, scratch + N * ng, W->q + N * nz, 1.0);
}

/* ds = (gv - sv) + Jg dz  (the slacks' step from the linearised path rows) */
static void sip_slack_step(sip_ws *W, const double *dz, const double *gv, const double *sv, double *ds) {
  int N = W->N, nz = W->nz, ng = W->ng, nx = W->nx;
  for (int i = 0; i < W->ngt; i++) ds[i] = gv[i] - sv[i];
  for (int k = 0; k < N; k++) mv(ng, nz, W->Jg + (size_t)k * ng * nz, ng, dz + k * nz, ds + k * ng, 1.0);
  mv(W->ngN, nx, W->Jg + (size_t)N * ng * nz, W->ngN, dz + N * nz, ds + N * ng, 1.0);
}

/* a <= b up to 10 machine epsilons of |base| */
static int sip_le(double a, double b, double base) {
  return a - b <= 10.0 * DBL_EPSILON * fabs(base);
}

/* the filter's verdict on the trial point (zt, st): 1 accepted.  phit, tht: its barrier objective
 * and infeasibility (NaN when an evaluation failed: the step is shortened) */
static int sip_trial(sip_ws *W, const double *zt, const double *st, const double *lbz, const double *ubz,
                     const double *lbg, const double *ubg, const unsigned char *hlz, const unsigned char *huz,
                     const unsigned char *hls, const unsigned char *hus, double mu, double *Ft, double *gt,
                     const double *filt, int nfilt, double theta_max, double th0, double phi0, double adphi,
                     int switching, double *phit, double *tht) {
  double ft;
  *phit = *tht = NAN;
  if (sip_eval_fg(W, zt, &ft, Ft, gt)) return 0;
  double ph = ft + barrier(W->nw, zt, lbz, ubz, hlz, huz, mu) + barrier(W->ngt, st, lbg, ubg, hls, hus, mu);
  double th = theta_of(W, zt, Ft, gt, st);
  if (!isfinite(ph) || !isfinite(th)) return 0;
  *phit = ph; *tht = th;
  if (th > theta_max) return 0;
  for (int j = 0; j < nfilt; j++)
    if (th >= filt[2 * j] && ph >= filt[2 * j + 1]) return 0;
  /* comparisons up to rounding of the values compared (Ipopt's Compare_le: a large constant in the
   * objective must not make every step fail on its last digits) */
  if (switching) return sip_le(ph, phi0 + 1e-8 * adphi, phi0);  /* Armijo on the barrier objective */
  return sip_le(th, (1 - 1e-5) * th0, th0) || sip_le(ph, phi0 - 1e-8 * th0, phi0);   /* progress in one */
}

int sip_solve(const int *dims, const double *jmask, const double *pk, const double *pg, const double *lbz, const double *ubz,
              const double *lbg, const double *ubg, double *z, double *lam, double *y, double *lam_z,
              double *g_out, const double *opts, double *stats) {
  double t_start = sip_now(), t_factor = 0.0, t_ls = 0.0;
  sip_ws Wv, *W = &Wv;
  memset(W, 0, sizeof(*W));
  int N = dims[0], nx = dims[1], nu = dims[2], ng = dims[3], ngN = dims[4], npk = dims[5], npg = dims[6];
  for (int i = 0; i < SIP_N_STATS; i++) stats[i] = 0.0;
  stats[S_OBJ] = NAN;
  /* the dimensions: positive, the library's own (its stage functions' inputs and path rows), and
   * sizes that fit an int */
  if (N < 1 || nx < 1 || nu < 0 || ng < 0 || ngN != ng || npk < 0 || npg < 0 || nx + nu > SIP_MAX_NZ ||
      sip_numel(sip_stage_eval_sparsity_in(0)) != nx || sip_numel(sip_stage_eval_sparsity_in(1)) != nu ||
      sip_numel(sip_stage_eval_sparsity_in(2)) != npk || sip_numel(sip_stage_eval_sparsity_in(3)) != npg ||
      sip_numel(sip_stage_eval_sparsity_out(4)) != ng || sip_numel(sip_term_eval_sparsity_in(0)) != nx ||
      sip_numel(sip_term_eval_sparsity_out(2)) != ngN ||
      (long long)N * (nx + nu) * (nx + nu) > (long long)(INT_MAX / 8) || (long long)N * npk > (long long)(INT_MAX / 8)) {
    stats[S_STATUS] = SIP_BAD_INPUT;
    return SIP_BAD_INPUT;
  }
  int nz = nx + nu, nw = N * nz + nx, ngt = N * ng + ngN, nlam = N * nx;
  W->N = N; W->nx = nx; W->nu = nu; W->nz = nz; W->ng = ng; W->ngN = ngN; W->npk = npk; W->npg = npg;
  W->nw = nw; W->ngt = ngt; W->nlam = nlam; W->pk = pk; W->pg = pg;
  /* options (the Python layer checks them; here: anything out of range is refused, NaN too) */
  for (int i = 0; i < SIP_N_OPTS; i++)
    if (!isfinite(opts[i])) { stats[S_STATUS] = SIP_BAD_INPUT; return SIP_BAD_INPUT; }
  double tol = opts[O_TOL], mu = opts[O_MU_INIT], push = opts[O_PUSH], mult_push = opts[O_MULT_PUSH];
  if (!(tol > 0 && tol < 1 && mu > 0 && push > 0 && push <= 0.5 && mult_push > 0 && opts[O_MAXIT] >= 0 &&
        opts[O_MAXIT] <= 1e9 && opts[O_ACC_ITER] >= 0 && opts[O_ACC_ITER] <= 1e9 && opts[O_RELAX] >= 0 && opts[O_RELAX] < 1)) {
    stats[S_STATUS] = SIP_BAD_INPUT;
    return SIP_BAD_INPUT;
  }
  int maxit = (int)opts[O_MAXIT], warm = opts[O_WARM] != 0.0;
  double acc_tol = opts[O_ACC_TOL], rho = opts[O_RHO] > 0 ? opts[O_RHO] : 1.0, relax = opts[O_RELAX];
  int acc_iter = (int)opts[O_ACC_ITER];
  /* Ipopt's mu_min 1e-11 when not given (below it the fraction to the boundary is 1 in double) */
  double mu_min = opts[O_MU_MIN] > 0 ? opts[O_MU_MIN] : fmax(tol / 10.0, 1e-11);
  double kappa_mu = opts[O_KAPPA_MU] > 0 && opts[O_KAPPA_MU] < 1 ? opts[O_KAPPA_MU] : 0.2;
  double theta_mu = opts[O_THETA_MU] > 1 && opts[O_THETA_MU] < 2 ? opts[O_THETA_MU] : 1.5;

  /* CasADi's work sizes: the largest over the six functions */
  casadi_int sa = 0, sr = 0, si = 0, sw = 0, a_, r_, i_, w_;
#define SIP_WORK(fn) fn##_work(&a_, &r_, &i_, &w_); if (a_ > sa) sa = a_; if (r_ > sr) sr = r_; if (i_ > si) si = i_; if (w_ > sw) sw = w_;
  SIP_WORK(sip_stage_eval) SIP_WORK(sip_stage_fg) SIP_WORK(sip_stage_hess) SIP_WORK(sip_term_eval)
  SIP_WORK(sip_term_fg) SIP_WORK(sip_term_hess)
#undef SIP_WORK
  if (sa < 8) sa = 8;
  if (sr < 8) sr = 8;
  /* fixed variables: x_0's and the controls' are held in the recursion; later states' by Schur */
  unsigned char *fixed = calloc(nw, 1), *hlz = calloc(nw, 1), *huz = calloc(nw, 1);
  unsigned char *hls = calloc(ngt > 0 ? ngt : 1, 1), *hus = calloc(ngt > 0 ? ngt : 1, 1);
  double *bnd = calloc(2 * (size_t)nw + 2 * (size_t)(ngt > 0 ? ngt : 1), sizeof(double));
  int m = 0, status = SIP_SOLVED, written = 0;
  int *jcol = NULL, *jrow = NULL, *fix_idx = NULL;
  double *mem = NULL;
  if (!fixed || !hlz || !huz || !hls || !hus || !bnd) { status = SIP_NO_MEMORY; goto done; }
  /* the bounds: |b| >= 1e19 is no bound (Ipopt's nlp_lower/upper_bound_inf); the others relaxed by
   * relax max(1, |b|) (Ipopt's bound_relax_factor), fixed variables (lbz == ubz) held exactly */
  double *lz_r = bnd, *uz_r = bnd + nw, *lg_r = bnd + 2 * nw, *ug_r = lg_r + (ngt > 0 ? ngt : 1);
  for (int i = 0; i < nw; i++) {
    if (!(lbz[i] <= ubz[i]) || lbz[i] >= 1e19 || ubz[i] <= -1e19) status = SIP_BAD_INPUT;
    lz_r[i] = lbz[i]; uz_r[i] = ubz[i];
    if (lbz[i] == ubz[i]) {
      fixed[i] = 1;
      int k = i / nz, c = i % nz;
      if (k >= 1 && c < nx) m++;
    } else {
      hlz[i] = lbz[i] > -1e19;
      huz[i] = ubz[i] < 1e19;
      if (hlz[i]) lz_r[i] -= relax * fmax(1.0, fabs(lbz[i]));
      if (huz[i]) uz_r[i] += relax * fmax(1.0, fabs(ubz[i]));
    }
  }
  for (int i = 0; i < ngt; i++) {
    /* a path row's bounds: lower < upper (an equality path row has no interior for its slack) */
    if (!(lbg[i] < ubg[i]) || lbg[i] >= 1e19 || ubg[i] <= -1e19) status = SIP_BAD_INPUT;
    hls[i] = lbg[i] > -1e19;
    hus[i] = ubg[i] < 1e19;
    lg_r[i] = hls[i] ? lbg[i] - relax * fmax(1.0, fabs(lbg[i])) : lbg[i];
    ug_r[i] = hus[i] ? ubg[i] + relax * fmax(1.0, fabs(ubg[i])) : ubg[i];
  }
  /* a warm start's numbers must be finite; a cold start's x0 too */
  for (int i = 0; i < nw; i++)
    if (!isfinite(z[i]) || (warm && !isfinite(lam_z[i]))) status = SIP_BAD_INPUT;
  if (warm) {
    for (int i = 0; i < nlam; i++) if (!isfinite(lam[i])) status = SIP_BAD_INPUT;
    for (int i = 0; i < ngt; i++) if (!isfinite(y[i])) status = SIP_BAD_INPUT;
  }
  if (status != SIP_SOLVED) goto done;
  const double *lbz0 = lbz, *ubz0 = ubz;                 /* the caller's, for the final point */
  lbz = lz_r; ubz = uz_r; lbg = lg_r; ubg = ug_r;         /* from here on: the relaxed bounds */
  /* the gap Jacobian's pattern (jmask: nx x nz, nonzero where structurally nonzero; NULL: dense) */
  jcol = calloc(nz + 1, sizeof(int));
  jrow = calloc((size_t)nx * nz, sizeof(int));
  if (jcol && jrow) {
    int e = 0;
    for (int c = 0; c < nz; c++) {
      jcol[c] = e;
      for (int r = 0; r < nx; r++)
        if (!jmask || jmask[r + c * nx] != 0.0) jrow[e++] = r;
    }
    jcol[nz] = e;
  }
  W->jcol = jcol; W->jrow = jrow;
  /* the later fixed states: a row whose gap row touches only fixed variables of the stage before is
   * implied by the dynamics (checked after each step, not a Schur row) */
  int m_all = m;
  fix_idx = calloc(m_all > 0 ? m_all : 1, sizeof(int));
  if (fix_idx && jcol && jrow) {
    int a = 0, bq = m_all;
    for (int i = 0; i < nw; i++) {
      int k = i / nz, c = i % nz;
      if (!(fixed[i] && k >= 1 && c < nx)) continue;
      int implied = 1;
      for (int col = 0; col < nz && implied; col++)
        for (int e = jcol[col]; e < jcol[col + 1]; e++)
          if (jrow[e] == c && !fixed[(k - 1) * nz + col]) { implied = 0; break; }
      if (implied) fix_idx[--bq] = i; else fix_idx[a++] = i;
    }
    m = a;
    W->m_implied = m_all - a;
  }
  W->m = m;
  size_t nd = 0;
  nd += (N + 1) + nw + N * nx + (size_t)N * nx * nz + ngt + (size_t)N * ng * nz + ngN * nx + (size_t)N * nz * nz + nx * nx; /* evals */
  nd += (size_t)N * nz * nz + nx * nx + nw + nlam + (size_t)(N + 1) * nx * nx + (size_t)N * nu * nx + (size_t)N * nu * nu;
  nd += (size_t)(N + 1) * nx + N * nu + nx * nx + 2 * (size_t)(nx * nx + nx * nz);
  nd += nw + nlam + ngt;                                          /* dz dlam ds */
  nd += nw + (size_t)((N + 1) * nx + N * nu + 2 * nx + nu) * (m > 0 ? m : 1) + (size_t)m * m + 2 * (size_t)m + 2;   /* Schur */
  /* iterate vectors */
  nd += 4 * (size_t)nw + 6 * (size_t)ngt + nlam + nw + ngt + (size_t)nlam + ngt + nw + ngt + nw + ngt + nw + ngt + 16 * (size_t)nw + 16 * (size_t)ngt + 4 * (size_t)nlam;
  mem = calloc(nd + 64, sizeof(double));
  W->arg = calloc(sa, sizeof(*W->arg)); W->res = calloc(sr, sizeof(*W->res));
  W->iw = calloc(si > 0 ? si : 1, sizeof(casadi_int)); W->w = calloc(sw > 0 ? sw : 1, sizeof(casadi_real));
  if (!mem || !fix_idx || !jcol || !jrow || !W->arg || !W->res || !W->iw || !W->w) {
    status = SIP_NO_MEMORY;
  }
  if (status != SIP_SOLVED) goto done;
  {
    double *cur = mem;
#define TAKE(ptr, n) do { ptr = cur; cur += (n); } while (0)
    TAKE(W->f, N + 1); TAKE(W->grad, nw); TAKE(W->F, N * nx); TAKE(W->JF, (size_t)N * nx * nz); TAKE(W->g, ngt);
    TAKE(W->Jg, (size_t)N * ng * nz + ngN * nx); TAKE(W->H, (size_t)N * nz * nz + nx * nx);
    TAKE(W->Hm, (size_t)N * nz * nz + nx * nx); TAKE(W->q, nw); TAKE(W->b, nlam); TAKE(W->P, (size_t)(N + 1) * nx * nx);
    TAKE(W->K, (size_t)N * nu * nx); TAKE(W->Lr, (size_t)N * nu * nu); TAKE(W->p, (size_t)(N + 1) * nx); TAKE(W->kff, N * nu);
    TAKE(W->L0, nx * nx); TAKE(W->t1, nx * nx + nx * nz); TAKE(W->t2, nx * nx + nx * nz);
    TAKE(W->dz, nw); TAKE(W->dlam, nlam); TAKE(W->ds, ngt);
    TAKE(W->hp, (size_t)(N + 1) * nx * (m > 0 ? m : 1)); TAKE(W->hk, (size_t)N * nu * (m > 0 ? m : 1)); TAKE(W->hx, (size_t)(2 * nx + nu) * (m > 0 ? m : 1)); TAKE(W->qh, nw); TAKE(W->M, (size_t)m * m); TAKE(W->nuv, 2 * (size_t)m + 2);
    W->fix_idx = fix_idx;

    double *s, *vlz, *vuz, *vls, *vus, *gz, *dvlz, *dvuz, *dvls, *dvus, *zt, *st, *Ft, *gt, *dy;
    double *gradphi_z, *gradphi_s, *sig_s, *rtmp, *dz_save, *b_save, *dl_save, *csoc, *ds_soc;
    TAKE(s, ngt); TAKE(vlz, nw); TAKE(vuz, nw); TAKE(vls, ngt); TAKE(vus, ngt); TAKE(gz, nw);
    TAKE(dvlz, nw); TAKE(dvuz, nw); TAKE(dvls, ngt); TAKE(dvus, ngt); TAKE(zt, nw); TAKE(st, ngt);
    TAKE(Ft, nlam); TAKE(gt, ngt); TAKE(dy, ngt); TAKE(gradphi_z, nw); TAKE(gradphi_s, ngt);
    TAKE(sig_s, ngt); TAKE(rtmp, 2 * (size_t)ngt); TAKE(dz_save, nw); TAKE(b_save, nlam); TAKE(dl_save, nlam);
    TAKE(csoc, ngt); TAKE(ds_soc, ngt);
#undef TAKE
    /* the starting point: fixed at their value, the rest pushed into their bounds (Ipopt's rule) */
    for (int i = 0; i < nw; i++) {
      if (fixed[i]) { z[i] = lbz[i]; continue; }
      double lo = lbz[i], hi = ubz[i];
      if (hlz[i] && huz[i]) {
        double pl = fmin(push * fmax(1.0, fabs(lo)), push * (hi - lo)), pu = fmin(push * fmax(1.0, fabs(hi)), push * (hi - lo));
        if (z[i] < lo + pl) z[i] = lo + pl;
        if (z[i] > hi - pu) z[i] = hi - pu;
      } else if (hlz[i]) { double pl = push * fmax(1.0, fabs(lo)); if (z[i] < lo + pl) z[i] = lo + pl; }
      else if (huz[i]) { double pu = push * fmax(1.0, fabs(hi)); if (z[i] > hi - pu) z[i] = hi - pu; }
    }
    if (sip_eval(W, z)) { status = SIP_EVAL_ERROR; goto done; }
    for (int i = 0; i < ngt; i++) {
      double v = W->g[i], lo = lbg[i], hi = ubg[i];
      if (hls[i] && hus[i]) {
        double pl = fmin(push * fmax(1.0, fabs(lo)), push * (hi - lo)), pu = fmin(push * fmax(1.0, fabs(hi)), push * (hi - lo));
        if (v < lo + pl) v = lo + pl;
        if (v > hi - pu) v = hi - pu;
      } else if (hls[i]) { double pl = push * fmax(1.0, fabs(lo)); if (v < lo + pl) v = lo + pl; }
      else if (hus[i]) { double pu = push * fmax(1.0, fabs(hi)); if (v > hi - pu) v = hi - pu; }
      s[i] = v;
    }
    /* multipliers */
    for (int i = 0; i < nw; i++) {
      double lz = warm ? lam_z[i] : 0.0;
      vlz[i] = hlz[i] ? (warm ? fmax(-lz, mult_push) : 1.0) : 0.0;
      vuz[i] = huz[i] ? (warm ? fmax(lz, mult_push) : 1.0) : 0.0;
    }
    for (int i = 0; i < ngt; i++) {
      double yi = warm ? y[i] : 0.0;
      if (!warm) y[i] = 0.0;
      vls[i] = hls[i] ? (warm ? fmax(-yi, mult_push) : 1.0) : 0.0;
      vus[i] = hus[i] ? (warm ? fmax(yi, mult_push) : 1.0) : 0.0;
    }
    if (!warm) memset(lam, 0, sizeof(double) * nlam);
    for (int i = 0; i < ngt; i++)                   /* y from the slacks' stationarity */
      if (hls[i] || hus[i]) y[i] = vus[i] - vls[i];

    double theta0 = theta_of(W, z, W->F, W->g, s);
    double theta_max = 1e4 * fmax(1.0, theta0), theta_min = 1e-4 * fmax(1.0, theta0);
    int nfilt = 0;
    double filt[2 * SIP_FILTER];
    double delta_last = 0.0, inf_pr = 0, inf_du = 0, compl = 0;
    int iter = 0, n_reg = 0, n_soc = 0, acc_count = 0;
    double tau = fmax(0.99, 1.0 - mu);
    for (iter = 0; ; iter++) {
      /* residuals and the convergence test (Ipopt's scaled test, s_max = 100) */
      for (int i = 0; i < nw; i++) gz[i] = W->grad[i];
      for (int k = 0; k < N; k++) {
        mtv(nx, nz, W->JF + (size_t)k * nx * nz, nx, lam + k * nx, gz + k * nz, 1.0);
        for (int i = 0; i < nx; i++) gz[(k + 1) * nz + i] -= lam[k * nx + i];
      }
      for (int k = 0; k < N; k++) mtv(ng, nz, W->Jg + (size_t)k * ng * nz, ng, y + k * ng, gz + k * nz, 1.0);
      mtv(ngN, nx, W->Jg + (size_t)N * ng * nz, ngN, y + N * ng, gz + N * nz, 1.0);
      double sum_mult = 0.0, nmult = 0.0, sum_v = 0.0, nv = 0.0;
      int bad_num = 0;
      inf_du = 0.0;
      for (int i = 0; i < nw; i++) {
        if (fixed[i]) continue;
        double r = gz[i] - vlz[i] + vuz[i];
        if (!isfinite(r)) bad_num = 1;
        if (fabs(r) > inf_du) inf_du = fabs(r);
        sum_v += vlz[i] + vuz[i]; nv += hlz[i] + huz[i];
      }
      for (int i = 0; i < ngt; i++) {
        double r = -y[i] - vls[i] + vus[i];
        if (!isfinite(r)) bad_num = 1;
        if ((hls[i] || hus[i]) && fabs(r) > inf_du) inf_du = fabs(r);
        sum_v += vls[i] + vus[i]; nv += hls[i] + hus[i];
        sum_mult += fabs(y[i]); nmult += 1;
      }
      for (int i = 0; i < nlam; i++) { sum_mult += fabs(lam[i]); nmult += 1; }
      inf_pr = 0.0;
      for (int k = 0; k < N; k++)
        for (int i = 0; i < nx; i++) { double r = fabs(W->F[k * nx + i] - z[(k + 1) * nz + i]); if (r > inf_pr) inf_pr = r; }
      for (int i = 0; i < ngt; i++) { double r = fabs(W->g[i] - s[i]); if (r > inf_pr) inf_pr = r; }
      double compl0 = 0.0, complmu = 0.0;
      for (int i = 0; i < nw; i++) {
        if (hlz[i]) { double c = (z[i] - lbz[i]) * vlz[i]; compl0 = fmax(compl0, fabs(c)); complmu = fmax(complmu, fabs(c - mu)); }
        if (huz[i]) { double c = (ubz[i] - z[i]) * vuz[i]; compl0 = fmax(compl0, fabs(c)); complmu = fmax(complmu, fabs(c - mu)); }
      }
      for (int i = 0; i < ngt; i++) {
        if (hls[i]) { double c = (s[i] - lbg[i]) * vls[i]; compl0 = fmax(compl0, fabs(c)); complmu = fmax(complmu, fabs(c - mu)); }
        if (hus[i]) { double c = (ubg[i] - s[i]) * vus[i]; compl0 = fmax(compl0, fabs(c)); complmu = fmax(complmu, fabs(c - mu)); }
      }
      compl = compl0;
      double smax = 100.0;
      double sd = fmax(smax, (sum_mult + sum_v) / fmax(1.0, nmult + nv)) / smax;
      double sc = fmax(smax, sum_v / fmax(1.0, nv)) / smax;
      double E0 = fmax(inf_du / sd, fmax(inf_pr, compl0 / sc));
      if (!isfinite(inf_du) || !isfinite(inf_pr) || !isfinite(compl0) || !isfinite(E0) || bad_num) {
        status = SIP_EVAL_ERROR;                         /* a NaN must not pass for convergence */
        break;
      }
      if (E0 <= tol && inf_du <= 1.0 && inf_pr <= 1e-4 && compl0 <= 1e-4) { status = SIP_SOLVED; break; }
      if (acc_tol > 0 && E0 <= acc_tol && inf_pr <= 1e-2 && compl0 <= 1e-2) {
        if (++acc_count >= acc_iter && acc_iter > 0) { status = SIP_ACCEPTABLE; break; }
      } else acc_count = 0;
      if (iter >= maxit) { status = SIP_MAXITER; break; }
      /* the barrier parameter (monotone): decrease while the barrier problem is solved well enough */
      for (;;) {
        double Emu = fmax(inf_du / sd, fmax(inf_pr, complmu / sc));
        if (Emu > 10.0 * mu || mu <= mu_min) break;
        double mnew = fmax(mu_min, fmin(kappa_mu * mu, pow(mu, theta_mu)));
        if (mnew >= mu) break;
        mu = mnew;
        tau = fmax(0.99, 1.0 - mu);
        nfilt = 0;
        complmu = 0.0;
        for (int i = 0; i < nw; i++) {
          if (hlz[i]) complmu = fmax(complmu, fabs((z[i] - lbz[i]) * vlz[i] - mu));
          if (huz[i]) complmu = fmax(complmu, fabs((ubz[i] - z[i]) * vuz[i] - mu));
        }
        for (int i = 0; i < ngt; i++) {
          if (hls[i]) complmu = fmax(complmu, fabs((s[i] - lbg[i]) * vls[i] - mu));
          if (hus[i]) complmu = fmax(complmu, fabs((ubg[i] - s[i]) * vus[i] - mu));
        }
      }
      /* the Hessian at (z, lam, y) */
      if (sip_hess(W, z, lam, y)) { status = SIP_EVAL_ERROR; break; }
      /* barrier gradients and Sigmas */
      for (int i = 0; i < nw; i++) {
        gradphi_z[i] = W->grad[i];
        if (hlz[i]) gradphi_z[i] -= mu / (z[i] - lbz[i]);
        if (huz[i]) gradphi_z[i] += mu / (ubz[i] - z[i]);
      }
      for (int i = 0; i < ngt; i++) {
        gradphi_s[i] = 0.0;
        if (hls[i]) gradphi_s[i] -= mu / (s[i] - lbg[i]);
        if (hus[i]) gradphi_s[i] += mu / (ubg[i] - s[i]);
        sig_s[i] = (hls[i] ? vls[i] / (s[i] - lbg[i]) : 0.0) + (hus[i] ? vus[i] / (ubg[i] - s[i]) : 0.0);
      }
      /* q = grad phi_z + Jg' (Sigma_s (g - s) + grad phi_s); b = F - x_next */
      sip_rhs(W, gradphi_z, gradphi_s, sig_s, W->g, s, rtmp);
      for (int k = 0; k < N; k++)
        for (int i = 0; i < nx; i++) W->b[k * nx + i] = W->F[k * nx + i] - z[(k + 1) * nz + i];
      /* factorise, with inertia correction */
      double tf0 = sip_now();
      double delta = 0.0;
      int ok = 0;
      for (int attempt = 0; attempt < 60; attempt++) {
        for (int k = 0; k <= N; k++) {
          int n_ = k < N ? nz : nx, g_ = k < N ? ng : ngN;
          double *Hm = W->Hm + (size_t)k * nz * nz;
          const double *Hk = W->H + (size_t)k * nz * nz, *J = W->Jg + (size_t)k * ng * nz;
          memcpy(Hm, Hk, sizeof(double) * n_ * n_);
          for (int r = 0; r < g_; r++) {                  /* + Jg' Sigma_s Jg, over the row's nonzeros */
            double sig = sig_s[k * ng + r], jv[SIP_MAX_NZ];
            int jc[SIP_MAX_NZ], nnz = 0;
            if (sig == 0.0) continue;
            for (int j = 0; j < n_; j++)
              if (J[r + j * g_] != 0.0) { jc[nnz] = j; jv[nnz++] = J[r + j * g_]; }
            for (int a = 0; a < nnz; a++) {
              double va = sig * jv[a];
              double *col = Hm + jc[a] * n_;
              for (int b = 0; b < nnz; b++) col[jc[b]] += va * jv[b];
            }
          }
          for (int i = 0; i < n_; i++) {
            int gi = k * nz + i;
            double d = 0.0;
            if (fixed[gi]) d = (k >= 1 && i < nx) ? rho : 0.0;   /* held by the Schur rows: a convexifying penalty that does not change the step */
            else {
              if (hlz[gi]) d += vlz[gi] / (z[gi] - lbz[gi]);
              if (huz[gi]) d += vuz[gi] / (ubz[gi] - z[gi]);
              d += delta;
            }
            Hm[i + i * n_] += d;
          }
        }
        if (sip_factor(W, fixed) == 0) { ok = 1; W->schur_ready = 0; break; }
        if (delta == 0.0) delta = delta_last == 0.0 ? 1e-4 : fmax(1e-20, delta_last / 3.0);
        else delta *= (delta_last == 0.0 ? 100.0 : 8.0);
        n_reg++;
        if (delta > 1e40) break;
      }
      t_factor += sip_now() - tf0;
      if (!ok) { status = SIP_REG_FAIL; break; }
      delta_last = delta > 0.0 ? delta : delta_last;
      stats[S_REG] = delta;
      double fixworst = 0.0;
      double ts0 = sip_now(), sch0 = W->t_schur;
      sip_step(W, fixed, &fixworst);
      W->t_solve += sip_now() - ts0 - (W->t_schur - sch0);
      {
        double scale = 0.0;
        for (int i = 0; i < nw; i++) scale = fmax(scale, fabs(W->dz[i]));
        if (!(fixworst <= 1e-7 * fmax(1.0, fmax(inf_pr, scale)))) {   /* NaN fails too */
          stats[S_WORST] = fixworst;
          status = isfinite(fixworst) ? SIP_FIXED_INFEASIBLE : SIP_EVAL_ERROR;
          break;
        }
      }
      /* ds = Jg dz + (g - s); the new y; the bound multipliers' steps */
      sip_slack_step(W, W->dz, W->g, s, W->ds);
      for (int i = 0; i < ngt; i++) dy[i] = sig_s[i] * W->ds[i] + gradphi_s[i] - y[i];
      for (int i = 0; i < nlam; i++) W->dlam[i] -= lam[i];
      for (int i = 0; i < nw; i++) {
        dvlz[i] = hlz[i] ? mu / (z[i] - lbz[i]) - vlz[i] - vlz[i] / (z[i] - lbz[i]) * W->dz[i] : 0.0;
        dvuz[i] = huz[i] ? mu / (ubz[i] - z[i]) - vuz[i] + vuz[i] / (ubz[i] - z[i]) * W->dz[i] : 0.0;
      }
      for (int i = 0; i < ngt; i++) {
        dvls[i] = hls[i] ? mu / (s[i] - lbg[i]) - vls[i] - vls[i] / (s[i] - lbg[i]) * W->ds[i] : 0.0;
        dvus[i] = hus[i] ? mu / (ubg[i] - s[i]) - vus[i] + vus[i] / (ubg[i] - s[i]) * W->ds[i] : 0.0;
      }
      double amax = fmin(frac_to_boundary(nw, z, W->dz, lbz, ubz, hlz, huz, tau),
                         frac_to_boundary(ngt, s, W->ds, lbg, ubg, hls, hus, tau));
      double adual = fmin(fmin(frac_mult(nw, vlz, dvlz, hlz, tau), frac_mult(nw, vuz, dvuz, huz, tau)),
                          fmin(frac_mult(ngt, vls, dvls, hls, tau), frac_mult(ngt, vus, dvus, hus, tau)));
      /* the filter line search */
      double tl0 = sip_now();
      double fobj = 0.0;
      for (int k = 0; k <= N; k++) fobj += W->f[k];
      double phi0 = fobj + barrier(nw, z, lbz, ubz, hlz, huz, mu) + barrier(ngt, s, lbg, ubg, hls, hus, mu);
      double th0 = theta_of(W, z, W->F, W->g, s);
      double dphi = 0.0;
      for (int i = 0; i < nw; i++) if (!fixed[i]) dphi += gradphi_z[i] * W->dz[i];
      for (int i = 0; i < ngt; i++) dphi += gradphi_s[i] * W->ds[i];
      double alpha = amax, alpha_min = 1e-5;
      if (dphi < 0) {
        alpha_min = fmin(1e-5, 1e-8 * th0 / (-dphi));
        if (th0 <= theta_min) alpha_min = fmin(alpha_min, pow(th0, 1.1) / pow(-dphi, 2.3));
      }
      alpha_min = fmax(0.05 * alpha_min, 1e-16);
      /* a tiny step (Ipopt's tiny_step_tol): the iterate cannot move by more than rounding; take it */
      int tiny = 0;
      {
        double rel = 0.0;
        for (int i = 0; i < nw; i++) rel = fmax(rel, fabs(W->dz[i]) / (1.0 + fabs(z[i])));
        for (int i = 0; i < ngt; i++) rel = fmax(rel, fabs(W->ds[i]) / (1.0 + fabs(s[i])));
        tiny = rel < 10.0 * DBL_EPSILON && th0 <= 1e-4;
      }
      int accepted = 0, ftype = 0, tried_soc = 0;
      if (tiny) {                                          /* accept the full step as it is */
        for (int i = 0; i < nw; i++) zt[i] = fixed[i] ? z[i] : z[i] + alpha * W->dz[i];
        for (int i = 0; i < ngt; i++) st[i] = s[i] + alpha * W->ds[i];
        accepted = 1; ftype = 1;
      }
      while (!accepted && alpha >= alpha_min) {
        double phit, tht;
        int sw = dphi < 0 && th0 <= theta_min && alpha * pow(-dphi, 2.3) > pow(th0, 1.1);
        for (int i = 0; i < nw; i++) zt[i] = fixed[i] ? z[i] : z[i] + alpha * W->dz[i];
        for (int i = 0; i < ngt; i++) st[i] = s[i] + alpha * W->ds[i];
        int verdict = sip_trial(W, zt, st, lbz, ubz, lbg, ubg, hlz, huz, hls, hus, mu, Ft, gt, filt, nfilt,
                                theta_max, th0, phi0, alpha * dphi, sw, &phit, &tht);
        if (verdict) { accepted = 1; ftype = sw; break; }
        /* one second-order correction when the full step raised the infeasibility */
        if (!tried_soc && alpha == amax && isfinite(tht) && tht >= th0) {
          tried_soc = 1;
          memcpy(dz_save, W->dz, sizeof(double) * nw);
          memcpy(b_save, W->b, sizeof(double) * nlam);
          memcpy(dl_save, W->dlam, sizeof(double) * nlam);
          /* the corrected residuals: alpha c(z) + c(z_t) */
          for (int k = 0; k < N; k++)
            for (int i = 0; i < nx; i++) W->b[k * nx + i] = alpha * b_save[k * nx + i] + (Ft[k * nx + i] - zt[(k + 1) * nz + i]);
          for (int i = 0; i < ngt; i++) csoc[i] = alpha * (W->g[i] - s[i]) + (gt[i] - st[i]);
          /* the system's q with the corrected path residuals: s = 0 and g = csoc in sip_rhs's terms */
          for (int i = 0; i < ngt; i++) rtmp[i] = 0.0;
          sip_rhs(W, gradphi_z, gradphi_s, sig_s, csoc, rtmp, rtmp + ngt);
          double fw = 0.0;
          sip_step(W, fixed, &fw);
          for (int i = 0; i < ngt; i++) rtmp[i] = 0.0;
          sip_slack_step(W, W->dz, csoc, rtmp, ds_soc);
          double asoc = fmin(frac_to_boundary(nw, z, W->dz, lbz, ubz, hlz, huz, tau),
                             frac_to_boundary(ngt, s, ds_soc, lbg, ubg, hls, hus, tau));
          for (int i = 0; i < nw; i++) zt[i] = fixed[i] ? z[i] : z[i] + asoc * W->dz[i];
          for (int i = 0; i < ngt; i++) st[i] = s[i] + asoc * ds_soc[i];
          double phis, ths;
          int v2 = sip_trial(W, zt, st, lbz, ubz, lbg, ubg, hlz, huz, hls, hus, mu, Ft, gt, filt, nfilt,
                             theta_max, th0, phi0, alpha * dphi, sw, &phis, &ths);
          /* back to the first step's directions (the multipliers follow them, with alpha) */
          memcpy(W->dz, dz_save, sizeof(double) * nw);
          memcpy(W->b, b_save, sizeof(double) * nlam);
          memcpy(W->dlam, dl_save, sizeof(double) * nlam);
          if (v2) { accepted = 1; ftype = sw; n_soc++; break; }
        }
        alpha *= 0.5;
      }
      t_ls += sip_now() - tl0;
      if (!accepted) { status = SIP_LS_FAIL; stats[S_LS_FAIL] = alpha; break; }
      if (!ftype) {                                        /* augment the filter */
        double a = (1 - 1e-5) * th0, bb = phi0 - 1e-8 * th0;
        int j2 = 0;
        for (int j = 0; j < nfilt; j++)                    /* drop the entries the new one dominates */
          if (!(filt[2 * j] >= a && filt[2 * j + 1] >= bb)) { filt[2 * j2] = filt[2 * j]; filt[2 * j2 + 1] = filt[2 * j + 1]; j2++; }
        nfilt = j2;
        if (nfilt < SIP_FILTER) { filt[2 * nfilt] = a; filt[2 * nfilt + 1] = bb; nfilt++; }
      }
      /* the update: the accepted primal point (z_t, s_t), the multipliers along their steps */
      double ap = alpha;
      memcpy(z, zt, sizeof(double) * nw);
      memcpy(s, st, sizeof(double) * ngt);
      for (int i = 0; i < nlam; i++) lam[i] += ap * W->dlam[i];
      for (int i = 0; i < ngt; i++) y[i] += ap * dy[i];
      for (int i = 0; i < nw; i++) {
        if (hlz[i]) {
          vlz[i] += adual * dvlz[i];
          double d = z[i] - lbz[i], lo = mu / (1e10 * d), hi = 1e10 * mu / d;
          vlz[i] = fmin(fmax(vlz[i], lo), hi);
        }
        if (huz[i]) {
          vuz[i] += adual * dvuz[i];
          double d = ubz[i] - z[i], lo = mu / (1e10 * d), hi = 1e10 * mu / d;
          vuz[i] = fmin(fmax(vuz[i], lo), hi);
        }
      }
      for (int i = 0; i < ngt; i++) {
        if (hls[i]) {
          vls[i] += adual * dvls[i];
          double d = s[i] - lbg[i], lo = mu / (1e10 * d), hi = 1e10 * mu / d;
          vls[i] = fmin(fmax(vls[i], lo), hi);
        }
        if (hus[i]) {
          vus[i] += adual * dvus[i];
          double d = ubg[i] - s[i], lo = mu / (1e10 * d), hi = 1e10 * mu / d;
          vus[i] = fmin(fmax(vus[i], lo), hi);
        }
      }
      if (sip_eval(W, z)) { status = SIP_EVAL_ERROR; break; }
    }
    /* outputs: objective, g rows (fatrop's layout: x_k+1 - F_k, then path), lam_z */
    written = 1;
    for (int i = 0; i < nw; i++)                          /* the final point inside the caller's bounds */
      if (!fixed[i]) z[i] = fmin(fmax(z[i], lbz0[i]), ubz0[i]);
    double fobj = 0.0;
    for (int k = 0; k <= N; k++) fobj += W->f[k];
    stats[S_OBJ] = fobj;
    for (int k = 0; k < N; k++) {
      double *go = g_out + (size_t)k * (nx + ng);
      for (int i = 0; i < nx; i++) go[i] = z[(k + 1) * nz + i] - W->F[k * nx + i];
      for (int i = 0; i < ng; i++) go[nx + i] = W->g[k * ng + i];
    }
    for (int i = 0; i < ngN; i++) g_out[(size_t)N * (nx + ng) + i] = W->g[N * ng + i];
    for (int i = 0; i < nw; i++) lam_z[i] = fixed[i] ? -gz[i] : vuz[i] - vlz[i];
    stats[S_ITER] = iter;
    stats[S_INF_PR] = inf_pr; stats[S_INF_DU] = inf_du; stats[S_COMPL] = compl; stats[S_MU] = mu;
    stats[S_N_REG] = n_reg; stats[S_N_SOC] = n_soc;
  }
done:
  if (!written) {                                         /* nothing computed: no numbers that look like a result */
    long long nr = (long long)N * (nx + ng) + ngN;
    for (long long i = 0; i < nr; i++) g_out[i] = NAN;
  }
  stats[S_STATUS] = status;
  stats[S_T_EVAL] = W->t_eval;
  stats[S_T_FACTOR] = t_factor; stats[S_T_SCHUR] = W->t_schur; stats[S_T_SOLVE] = W->t_solve; stats[S_T_LS] = t_ls;
  stats[S_T_TOTAL] = sip_now() - t_start;
  free(mem); free(fix_idx); free(W->arg); free(W->res); free(W->iw); free(W->w);
  free(fixed); free(hlz); free(huz); free(hls); free(hus); free(bnd);
  free(jcol); free(jrow);
  return status;
}

/* ---- many starts in one call, on threads ------------------------------------------------------ */
#include <pthread.h>

typedef struct {
  const int *dims;
  const double *jmask, *pk, *pg, *lbz, *ubz, *lbg, *ubg, *opts;
  double *z, *lam, *y, *lam_z, *g_out, *stats;
  int nstart, next;
  size_t nw, nlam, ngt, nr;
} sip_batch;

static void *sip_batch_worker(void *arg) {
  sip_batch *B = (sip_batch *)arg;
  for (;;) {
    int i = __atomic_fetch_add(&B->next, 1, __ATOMIC_SEQ_CST);
    if (i >= B->nstart) break;
    sip_solve(B->dims, B->jmask, B->pk, B->pg, B->lbz, B->ubz, B->lbg, B->ubg, B->z + i * B->nw, B->lam + i * B->nlam,
              B->y + i * B->ngt, B->lam_z + i * B->nw, B->g_out + i * B->nr, B->opts, B->stats + (size_t)i * SIP_N_STATS);
  }
  return NULL;
}

/* sip_solve for nstart starting points (z, lam, y, lam_z: nstart blocks each; g_out: nstart blocks of
 * N (nx + ng) + ng; stats: nstart blocks of SIP_N_STATS) on nthreads threads (each start's result is
 * the one sip_solve gives alone: every call has its own workspace).  Returns the number of threads
 * that ran (a thread that cannot be started leaves its share to the others). */
int sip_solve_batch(const int *dims, const double *jmask, const double *pk, const double *pg, const double *lbz,
                    const double *ubz, const double *lbg, const double *ubg, int nstart, int nthreads, double *z,
                    double *lam, double *y, double *lam_z, double *g_out, const double *opts, double *stats) {
  int N = dims[0], nx = dims[1], nu = dims[2], ng = dims[3], ngN = dims[4];
  sip_batch B;
  B.dims = dims; B.jmask = jmask; B.pk = pk; B.pg = pg; B.lbz = lbz; B.ubz = ubz; B.lbg = lbg; B.ubg = ubg;
  B.opts = opts; B.z = z; B.lam = lam; B.y = y; B.lam_z = lam_z; B.g_out = g_out; B.stats = stats;
  B.nstart = nstart; B.next = 0;
  B.nw = (size_t)N * (nx + nu) + nx; B.nlam = (size_t)N * nx; B.ngt = (size_t)N * ng + ngN;
  B.nr = (size_t)N * (nx + ng) + ngN;
  if (nthreads < 1) nthreads = 1;
  if (nthreads > nstart) nthreads = nstart > 0 ? nstart : 1;
  if (nthreads > 64) nthreads = 64;
  pthread_t th[64];
  int started = 0;
  for (int t = 1; t < nthreads; t++)
    if (pthread_create(&th[started], NULL, sip_batch_worker, &B) == 0) started++;
  sip_batch_worker(&B);                                    /* this thread works too */
  for (int t = 0; t < started; t++) pthread_join(th[t], NULL);
  return started + 1;
}
