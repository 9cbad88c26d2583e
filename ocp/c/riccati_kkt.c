/* riccati_kkt.c: the linear algebra of the riccati interior-point method (ocp/c/riccati_ip.c): the
 * stage functions' calls, the Riccati recursion that factorises a stage-wise KKT system, its solves,
 * and the Schur complement of the fixed later states (ocp/riccati.py, docs/solvers.md "riccati").
 *
 *   min  sum_k f_k(z_k) + f_N(x_N),      z_k = (x_k, u_k), k = 0 .. N-1
 *   s.t. x_k+1 = F_k(z_k)                (the gap rows; multiplier lam_k+1)
 *        lbg <= g_k(z_k) <= ubg,  lbg <= g_N(x_N) <= ubg      (path rows, with slacks s)
 *        lbz <= z <= ubz                 (bounds; lbz == ubz: a fixed variable)
 *
 * Not compiled alone: ocp/riccati.py appends this file and riccati_ip.c (in that order) to the C
 * that CasADi generates for the stage functions sip_stage_eval, sip_stage_fg, sip_stage_hess,
 * sip_term_eval, sip_term_fg and sip_term_hess (one translation unit, one shared library in the
 * disk cache of ocp/cache.py).
 *
 * Per iteration: one Riccati factorisation (cost N (nx + nu)^3, not the sparse LDL^T of the whole
 * KKT system); fixed variables of x_0 and of the controls are held inside the recursion; fixed
 * variables of a later state (the terminal posture) are equality rows solved by a Schur complement
 * (its columns in one batched backward and forward pass, once per factorisation).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <limits.h>
#include <float.h>

#ifndef SIP_FILTER
#define SIP_FILTER 64             /* the filter's first capacity (it grows; tests build with 1) */
#endif
#define SIP_MAX_NZ 256            /* the largest stage (nx + nu) the core takes */
#define SIP_N_OPTS 13
enum { O_TOL, O_MAXIT, O_MU_INIT, O_PUSH, O_WARM, O_MULT_PUSH, O_RHO, O_ACC_TOL, O_ACC_ITER, O_MU_MIN, O_KAPPA_MU,
       O_THETA_MU, O_RELAX };
#define SIP_N_STATS 23
enum { S_ITER, S_STATUS, S_OBJ, S_INF_PR, S_INF_DU, S_COMPL, S_MU, S_REG, S_T_EVAL, S_T_TOTAL, S_N_REG, S_N_SOC,
       S_WORST, S_LS_FAIL, S_T_FACTOR, S_T_SCHUR, S_T_SOLVE, S_T_LS, S_N_EVAL, S_N_FG, S_N_HESS, S_N_RESTART,
       S_N_RESTO };
/* status */
enum { SIP_SOLVED = 0, SIP_MAXITER = 1, SIP_LS_FAIL = 2, SIP_FIXED_INFEASIBLE = 3, SIP_EVAL_ERROR = 4,
       SIP_BAD_INPUT = 5, SIP_NO_MEMORY = 6, SIP_REG_FAIL = 7, SIP_ACCEPTABLE = 8, SIP_DIVERGING = 9,
       SIP_NUMERICAL = 10, SIP_RESTO_FAIL = 11 };
/* a variable of magnitude above this: the iterates diverge (Ipopt's diverging_iterates_tol) */
#define SIP_DIVERGING_TOL 1e20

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
  double *hp, *hk, *M, *nuv, *Dz;
  int *jcol, *jrow, *perm;
  /* CasADi's work */
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  double t_eval, t_schur, t_solve;
  int n_eval, n_fg, n_hess;          /* calls of each over all stages (Ipopt's n_call_nlp_f ... ) */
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
  W->n_eval++;
  return (sip_finite(W->f, N + 1) && sip_finite(W->grad, W->nw) && sip_finite(W->F, N * nx) &&
          sip_finite(W->g, W->ngt) && sip_finite(W->JF, N * nx * nz) && sip_finite(W->Jg, N * ng * nz + W->ngN * nx)) ? 0 : -1;
}

/* objective, gap F and path g only (a trial point): into fobj, Ft (N nx), gt (ngt) */
static int sip_eval_fg(sip_ws *W, const double *z, double *fobj, double *Ft, double *gt) {
  double t0 = sip_now();
  int nz = W->nz, nx = W->nx, ng = W->ng, N = W->N;
  double fk = 0.0, tot = 0.0;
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
  W->n_fg++;
  return (isfinite(tot) && sip_finite(Ft, N * nx) && sip_finite(gt, W->ngt)) ? 0 : -1;
}

/* the Hessian of the Lagrangian, stage blocks, at z with multipliers lam (gap) and y (path), the
 * objective's weighted by sigma (1; 0 in the restoration phase, whose objective is not f) */
static int sip_hess(sip_ws *W, const double *z, const double *lam, const double *y, double sigma) {
  double t0 = sip_now();
  int nz = W->nz, nx = W->nx, ng = W->ng, N = W->N;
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
  W->n_hess++;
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

/* The unit solves of the fixed later-state rows: column j = the step (dz, and the gap rows'
 * multipliers) for a unit gradient on fixed variable j (b = 0, q = e_j), all m columns in one backward
 * pass (up to the last fixed stage; beyond it the gradient is zero; its p vectors stay in W->hp) and
 * one forward pass, dz kept whole in W->Dz (nw x m): a step with the fixed rows held is then the plain
 * step plus their combination, no further solve (the solves are linear in q); its multipliers follow
 * from it (sip_step).  Mout[i + j m] = Dz^j[idx_i]. */
static void sip_schur_columns(sip_ws *W, const unsigned char *fixed, double *Mout) {
  int N = W->N, nx = W->nx, nu = W->nu, nz = W->nz, m = W->m, nw = W->nw;
  int klast = W->fix_idx[m - 1] / nz;
  double *Pm = W->hp, *Kf = W->hk;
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
  double *Dz = W->Dz;
  for (int j = 0; j < m; j++) {
    double *dx = Dz + (size_t)j * nw;
    for (int i = 0; i < nx; i++) dx[i] = fixed[i] ? 0.0 : -Pm[i + (size_t)j * nx];
    chol_solve(nx, W->L0, nx, dx, nx, 1);
    for (int i = 0; i < nx; i++) if (fixed[i]) dx[i] = 0.0;
  }
  for (int k = 0; k < N; k++) {
    const double *JF = W->JF + (size_t)k * nx * nz, *Kk = W->K + (size_t)k * nu * nx;
    for (int j = 0; j < m; j++) {
      double *dx = Dz + (size_t)j * nw + (size_t)k * nz, *u = dx + nx, *dxn = dx + nz;
      for (int i = 0; i < nu; i++) u[i] = k < klast ? Kf[(size_t)k * nu * m + i + (size_t)j * nu] : 0.0;
      mv(nu, nx, Kk, nu, dx, u, 1.0);                      /* du = K dx + kff */
      for (int i = 0; i < nx; i++) dxn[i] = 0.0;
      sp_mv(W, JF, 0, nx, dx, dxn);
      sp_mv(W, JF, nx, nu, u, dxn);
    }
  }
  for (int j = 0; j < m; j++)
    for (int i = 0; i < m; i++) Mout[i + j * m] = Dz[(size_t)j * nw + W->fix_idx[i]];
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

/* the fixed rows' multipliers nu for the step's fixed-row residual W->dz[idx]: -M nu = dz_fixed
 * through the pivoted Cholesky factor of -M (its first schur_rank rows; dropped rows: nu = 0); the
 * step then gains their combination of the unit solves, dz += Dz nu; nu summed in W->nuv[m ..] */
static void sip_schur_apply(sip_ws *W, const int *perm) {
  int m = W->m, r = W->schur_rank, nw = W->nw;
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
  for (int i = 0; i < r; i++) {
    double v = rhs[i];
    const double *dzj = W->Dz + (size_t)perm[i] * nw;
    if (v == 0.0) continue;
    W->nuv[m + perm[i]] += v;
    for (int e = 0; e < nw; e++) W->dz[e] += v * dzj[e];
  }
}

/* the step of the system (W->q, W->b): dz, dlam (the gap rows' new multipliers) with the later
 * fixed variables held.  Their multipliers nu solve the Schur system -M nu = dz0_fixed (M: the
 * fixed rows of the unit-gradient solves, once per factorisation); the step is then one more
 * solve with the gradient q + E' nu.  *worst: the largest fixed row left after it (0 when met) */
static int sip_step(sip_ws *W, const unsigned char *fixed, double *worst) {
  int nw = W->nw, m = W->m;
  *worst = 0.0;
  sip_backsolve(W, fixed, W->q, W->b, W->dz, m == 0 ? W->dlam : NULL);
  if (m == 0) {
    for (int i = 0; i < W->m_implied; i++) {
      double v = fabs(W->dz[W->fix_idx[i]]);
      W->dz[W->fix_idx[i]] = 0.0;
      if (v > *worst) *worst = v;
    }
    return 0;
  }
  int *perm = W->perm;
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
  for (int j = 0; j < m; j++) W->nuv[m + j] = 0.0;
  sip_schur_apply(W, perm);
  /* refinement: the fixed rows' residual through the same Schur factor and unit solves, twice at
   * most (an ill-conditioned M, e.g. bounds a hair apart) */
  for (int pass = 0; pass < 2; pass++) {
    double res = 0.0, scale = 0.0;
    for (int i = 0; i < m; i++) res = fmax(res, fabs(W->dz[W->fix_idx[i]]));
    for (int i = 0; i < nw; i++) scale = fmax(scale, fabs(W->dz[i]));
    if (!(res > 1e-12 * fmax(1.0, scale))) break;
    sip_schur_apply(W, perm);
  }
  {                                                      /* lam_k+1 = P dx_k+1 + p(q) + sum_j nu_j p^j */
    int N = W->N, nx = W->nx, nz = W->nz, klast = W->fix_idx[m - 1] / nz;
    for (int k = 0; k < N; k++) {
      double *l = W->dlam + (size_t)k * nx;
      const double *pn = W->p + (size_t)(k + 1) * nx;
      for (int i = 0; i < nx; i++) l[i] = pn[i];
      if (k + 1 <= klast)
        for (int j = 0; j < m; j++) {
          double v = W->nuv[m + j];
          const double *pj = W->hp + (size_t)(k + 1) * nx * m + (size_t)j * nx;
          if (v != 0.0) for (int i = 0; i < nx; i++) l[i] += v * pj[i];
        }
      mv(nx, nx, W->P + (size_t)(k + 1) * nx * nx, nx, W->dz + (size_t)(k + 1) * nz, l, 1.0);
    }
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
