/* riccati_ip.c: a primal-dual interior-point method for stage-wise NLPs whose KKT systems are solved
 * by a Riccati recursion over the stages (riccati_kkt.c, appended before this file; ocp/riccati.py,
 * docs/solvers.md "riccati").
 *
 * The method is Ipopt's (Waechter & Biegler 2006) in its basic form: a barrier on the bounds of the
 * variables and slacks, the monotone (Fiacco-McCormick) update of mu, the primal-dual Newton step
 * with the slacks and bound multipliers eliminated, inertia correction (delta_w added to the
 * Hessian until the recursion's factorisations are positive definite), the fraction-to-the-boundary
 * rule, a filter line search with a second-order correction, Ipopt's bound relaxation, Compare_le
 * and tiny-step rule, and Ipopt's feasibility restoration phase on the gap rows (sip_restore) when the
 * line search fails from an infeasible point.  No global state: one call, one workspace, thread-safe; sip_solve_batch runs
 * many starts on pthreads.
 */
/* ---- the interior-point method ---------------------------------------------------------------- */
/* the convergence test's absolute bound on the complementarity (Ipopt's compl_inf_tol) */
#define SIP_COMPL_TOL 1e-4
/* on a line-search failure the barrier is re-started from the point reached at most this many times,
 * mu at least SIP_RESTART_MU times its start (docs/solvers.md "riccati", "Since probe13") */
/* iterations in a row whose fixed rows' linearisation cannot be met before a fixed state is declared
 * unreachable */
#define SIP_FIXED_PERSIST 5
#ifndef SIP_RESTARTS
#define SIP_RESTARTS 3
#endif
#ifndef SIP_RESTART_MU
#define SIP_RESTART_MU 10.0
#endif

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

/* the filter (nfilt pairs (theta, phi)) rejects (th, ph): a pair dominates it */
static int sip_filter_rejects(const double *filt, int nfilt, double th, double ph) {
  for (int j = 0; j < nfilt; j++)
    if (th >= filt[2 * j] && ph >= filt[2 * j + 1]) return 1;
  return 0;
}

/* the filter augmented with the margins of (th0, phi0), the entries it dominates dropped, its capacity
 * doubled when full: 0, or -1 out of memory */
static int sip_filter_add(double **filt, int *nfilt, int *cap, double th0, double phi0) {
  double a = (1 - 1e-5) * th0, bb = phi0 - 1e-8 * th0, *f = *filt;
  int j2 = 0;
  for (int j = 0; j < *nfilt; j++)                     /* drop the entries the new one dominates */
    if (!(f[2 * j] >= a && f[2 * j + 1] >= bb)) { f[2 * j2] = f[2 * j]; f[2 * j2 + 1] = f[2 * j + 1]; j2++; }
  *nfilt = j2;
  if (*nfilt == *cap) {
    double *more = *cap < INT_MAX / 4 ? realloc(f, sizeof(double) * 4 * (size_t)*cap) : NULL;
    if (!more) return -1;
    *filt = f = more;
    *cap *= 2;
  }
  f[2 * *nfilt] = a; f[2 * *nfilt + 1] = bb; (*nfilt)++;
  return 0;
}

/* the line search's smallest step (Ipopt's alpha_min, with its safety factor 0.05) for the directional
 * derivative dphi of the barrier objective at infeasibility th0 */
static double sip_alpha_min(double th0, double dphi, double theta_min) {
  double a = 1e-5;
  if (dphi < 0) {
    a = fmin(1e-5, 1e-8 * th0 / (-dphi));
    if (th0 <= theta_min) a = fmin(a, pow(th0, 1.1) / pow(-dphi, 2.3));
  }
  return fmax(0.05 * a, 1e-16);
}

/* the switching condition: the step alpha promises enough decrease of phi for the Armijo test */
static int sip_switching(double alpha, double dphi, double th0, double theta_min) {
  return dphi < 0 && th0 <= theta_min && alpha * pow(-dphi, 2.3) > pow(th0, 1.1);
}

/* a trial (th, ph) the filter took in: acceptable against the current point (th0, phi0), by Armijo
 * (switching; armijo = 1e-8 alpha dphi) or by progress in one of the two, up to rounding of the values
 * compared (Ipopt's Compare_le: a large constant in the objective must not make every step fail on its
 * last digits) */
static int sip_acceptable(int switching, double th, double ph, double th0, double phi0, double armijo) {
  if (switching) return sip_le(ph, phi0 + armijo, phi0);
  return sip_le(th, (1 - 1e-5) * th0, th0) || sip_le(ph, phi0 - 1e-8 * th0, phi0);
}

/* the largest |d v - mu| over the bounds (hl, hu) of x (n): d the distance to the bound, v its multiplier */
static double sip_compl_dev(int n, const double *x, const double *lo, const double *hi, const unsigned char *hl,
                            const unsigned char *hu, const double *vl, const double *vu, double mu) {
  double c = 0.0;
  for (int i = 0; i < n; i++) {
    if (hl[i]) c = fmax(c, fabs((x[i] - lo[i]) * vl[i] - mu));
    if (hu[i]) c = fmax(c, fabs((hi[i] - x[i]) * vu[i] - mu));
  }
  return c;
}

/* the bound multipliers' Newton steps (dvl, dvu) for the primal step dx of x (n) at mu */
static void sip_bound_mult_steps(int n, const double *x, const double *dx, const double *lo, const double *hi,
                                 const unsigned char *hl, const unsigned char *hu, const double *vl, const double *vu,
                                 double mu, double *dvl, double *dvu) {
  for (int i = 0; i < n; i++) {
    dvl[i] = hl[i] ? mu / (x[i] - lo[i]) - vl[i] - vl[i] / (x[i] - lo[i]) * dx[i] : 0.0;
    dvu[i] = hu[i] ? mu / (hi[i] - x[i]) - vu[i] + vu[i] / (hi[i] - x[i]) * dx[i] : 0.0;
  }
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
  if (th > theta_max || sip_filter_rejects(filt, nfilt, th, ph)) return 0;
  return sip_acceptable(switching, th, ph, th0, phi0, 1e-8 * adphi);
}

/* the bound multipliers of x (n) along their steps (alpha), then kept within [mu / (1e10 d),
 * 1e10 mu / d] of their distances d to the bounds (Ipopt's kappa_Sigma safeguard) */
static void sip_mult_update(int n, const double *x, const double *lo, const double *hi, const unsigned char *hl,
                            const unsigned char *hu, double *vl, double *vu, const double *dvl, const double *dvu,
                            double alpha, double mu) {
  for (int i = 0; i < n; i++) {
    if (hl[i]) {
      double d = x[i] - lo[i];
      vl[i] = fmin(fmax(vl[i] + alpha * dvl[i], mu / (1e10 * d)), 1e10 * mu / d);
    }
    if (hu[i]) {
      double d = hi[i] - x[i];
      vu[i] = fmin(fmax(vu[i] + alpha * dvu[i], mu / (1e10 * d)), 1e10 * mu / d);
    }
  }
}

/* Ipopt's safe slack: a distance to a bound below s_min = eps min(1, mu), or one that rounding makes
 * unrepresentable at x's magnitude, moves the (relaxed, the solver's own) bound out so that the distance
 * is at least that */
static void sip_safe_slack(int n, const double *x, double *lo, double *hi, const unsigned char *hl,
                           const unsigned char *hu, double mu) {
  double base = DBL_EPSILON * fmin(1.0, mu);
  for (int i = 0; i < n; i++) {
    if (!hl[i] && !hu[i]) continue;
    double smin = fmax(base, 4.0 * DBL_EPSILON * fabs(x[i]));
    if (hl[i] && !(x[i] - lo[i] >= smin)) lo[i] = x[i] - smin;
    if (hu[i] && !(hi[i] - x[i] >= smin)) hi[i] = x[i] + smin;
  }
}

/* v pushed into its bounds [lo, hi] (those it has: hl, hu) by push relative to each bound (at most push
 * of the interval): Ipopt's bound_push rule, for the starting point, the slacks and a re-start */
static double sip_pushed(double v, double lo, double hi, int hl, int hu, double push) {
  if (hl && hu) {
    double pl = fmin(push * fmax(1.0, fabs(lo)), push * (hi - lo)), pu = fmin(push * fmax(1.0, fabs(hi)), push * (hi - lo));
    if (v < lo + pl) v = lo + pl;
    if (v > hi - pu) v = hi - pu;
  } else if (hl) { double pl = push * fmax(1.0, fabs(lo)); if (v < lo + pl) v = lo + pl; }
  else if (hu) { double pu = push * fmax(1.0, fabs(hi)); if (v > hi - pu) v = hi - pu; }
  return v;
}

/* ---- the feasibility restoration phase -------------------------------------------------------- */
/* Ipopt's (Waechter & Biegler 2006, section 3.3) on the gap rows: from the point z_R where the line
 * search failed, the interior-point method minimises
 *     rho sum (p + n) + zeta/2 ||D_R (z - z_R)||^2,   zeta = sqrt(mu_R), D_R = min(1, 1/|z_R|)
 *     s.t. F_k(z_k) - x_k+1 - p_k + n_k = 0,  g - s = 0,  the bounds of z and s,  p, n >= 0
 * until a point acceptable to the original filter (augmented with z_R) that has reduced the
 * infeasibility by SIP_RESTO_KAPPA is found.  The elastic variables enter the gap rows linearly with
 * bounds only: condensed, e_k = n_k - p_k is an extra input of stage k (x_k+1 = F_k + e_k) with a
 * diagonal Hessian, so the step is one Riccati recursion with nu + nx inputs (B extended by I); the
 * fixed later states are all Schur rows there (the elastic inputs reach every one).  The path rows
 * keep their slacks (no elastic variables: an infeasibility of the path rows alone is not restored).
 * Its own filter line search, no second-order correction, mu_R monotone from max(mu, ||c||_inf). */
#define SIP_RESTO_RHO 1000.0        /* Ipopt's resto_penalty_parameter */
#define SIP_RESTO_KAPPA 0.9         /* Ipopt's required_infeasibility_reduction */

typedef struct {                    /* what the restoration takes from the regular iterations */
  const unsigned char *fixed, *hlz, *huz, *hls, *hus;
  double *lbz, *ubz, *lbg, *ubg;    /* the relaxed bounds (the safe slack may move them) */
  double mu, mu_min, tol, rho_fix, theta_max, kappa_mu, theta_mu;
  const double *filt;               /* the original filter, augmented with the restoration's start */
  int nfilt, maxit;
} sip_orig;

/* the elastic n >= 0 of a row whose residual c is taken by p - n = c at the minimum of
 * rho (p + n) - mu ln p - mu ln n (p(c) = n(-c)); the root of 2 rho n^2 + 2 (rho c - mu) n - mu c */
static double sip_elastic(double c, double mu, double rho) {
  double B = 2.0 * (rho * c - mu), D = sqrt(B * B + 8.0 * rho * mu * c);
  return B >= 0.0 ? 2.0 * mu * c / (B + D) : (-B + D) / (4.0 * rho);
}

/* phi_R, the restoration problem's barrier objective, at (z, s, p, n) */
static double sip_resto_phi(const sip_ws *W, const sip_orig *O, const double *z, const double *s, const double *pe,
                            const double *ne, const double *zR, const double *DR, double mu) {
  double ph = 0.0, zeta = sqrt(mu);
  for (int i = 0; i < W->nlam; i++) ph += SIP_RESTO_RHO * (pe[i] + ne[i]) - mu * log(pe[i]) - mu * log(ne[i]);
  for (int i = 0; i < W->nw; i++) { double d = DR[i] * (z[i] - zR[i]); ph += 0.5 * zeta * d * d; }
  return ph + barrier(W->nw, z, O->lbz, O->ubz, O->hlz, O->huz, mu) + barrier(W->ngt, s, O->lbg, O->ubg, O->hls, O->hus, mu);
}

/* theta_R: the l1 norm of the restoration problem's rows at (z, s, p, n) */
static double sip_resto_theta(const sip_ws *W, const double *z, const double *Fv, const double *gv, const double *s,
                              const double *pe, const double *ne) {
  double t = 0.0;
  int nx = W->nx, nz = W->nz;
  for (int k = 0; k < W->N; k++)
    for (int i = 0; i < nx; i++) t += fabs(Fv[k * nx + i] - z[(k + 1) * nz + i] - pe[k * nx + i] + ne[k * nx + i]);
  for (int i = 0; i < W->ngt; i++) t += fabs(gv[i] - s[i]);
  return t;
}

/* the multipliers v of x >= 0 (n of them) along their steps, kept within Ipopt's kappa_Sigma band */
static void sip_mult_update_pos(int n, const double *x, double *v, const double *dv, double alpha, double mu) {
  for (int i = 0; i < n; i++) v[i] = fmin(fmax(v[i] + alpha * dv[i], mu / (1e10 * x[i])), 1e10 * mu / x[i]);
}

/* The restoration phase from (z, s) (W evaluated there); lam, y, vlz .. vus are its own multipliers
 * while it runs.  0: a point acceptable to the original problem was found (z, s and the bound
 * multipliers its, lam = 0 and y from the slacks' multipliers, W evaluated at z); otherwise a status:
 * SIP_RESTO_FAIL (its own problem solved, or its line search failed, with the original problem not
 * acceptable: locally infeasible), SIP_MAXITER, SIP_EVAL_ERROR, SIP_REG_FAIL, SIP_NO_MEMORY,
 * SIP_NUMERICAL.  *iter, *n_resto count its iterations. */
static int sip_restore(sip_ws *W, const sip_orig *O, double *z, double *s, double *lam, double *y, double *vlz,
                       double *vuz, double *vls, double *vus, int *iter, int *n_resto, int *n_reg, double *t_factor) {
  int N = W->N, nx = W->nx, nu = W->nu, nz = W->nz, ng = W->ng, ngN = W->ngN, nw = W->nw, ngt = W->ngt, nlam = W->nlam;
  int nur = nu + nx, nzr = nz + nx, nwr = N * nzr + nx, mr = W->m + W->m_implied;
  const unsigned char *fixed = O->fixed, *hlz = O->hlz, *huz = O->huz, *hls = O->hls, *hus = O->hus;
  double *lbz = O->lbz, *ubz = O->ubz, *lbg = O->lbg, *ubg = O->ubg;
  const double rho = SIP_RESTO_RHO;
  sip_ws Rv = *W, *R = &Rv;           /* the extended system's workspace (W's evaluations, its own arrays) */
  R->nu = nur; R->nz = nzr; R->nw = nwr; R->m = mr; R->m_implied = 0; R->schur_ready = 0; R->t_schur = 0.0;
  R->t_solve = 0.0;
  double *mem = NULL, *filt = NULL;
  int *imem = NULL, status = SIP_RESTO_FAIL, nfilt = 0, cap_filt = SIP_FILTER;
  unsigned char *fixr = NULL;
  double *pe, *ne, *vpe, *vne, *dpe, *dne, *dvpe, *dvne, *zR, *DR, *zt, *st, *pt, *nt, *Ft, *gt;
  double *gpz, *gps, *sig, *dvlz, *dvuz, *dvls, *dvus, *dy, *ds, *dz, *rtmp, *Sp, *Sn, *rp, *rn;
  for (int pass = 0; pass < 2; pass++) {
    size_t used = 0;
#define TAKE(ptr, n) do { ptr = mem ? mem + used : NULL; used += (size_t)(n); } while (0)
    TAKE(R->JF, (size_t)N * nx * nzr); TAKE(R->Hm, (size_t)N * nzr * nzr + nx * nx); TAKE(R->q, nwr); TAKE(R->b, nlam);
    TAKE(R->P, (size_t)(N + 1) * nx * nx); TAKE(R->K, (size_t)N * nur * nx); TAKE(R->Lr, (size_t)N * nur * nur);
    TAKE(R->p, (size_t)(N + 1) * nx); TAKE(R->kff, (size_t)N * nur); TAKE(R->L0, nx * nx);
    TAKE(R->t1, nx * nx + nx * nzr); TAKE(R->t2, nx * nx + nx * nzr); TAKE(R->dz, nwr); TAKE(R->dlam, nlam);
    TAKE(R->hp, (size_t)(N + 1) * nx * (mr > 0 ? mr : 1)); TAKE(R->hk, (size_t)N * nur * (mr > 0 ? mr : 1));
    TAKE(R->M, (size_t)mr * mr); TAKE(R->nuv, 2 * (size_t)mr + 2); TAKE(R->Dz, (size_t)nwr * mr);
    TAKE(pe, nlam); TAKE(ne, nlam); TAKE(vpe, nlam); TAKE(vne, nlam); TAKE(dpe, nlam); TAKE(dne, nlam);
    TAKE(dvpe, nlam); TAKE(dvne, nlam); TAKE(Sp, nlam); TAKE(Sn, nlam); TAKE(rp, nlam); TAKE(rn, nlam);
    TAKE(zR, nw); TAKE(DR, nw); TAKE(zt, nw); TAKE(st, ngt); TAKE(pt, nlam); TAKE(nt, nlam); TAKE(Ft, nlam);
    TAKE(gt, ngt); TAKE(gpz, nw); TAKE(gps, ngt); TAKE(sig, ngt); TAKE(dvlz, nw); TAKE(dvuz, nw);
    TAKE(dvls, ngt); TAKE(dvus, ngt); TAKE(dy, ngt); TAKE(ds, ngt); TAKE(dz, nw); TAKE(rtmp, 2 * (size_t)ngt);
#undef TAKE
    if (pass == 0 && !(mem = calloc(used + 1, sizeof(double)))) return SIP_NO_MEMORY;
  }
  imem = calloc((size_t)2 * (mr > 0 ? mr : 1) + nzr + 1 + (size_t)nx * nzr, sizeof(int));
  fixr = calloc(nwr, 1);
  filt = malloc(sizeof(double) * 2 * (size_t)cap_filt);
  if (!imem || !fixr || !filt) { status = SIP_NO_MEMORY; goto out; }
  R->fix_idx = imem; R->perm = imem + (mr > 0 ? mr : 1); R->jcol = R->perm + (mr > 0 ? mr : 1); R->jrow = R->jcol + nzr + 1;
  {                                   /* the pattern of (A B I), the fixed mask and the Schur rows in z_R's layout */
    int e = 0, a = 0;
    for (int c = 0; c < nzr; c++) {
      R->jcol[c] = e;
      if (c < nz) for (int j = W->jcol[c]; j < W->jcol[c + 1]; j++) R->jrow[e++] = W->jrow[j];
      else R->jrow[e++] = c - nz;
    }
    R->jcol[nzr] = e;
    for (int i = 0; i < nw; i++) {
      int k = i / nz, c = i % nz, ir = k * nzr + c;
      fixr[ir] = fixed[i];
      if (fixed[i] && k >= 1 && c < nx) R->fix_idx[a++] = ir;
    }
  }
  /* the start: z_R, the elastic variables at their minimum for the rows' residuals, the bound
   * multipliers on the central path of mu_R, the rows' multipliers zero (Ipopt's) */
  if (sip_eval(W, z)) { status = SIP_EVAL_ERROR; goto out; }
  double th_R = theta_of(W, z, W->F, W->g, s), cmax = 0.0;
  for (int k = 0; k < N; k++)
    for (int i = 0; i < nx; i++) cmax = fmax(cmax, fabs(W->F[k * nx + i] - z[(k + 1) * nz + i]));
  for (int i = 0; i < ngt; i++) cmax = fmax(cmax, fabs(W->g[i] - s[i]));
  double mu = fmax(O->mu, cmax), tau = fmax(0.99, 1.0 - mu), delta_last = 0.0;
  for (int i = 0; i < nw; i++) {
    zR[i] = z[i];
    DR[i] = fixed[i] ? 0.0 : fmin(1.0, 1.0 / fabs(z[i]));
    vlz[i] = hlz[i] ? mu / (z[i] - lbz[i]) : 0.0;
    vuz[i] = huz[i] ? mu / (ubz[i] - z[i]) : 0.0;
  }
  for (int i = 0; i < ngt; i++) {
    vls[i] = hls[i] ? mu / (s[i] - lbg[i]) : 0.0;
    vus[i] = hus[i] ? mu / (ubg[i] - s[i]) : 0.0;
    y[i] = vus[i] - vls[i];
  }
  for (int k = 0; k < N; k++)
    for (int i = 0; i < nx; i++) {
      double c = W->F[k * nx + i] - z[(k + 1) * nz + i];
      int r = k * nx + i;
      ne[r] = sip_elastic(c, mu, rho); pe[r] = sip_elastic(-c, mu, rho);
      vpe[r] = mu / pe[r]; vne[r] = mu / ne[r]; lam[r] = 0.0;
    }
  double thR0 = sip_resto_theta(W, z, W->F, W->g, s, pe, ne);
  double theta_max = 1e4 * fmax(1.0, thR0), theta_min = 1e-4 * fmax(1.0, thR0);
  for (int j = 0; ; j++) {
    if (j > 0) {                      /* acceptable to the original problem: back to the regular iterations */
      double th = theta_of(W, z, W->F, W->g, s), fo = 0.0;
      for (int k = 0; k <= N; k++) fo += W->f[k];
      double ph = fo + barrier(nw, z, lbz, ubz, hlz, huz, O->mu) + barrier(ngt, s, lbg, ubg, hls, hus, O->mu);
      int ok = th <= SIP_RESTO_KAPPA * th_R && th <= O->theta_max && isfinite(ph) &&
               !sip_filter_rejects(O->filt, O->nfilt, th, ph);
      if (ok) { status = SIP_SOLVED; break; }
    }
    /* the restoration problem's optimality error (Ipopt's scaled test) */
    double zeta = sqrt(mu), inf_du = 0.0, inf_pr = 0.0, compl0 = 0.0, complmu = 0.0;
    double sum_m = 0.0, n_m = 0.0, sum_v = 0.0, n_v = 0.0;
    for (int i = 0; i < nw; i++) gpz[i] = zeta * DR[i] * DR[i] * (z[i] - zR[i]);
    for (int k = 0; k < N; k++) {
      mtv(nx, nz, W->JF + (size_t)k * nx * nz, nx, lam + k * nx, gpz + k * nz, 1.0);
      for (int i = 0; i < nx; i++) gpz[(k + 1) * nz + i] -= lam[k * nx + i];
    }
    for (int k = 0; k < N; k++) mtv(ng, nz, W->Jg + (size_t)k * ng * nz, ng, y + k * ng, gpz + k * nz, 1.0);
    mtv(ngN, nx, W->Jg + (size_t)N * ng * nz, ngN, y + N * ng, gpz + N * nz, 1.0);
    for (int i = 0; i < nw; i++) {
      if (fixed[i]) continue;
      inf_du = fmax(inf_du, fabs(gpz[i] - vlz[i] + vuz[i]));
      sum_v += vlz[i] + vuz[i]; n_v += hlz[i] + huz[i];
      if (hlz[i]) { double c = (z[i] - lbz[i]) * vlz[i]; compl0 = fmax(compl0, c); complmu = fmax(complmu, fabs(c - mu)); }
      if (huz[i]) { double c = (ubz[i] - z[i]) * vuz[i]; compl0 = fmax(compl0, c); complmu = fmax(complmu, fabs(c - mu)); }
    }
    for (int i = 0; i < ngt; i++) {
      if (hls[i] || hus[i]) inf_du = fmax(inf_du, fabs(-y[i] - vls[i] + vus[i]));
      sum_v += vls[i] + vus[i]; n_v += hls[i] + hus[i]; sum_m += fabs(y[i]); n_m += 1;
      inf_pr = fmax(inf_pr, fabs(W->g[i] - s[i]));
      if (hls[i]) { double c = (s[i] - lbg[i]) * vls[i]; compl0 = fmax(compl0, c); complmu = fmax(complmu, fabs(c - mu)); }
      if (hus[i]) { double c = (ubg[i] - s[i]) * vus[i]; compl0 = fmax(compl0, c); complmu = fmax(complmu, fabs(c - mu)); }
    }
    for (int k = 0; k < N; k++)
      for (int i = 0; i < nx; i++) {
        int r = k * nx + i;
        inf_du = fmax(inf_du, fmax(fabs(rho - lam[r] - vpe[r]), fabs(rho + lam[r] - vne[r])));
        inf_pr = fmax(inf_pr, fabs(W->F[r] - z[(k + 1) * nz + i] - pe[r] + ne[r]));
        sum_v += vpe[r] + vne[r]; n_v += 2; sum_m += fabs(lam[r]); n_m += 1;
        double cp = pe[r] * vpe[r], cn = ne[r] * vne[r];
        compl0 = fmax(compl0, fmax(cp, cn)); complmu = fmax(complmu, fmax(fabs(cp - mu), fabs(cn - mu)));
      }
    double sd = fmax(100.0, (sum_m + sum_v) / fmax(1.0, n_m + n_v)) / 100.0, sc = fmax(100.0, sum_v / fmax(1.0, n_v)) / 100.0;
    double E0 = fmax(inf_du / sd, fmax(inf_pr, compl0 / sc));
    if (!isfinite(E0)) { status = SIP_NUMERICAL; break; }
    /* its own problem solved (a minimum of the infeasibility that the original problem does not accept):
     * locally infeasible */
    if (E0 <= O->tol && mu <= O->mu_min) { status = SIP_RESTO_FAIL; break; }
    if (*iter >= O->maxit) { status = SIP_MAXITER; break; }
    for (;;) {                        /* mu_R: the monotone rule of the regular iterations */
      double Emu = fmax(inf_du / sd, fmax(inf_pr, complmu / sc));
      if (Emu > 10.0 * mu || mu <= O->mu_min) break;
      double mnew = fmax(O->mu_min, fmin(O->kappa_mu * mu, pow(mu, O->theta_mu)));
      if (mnew >= mu) break;
      mu = mnew; tau = fmax(0.99, 1.0 - mu); nfilt = 0; zeta = sqrt(mu);
      complmu = fmax(sip_compl_dev(nw, z, lbz, ubz, hlz, huz, vlz, vuz, mu),
                     sip_compl_dev(ngt, s, lbg, ubg, hls, hus, vls, vus, mu));
      for (int r = 0; r < nlam; r++) complmu = fmax(complmu, fmax(fabs(pe[r] * vpe[r] - mu), fabs(ne[r] * vne[r] - mu)));
    }
    /* the step: the Hessian of its Lagrangian (sigma 0: f is not its objective) plus the proximity term */
    if (sip_hess(W, z, lam, y, 0.0)) { status = SIP_EVAL_ERROR; break; }
    for (int i = 0; i < nw; i++) {
      gpz[i] = zeta * DR[i] * DR[i] * (z[i] - zR[i]);
      if (hlz[i]) gpz[i] -= mu / (z[i] - lbz[i]);
      if (huz[i]) gpz[i] += mu / (ubz[i] - z[i]);
    }
    for (int i = 0; i < ngt; i++) {
      gps[i] = (hls[i] ? -mu / (s[i] - lbg[i]) : 0.0) + (hus[i] ? mu / (ubg[i] - s[i]) : 0.0);
      sig[i] = (hls[i] ? vls[i] / (s[i] - lbg[i]) : 0.0) + (hus[i] ? vus[i] / (ubg[i] - s[i]) : 0.0);
    }
    for (int r = 0; r < nlam; r++) {
      Sp[r] = vpe[r] / pe[r]; Sn[r] = vne[r] / ne[r];
      rp[r] = rho - lam[r] - mu / pe[r]; rn[r] = rho + lam[r] - mu / ne[r];
    }
    for (int k = 0; k < N; k++) {     /* (A B I) and the rows' residuals */
      const double *J = W->JF + (size_t)k * nx * nz;
      double *Jr = R->JF + (size_t)k * nx * nzr;
      memcpy(Jr, J, sizeof(double) * nx * nz);
      memset(Jr + nx * nz, 0, sizeof(double) * nx * nx);
      for (int i = 0; i < nx; i++) {
        int r = k * nx + i;
        Jr[nx * nz + i + i * nx] = 1.0;
        R->b[r] = W->F[r] - z[(k + 1) * nz + i] - pe[r] + ne[r];
      }
    }
    double tf0 = sip_now(), delta = 0.0;
    int ok = 0;
    for (int attempt = 0; attempt < 60; attempt++) {
      for (int k = 0; k <= N; k++) {
        int n_ = k < N ? nz : nx, g_ = k < N ? ng : ngN, ld = k < N ? nzr : nx;
        double *Hm = R->Hm + (size_t)k * nzr * nzr;
        const double *Hk = W->H + (size_t)k * nz * nz, *J = W->Jg + (size_t)k * ng * nz;
        memset(Hm, 0, sizeof(double) * ld * ld);
        for (int c = 0; c < n_; c++)
          for (int r = 0; r < n_; r++) Hm[r + c * ld] = Hk[r + c * n_];
        for (int r = 0; r < g_; r++) {
          double sg = sig[k * ng + r] + delta;
          if (sg == 0.0) continue;
          for (int a = 0; a < n_; a++) {
            double va = sg * J[r + a * g_];
            if (va == 0.0) continue;
            for (int b = 0; b < n_; b++) Hm[b + a * ld] += va * J[r + b * g_];
          }
        }
        for (int i = 0; i < n_; i++) {
          int gi = k * nz + i;
          double d = 0.0;
          if (fixed[gi]) d = (k >= 1 && i < nx) ? O->rho_fix : 0.0;
          else {
            if (hlz[gi]) d += vlz[gi] / (z[gi] - lbz[gi]);
            if (huz[gi]) d += vuz[gi] / (ubz[gi] - z[gi]);
            d += zeta * DR[gi] * DR[gi] + delta;
          }
          Hm[i + i * ld] += d;
        }
        if (k < N)                    /* the elastic input's Hessian: 1 / (1/Sigma_p + 1/Sigma_n) */
          for (int i = 0; i < nx; i++) { int r = k * nx + i; Hm[nz + i + (nz + i) * ld] = 1.0 / (1.0 / Sp[r] + 1.0 / Sn[r]); }
      }
      if (sip_factor(R, fixr) == 0) { ok = 1; R->schur_ready = 0; break; }
      if (delta == 0.0) delta = delta_last == 0.0 ? 1e-4 : fmax(1e-20, delta_last / 3.0);
      else delta *= (delta_last == 0.0 ? 100.0 : 8.0);
      (*n_reg)++;
      if (delta > 1e40) break;
    }
    *t_factor += sip_now() - tf0;
    if (!ok) { status = SIP_REG_FAIL; break; }
    delta_last = delta > 0.0 ? delta : delta_last;
    for (int i = 0; i < ngt; i++) sig[i] += delta;
    sip_rhs(W, gpz, gps, sig, W->g, s, rtmp);         /* the z part of q into W->q, then z_R's layout */
    for (int i = 0; i < nw; i++) R->q[(i / nz) * nzr + i % nz] = W->q[i];
    for (int k = 0; k < N; k++)
      for (int i = 0; i < nx; i++) {
        int r = k * nx + i;
        double D = 1.0 / Sp[r] + 1.0 / Sn[r];
        R->q[k * nzr + nz + i] = (rn[r] / Sn[r] - rp[r] / Sp[r]) / D - lam[r];
      }
    double fw = 0.0;
    sip_step(R, fixr, &fw);
    if (!isfinite(fw)) { status = SIP_NUMERICAL; break; }
    for (int i = 0; i < nw; i++) dz[i] = fixed[i] ? 0.0 : R->dz[(i / nz) * nzr + i % nz];
    for (int r = 0; r < nlam; r++) {  /* the elastic variables' steps from the rows' new multipliers */
      double dl = R->dlam[r] - lam[r];
      R->dlam[r] = dl;
      dpe[r] = (dl - rp[r]) / Sp[r];
      dne[r] = (-dl - rn[r]) / Sn[r];
      dvpe[r] = mu / pe[r] - vpe[r] - Sp[r] * dpe[r];
      dvne[r] = mu / ne[r] - vne[r] - Sn[r] * dne[r];
    }
    sip_slack_step(W, dz, W->g, s, ds);
    for (int i = 0; i < ngt; i++) dy[i] = sig[i] * ds[i] + gps[i] - y[i];
    sip_bound_mult_steps(nw, z, dz, lbz, ubz, hlz, huz, vlz, vuz, mu, dvlz, dvuz);
    sip_bound_mult_steps(ngt, s, ds, lbg, ubg, hls, hus, vls, vus, mu, dvls, dvus);
    double amax = fmin(frac_to_boundary(nw, z, dz, lbz, ubz, hlz, huz, tau),
                       frac_to_boundary(ngt, s, ds, lbg, ubg, hls, hus, tau));
    double adual = fmin(fmin(frac_mult(nw, vlz, dvlz, hlz, tau), frac_mult(nw, vuz, dvuz, huz, tau)),
                        fmin(frac_mult(ngt, vls, dvls, hls, tau), frac_mult(ngt, vus, dvus, hus, tau)));
    for (int r = 0; r < nlam; r++) {
      if (dpe[r] < 0.0) amax = fmin(amax, -tau * pe[r] / dpe[r]);
      if (dne[r] < 0.0) amax = fmin(amax, -tau * ne[r] / dne[r]);
      if (dvpe[r] < 0.0) adual = fmin(adual, -tau * vpe[r] / dvpe[r]);
      if (dvne[r] < 0.0) adual = fmin(adual, -tau * vne[r] / dvne[r]);
    }
    /* its filter line search (on theta_R, phi_R) */
    double th0 = sip_resto_theta(W, z, W->F, W->g, s, pe, ne), phi0 = sip_resto_phi(W, O, z, s, pe, ne, zR, DR, mu);
    double dphi = 0.0;
    for (int i = 0; i < nw; i++) if (!fixed[i]) dphi += gpz[i] * dz[i];
    for (int i = 0; i < ngt; i++) dphi += gps[i] * ds[i];
    for (int r = 0; r < nlam; r++) dphi += (rho - mu / pe[r]) * dpe[r] + (rho - mu / ne[r]) * dne[r];
    double alpha = amax, alpha_min = sip_alpha_min(th0, dphi, theta_min);
    int accepted = 0, ftype = 0;
    while (alpha >= alpha_min) {
      int sw = sip_switching(alpha, dphi, th0, theta_min);
      for (int i = 0; i < nw; i++) zt[i] = fixed[i] ? z[i] : z[i] + alpha * dz[i];
      for (int i = 0; i < ngt; i++) st[i] = s[i] + alpha * ds[i];
      for (int r = 0; r < nlam; r++) { pt[r] = pe[r] + alpha * dpe[r]; nt[r] = ne[r] + alpha * dne[r]; }
      double ft;
      if (sip_eval_fg(W, zt, &ft, Ft, gt) == 0) {
        double ph = sip_resto_phi(W, O, zt, st, pt, nt, zR, DR, mu), th = sip_resto_theta(W, zt, Ft, gt, st, pt, nt);
        if (isfinite(ph) && isfinite(th) && th <= theta_max && !sip_filter_rejects(filt, nfilt, th, ph) &&
            sip_acceptable(sw, th, ph, th0, phi0, 1e-8 * alpha * dphi)) { accepted = 1; ftype = sw; break; }
      }
      alpha *= 0.5;
    }
    if (!accepted) { status = SIP_RESTO_FAIL; break; }
    if (!ftype && sip_filter_add(&filt, &nfilt, &cap_filt, th0, phi0)) { status = SIP_NO_MEMORY; break; }
    memcpy(z, zt, sizeof(double) * nw);
    memcpy(s, st, sizeof(double) * ngt);
    memcpy(pe, pt, sizeof(double) * nlam);
    memcpy(ne, nt, sizeof(double) * nlam);
    sip_safe_slack(nw, z, lbz, ubz, hlz, huz, mu);
    sip_safe_slack(ngt, s, lbg, ubg, hls, hus, mu);
    for (int r = 0; r < nlam; r++) lam[r] += alpha * R->dlam[r];
    for (int i = 0; i < ngt; i++) y[i] += alpha * dy[i];
    sip_mult_update(nw, z, lbz, ubz, hlz, huz, vlz, vuz, dvlz, dvuz, adual, mu);
    sip_mult_update(ngt, s, lbg, ubg, hls, hus, vls, vus, dvls, dvus, adual, mu);
    sip_mult_update_pos(nlam, pe, vpe, dvpe, adual, mu);
    sip_mult_update_pos(nlam, ne, vne, dvne, adual, mu);
    (*iter)++; (*n_resto)++;
    if (sip_eval(W, z)) { status = SIP_EVAL_ERROR; break; }
  }
  if (status == SIP_SOLVED) {
    /* back: the rows' multipliers zero, the bound multipliers the restoration's unless one is above
     * 1e3 (then all 1: Ipopt's bound_mult_reset_threshold), y from the slacks' */
    double vmax = 0.0;
    for (int i = 0; i < nw; i++) vmax = fmax(vmax, fmax(vlz[i], vuz[i]));
    for (int i = 0; i < ngt; i++) vmax = fmax(vmax, fmax(vls[i], vus[i]));
    if (vmax > 1e3) {
      for (int i = 0; i < nw; i++) { vlz[i] = hlz[i] ? 1.0 : 0.0; vuz[i] = huz[i] ? 1.0 : 0.0; }
      for (int i = 0; i < ngt; i++) { vls[i] = hls[i] ? 1.0 : 0.0; vus[i] = hus[i] ? 1.0 : 0.0; }
    }
    for (int r = 0; r < nlam; r++) lam[r] = 0.0;
    for (int i = 0; i < ngt; i++) y[i] = (hls[i] || hus[i]) ? vus[i] - vls[i] : 0.0;
    status = 0;
  }
out:
  W->t_schur += R->t_schur; W->t_solve += R->t_solve;
  free(mem); free(imem); free(fixr); free(filt);
  return status;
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
  double acc_tol = opts[O_ACC_TOL], rho = opts[O_RHO] > 0 ? opts[O_RHO] : 1.0;
  /* Ipopt's bound_relax_factor, at most tol: a converged point may sit past a bound by the relaxation,
   * which must not exceed what the caller asked the solve to meet (at tol 1e-10 a ZMP row ended 1e-8
   * of its scale outside) */
  double relax = fmin(opts[O_RELAX], tol);
  int acc_iter = (int)opts[O_ACC_ITER];
  /* the barrier parameter's floor when not given: a tenth of the tolerances the convergence test asks
   * of the complementarity (tol, and SIP_COMPL_TOL absolute, Ipopt's compl_inf_tol: a floor above it
   * would hold the complementarity where the test can never pass, as tol / 10 did for tol >= 1e-3),
   * at least Ipopt's mu_min 1e-11; for a tol below 1e-10, which that floor would hold the
   * complementarity above, Ipopt's rule: 0.5 tol / (barrier_tol_factor + 1) = tol / 22 */
  double mu_min = opts[O_MU_MIN] > 0 ? opts[O_MU_MIN] :
                  tol >= 1e-10 ? fmax(fmin(tol, SIP_COMPL_TOL) / 10.0, 1e-11) : 0.5 * tol / 11.0;
  mu = fmax(mu, mu_min);                                /* never below its floor (a mu_init under it) */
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
  double *mem = NULL, *filt = NULL;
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
  W->perm = calloc(m > 0 ? (size_t)m : 1, sizeof(int));                   /* the Schur factor's pivots */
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
  W->arg = calloc(sa, sizeof(*W->arg)); W->res = calloc(sr, sizeof(*W->res));
  W->iw = calloc(si > 0 ? si : 1, sizeof(casadi_int)); W->w = calloc(sw > 0 ? sw : 1, sizeof(casadi_real));
  if (!fix_idx || !jcol || !jrow || !W->perm || !W->arg || !W->res || !W->iw || !W->w) {
    status = SIP_NO_MEMORY;
  }
  if (status != SIP_SOLVED) goto done;
  {
    double *s, *vlz, *vuz, *vls, *vus, *gz, *dvlz, *dvuz, *dvls, *dvus, *zt, *st, *Ft, *gt, *dy;
    double *gradphi_z, *gradphi_s, *sig_s, *rtmp, *dz_save, *b_save, *dl_save, *csoc, *ds_soc;
    /* the workspace's layout, once to count (mem NULL), once to place the arrays in one block */
    for (int pass = 0; pass < 2; pass++) {
      size_t used = 0;
#define TAKE(ptr, n) do { ptr = mem ? mem + used : NULL; used += (size_t)(n); } while (0)
      TAKE(W->f, N + 1); TAKE(W->grad, nw); TAKE(W->F, N * nx); TAKE(W->JF, (size_t)N * nx * nz); TAKE(W->g, ngt);
      TAKE(W->Jg, (size_t)N * ng * nz + ngN * nx); TAKE(W->H, (size_t)N * nz * nz + nx * nx);
      TAKE(W->Hm, (size_t)N * nz * nz + nx * nx); TAKE(W->q, nw); TAKE(W->b, nlam); TAKE(W->P, (size_t)(N + 1) * nx * nx);
      TAKE(W->K, (size_t)N * nu * nx); TAKE(W->Lr, (size_t)N * nu * nu); TAKE(W->p, (size_t)(N + 1) * nx); TAKE(W->kff, N * nu);
      TAKE(W->L0, nx * nx); TAKE(W->t1, nx * nx + nx * nz); TAKE(W->t2, nx * nx + nx * nz);
      TAKE(W->dz, nw); TAKE(W->dlam, nlam); TAKE(W->ds, ngt);
      TAKE(W->hp, (size_t)(N + 1) * nx * (m > 0 ? m : 1)); TAKE(W->hk, (size_t)N * nu * (m > 0 ? m : 1));
      TAKE(W->M, (size_t)m * m); TAKE(W->nuv, 2 * (size_t)m + 2); TAKE(W->Dz, (size_t)nw * m);
      TAKE(s, ngt); TAKE(vlz, nw); TAKE(vuz, nw); TAKE(vls, ngt); TAKE(vus, ngt); TAKE(gz, nw);
      TAKE(dvlz, nw); TAKE(dvuz, nw); TAKE(dvls, ngt); TAKE(dvus, ngt); TAKE(zt, nw); TAKE(st, ngt);
      TAKE(Ft, nlam); TAKE(gt, ngt); TAKE(dy, ngt); TAKE(gradphi_z, nw); TAKE(gradphi_s, ngt);
      TAKE(sig_s, ngt); TAKE(rtmp, 2 * (size_t)ngt); TAKE(dz_save, nw); TAKE(b_save, nlam); TAKE(dl_save, nlam);
      TAKE(csoc, ngt); TAKE(ds_soc, ngt);
#undef TAKE
      if (pass == 0 && !(mem = calloc(used + 1, sizeof(double)))) { status = SIP_NO_MEMORY; goto done; }
    }
    W->fix_idx = fix_idx;
    /* the starting point: fixed at their value, the rest pushed into their bounds (Ipopt's rule) */
    for (int i = 0; i < nw; i++)
      z[i] = fixed[i] ? lbz[i] : sip_pushed(z[i], lbz[i], ubz[i], hlz[i], huz[i], push);
    if (sip_eval(W, z)) { status = SIP_EVAL_ERROR; goto done; }
    for (int i = 0; i < ngt; i++) s[i] = sip_pushed(W->g[i], lbg[i], ubg[i], hls[i], hus[i], push);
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
    double mu_start = mu;
    double theta_max = 1e4 * fmax(1.0, theta0), theta_min = 1e-4 * fmax(1.0, theta0);
    int nfilt = 0, cap_filt = SIP_FILTER;       /* the filter grows as it needs (its entries are pairs) */
    filt = malloc(sizeof(double) * 2 * (size_t)cap_filt);
    if (!filt) { status = SIP_NO_MEMORY; goto done; }
    double delta_last = 0.0, inf_pr = 0, inf_du = 0, compl_inf = 0;
    int iter = 0, n_reg = 0, n_soc = 0, acc_count = 0, n_restart = 0, n_fixbad = 0, n_resto = 0;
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
      compl_inf = compl0;
      double smax = 100.0;
      double sd = fmax(smax, (sum_mult + sum_v) / fmax(1.0, nmult + nv)) / smax;
      double sc = fmax(smax, sum_v / fmax(1.0, nv)) / smax;
      double E0 = fmax(inf_du / sd, fmax(inf_pr, compl0 / sc));
      if (!isfinite(inf_du) || !isfinite(inf_pr) || !isfinite(compl0) || !isfinite(E0) || bad_num) {
        /* a NaN must not pass for convergence; the evaluations were finite (sip_eval checks them), so the
         * solver's own numbers (multipliers, steps) made it */
        status = SIP_NUMERICAL;
        break;
      }
      {                                                  /* Ipopt's diverging_iterates_tol */
        double zmax = 0.0;
        for (int i = 0; i < nw; i++) zmax = fmax(zmax, fabs(z[i]));
        if (zmax > SIP_DIVERGING_TOL) { status = SIP_DIVERGING; break; }
      }
      if (E0 <= tol && inf_du <= 1.0 && inf_pr <= 1e-4 && compl0 <= SIP_COMPL_TOL) { status = SIP_SOLVED; break; }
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
        complmu = fmax(sip_compl_dev(nw, z, lbz, ubz, hlz, huz, vlz, vuz, mu),
                       sip_compl_dev(ngt, s, lbg, ubg, hls, hus, vls, vus, mu));
      }
      /* the Hessian at (z, lam, y) */
      if (sip_hess(W, z, lam, y, 1.0)) { status = SIP_EVAL_ERROR; break; }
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
          for (int r = 0; r < g_; r++) {                  /* + Jg' Sigma_s Jg, over the row's nonzeros: */
            double sig = sig_s[k * ng + r] + delta, jv[SIP_MAX_NZ];   /* delta_w on the slacks too (Ipopt) */
            int jc[SIP_MAX_NZ], nnz = 0;
            if (sig == 0.0) continue;
            for (int j = 0; j < n_; j++)
              if (J[r + j * g_] != 0.0) { jc[nnz] = j; jv[nnz++] = J[r + j * g_]; }
            for (int a = 0; a < nnz; a++) {               /* the upper triangle (jc ascending), mirrored below */
              double va = sig * jv[a];
              double *col = Hm + jc[a] * n_;
              for (int b = 0; b <= a; b++) col[jc[b]] += va * jv[b];
            }
          }
          if (g_ > 0)
            for (int j = 0; j < n_; j++)
              for (int i = j + 1; i < n_; i++) Hm[i + j * n_] = Hm[j + i * n_];   /* (the Hessian's upper triangle) */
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
      if (delta > 0.0) {                                   /* the slacks' regularised Sigma in the step too */
        for (int i = 0; i < ngt; i++) sig_s[i] += delta;
        sip_rhs(W, gradphi_z, gradphi_s, sig_s, W->g, s, rtmp);
      }
      stats[S_REG] = delta;
      double fixworst = 0.0;
      double ts0 = sip_now(), sch0 = W->t_schur;
      sip_step(W, fixed, &fixworst);
      W->t_solve += sip_now() - ts0 - (W->t_schur - sch0);
      {
        double scale = 0.0;
        for (int i = 0; i < nw; i++) scale = fmax(scale, fabs(W->dz[i]));
        if (!(fixworst <= 1e-7 * fmax(1.0, fmax(inf_pr, scale)))) {   /* NaN fails too */
          /* the fixed rows' linearisation cannot be met (rank deficient there, e.g. a whole state fixed
           * two stages after another with fewer controls between): the least-squares step (the Schur
           * factor's independent rows met, the others' residual left to the line search) is taken,
           * and the fixed state is declared unreachable only when that persists */
          stats[S_WORST] = fixworst;
          if (!isfinite(fixworst) || ++n_fixbad > SIP_FIXED_PERSIST) {
            status = isfinite(fixworst) ? SIP_FIXED_INFEASIBLE : SIP_NUMERICAL;
            break;
          }
        } else n_fixbad = 0;
      }
      /* ds = Jg dz + (g - s); the new y; the bound multipliers' steps */
      sip_slack_step(W, W->dz, W->g, s, W->ds);
      for (int i = 0; i < ngt; i++) dy[i] = sig_s[i] * W->ds[i] + gradphi_s[i] - y[i];
      for (int i = 0; i < nlam; i++) W->dlam[i] -= lam[i];
      sip_bound_mult_steps(nw, z, W->dz, lbz, ubz, hlz, huz, vlz, vuz, mu, dvlz, dvuz);
      sip_bound_mult_steps(ngt, s, W->ds, lbg, ubg, hls, hus, vls, vus, mu, dvls, dvus);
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
      double alpha = amax, alpha_min = sip_alpha_min(th0, dphi, theta_min);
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
        int sw = sip_switching(alpha, dphi, th0, theta_min);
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
      if (!accepted) {
        /* no acceptable step, but the point itself passes Ipopt's acceptable test (acceptable_tol, 1e-6
         * when not given, and 1e-2 on the infeasibility and complementarity): a point where rounding
         * stops progress toward a tight tol is solved to that level, not a failure (Ipopt's
         * ACCEPTABLE_POINT_REACHED) */
        if (E0 <= (acc_tol > 0 ? acc_tol : 1e-6) && inf_pr <= 1e-2 && compl0 <= 1e-2) { status = SIP_ACCEPTABLE; break; }
        /* no step toward the fixed rows either: the restoration phase (below), whose elastic inputs reach
         * every fixed state, when the point is infeasible */
        if (n_fixbad > 0 && !(inf_pr > tol)) { status = SIP_FIXED_INFEASIBLE; break; }
        if (n_restart < SIP_RESTARTS && n_fixbad == 0) {
          /* the cheapest restoration: the barrier re-started from this point (mu raised, the filter
           * emptied, the slacks re-pushed into their bounds, the bound multipliers put on the new central
           * path mu / distance): a bounded number of times; never when a step is found */
          n_restart++;
          mu = fmax(SIP_RESTART_MU * mu_start, mu);
          tau = fmax(0.99, 1.0 - mu);
          nfilt = 0;
          delta_last = 0.0;
          for (int i = 0; i < ngt; i++) {
            s[i] = sip_pushed(W->g[i], lbg[i], ubg[i], hls[i], hus[i], push);
            vls[i] = hls[i] ? mu / (s[i] - lbg[i]) : 0.0;
            vus[i] = hus[i] ? mu / (ubg[i] - s[i]) : 0.0;
            if (hls[i] || hus[i]) y[i] = vus[i] - vls[i];
          }
          for (int i = 0; i < nw; i++) {
            vlz[i] = hlz[i] ? mu / (z[i] - lbz[i]) : 0.0;
            vuz[i] = huz[i] ? mu / (ubz[i] - z[i]) : 0.0;
          }
          double th = theta_of(W, z, W->F, W->g, s);
          theta_max = 1e4 * fmax(1.0, th); theta_min = 1e-4 * fmax(1.0, th);
          continue;
        }
        if (inf_pr > tol) {
          /* the re-starts spent and the point infeasible: the restoration phase, the filter augmented
           * with this point (Ipopt's; the entries it dominates dropped, which changes no verdict) */
          if (sip_filter_add(&filt, &nfilt, &cap_filt, th0, phi0)) { status = SIP_NO_MEMORY; break; }
          sip_orig O = {fixed, hlz, huz, hls, hus, lz_r, uz_r, lg_r, ug_r, mu, mu_min, tol, rho, theta_max, kappa_mu,
                        theta_mu, filt, nfilt, maxit};
          int rs = sip_restore(W, &O, z, s, lam, y, vlz, vuz, vls, vus, &iter, &n_resto, &n_reg, &t_factor);
          if (rs == 0) continue;
          if (rs != SIP_EVAL_ERROR && rs != SIP_NO_MEMORY) {   /* W at the point returned: its inf_pr, not the start's */
            inf_pr = 0.0;
            for (int k = 0; k < N; k++)
              for (int i = 0; i < nx; i++) inf_pr = fmax(inf_pr, fabs(W->F[k * nx + i] - z[(k + 1) * nz + i]));
            for (int i = 0; i < ngt; i++) inf_pr = fmax(inf_pr, fabs(W->g[i] - s[i]));
          }
          /* a failed restoration that began where the fixed rows' linearisation could not be met: the
           * fixed state is unreachable (the more telling ending) */
          status = rs == SIP_RESTO_FAIL && n_fixbad > 0 ? SIP_FIXED_INFEASIBLE : rs;
          stats[S_LS_FAIL] = alpha; break;
        }
        status = SIP_LS_FAIL; stats[S_LS_FAIL] = alpha; break;
      }
      if (!ftype && sip_filter_add(&filt, &nfilt, &cap_filt, th0, phi0)) { status = SIP_NO_MEMORY; break; }
      /* the update: the accepted primal point (z_t, s_t), the multipliers along their steps */
      double ap = alpha;
      memcpy(z, zt, sizeof(double) * nw);
      memcpy(s, st, sizeof(double) * ngt);
      /* every bounded variable and slack strictly inside its relaxed bound (Ipopt's safe slack: a step
       * at tau ~ 1 - mu, or the tiny-step rule, can land on it in double, where the barrier's terms and
       * the multipliers' clamp divide by zero): a bound closer than s_min is moved out to s_min */
      sip_safe_slack(nw, z, lz_r, uz_r, hlz, huz, mu);
      sip_safe_slack(ngt, s, lg_r, ug_r, hls, hus, mu);
      for (int i = 0; i < nlam; i++) lam[i] += ap * W->dlam[i];
      for (int i = 0; i < ngt; i++) y[i] += ap * dy[i];
      sip_mult_update(nw, z, lbz, ubz, hlz, huz, vlz, vuz, dvlz, dvuz, adual, mu);
      sip_mult_update(ngt, s, lbg, ubg, hls, hus, vls, vus, dvls, dvus, adual, mu);
      if (sip_eval(W, z)) { status = SIP_EVAL_ERROR; break; }
    }
    /* outputs: objective, g rows (fatrop's layout: x_k+1 - F_k, then path), lam_z */
    written = 1;
    int clipped = 0;
    for (int i = 0; i < nw; i++)                          /* the final point inside the caller's bounds */
      if (!fixed[i]) {
        double c = fmin(fmax(z[i], lbz0[i]), ubz0[i]);
        if (c != z[i]) { z[i] = c; clipped = 1; }
      }
    double fobj = 0.0;
    const double *Fo = W->F, *go_ = W->g;
    if (clipped && sip_eval_fg(W, z, &fobj, Ft, gt) == 0) {   /* the objective and rows of the point returned */
      Fo = Ft; go_ = gt;
    } else {
      fobj = 0.0;
      for (int k = 0; k <= N; k++) fobj += W->f[k];
    }
    stats[S_OBJ] = fobj;
    for (int k = 0; k < N; k++) {
      double *go = g_out + (size_t)k * (nx + ng);
      for (int i = 0; i < nx; i++) go[i] = z[(k + 1) * nz + i] - Fo[k * nx + i];
      for (int i = 0; i < ng; i++) go[nx + i] = go_[k * ng + i];
    }
    for (int i = 0; i < ngN; i++) g_out[(size_t)N * (nx + ng) + i] = go_[N * ng + i];
    for (int i = 0; i < nw; i++) lam_z[i] = fixed[i] ? -gz[i] : vuz[i] - vlz[i];
    stats[S_ITER] = iter;
    stats[S_INF_PR] = inf_pr; stats[S_INF_DU] = inf_du; stats[S_COMPL] = compl_inf; stats[S_MU] = mu;
    stats[S_N_REG] = n_reg; stats[S_N_SOC] = n_soc; stats[S_N_RESTART] = n_restart; stats[S_N_RESTO] = n_resto;
  }
done:
  if (!written) {                                         /* nothing computed: no numbers that look like a result */
    long long nr = (long long)N * (nx + ng) + ngN;
    for (long long i = 0; i < nr; i++) g_out[i] = NAN;
  }
  stats[S_STATUS] = status;
  stats[S_T_EVAL] = W->t_eval;
  stats[S_T_FACTOR] = t_factor; stats[S_T_SCHUR] = W->t_schur; stats[S_T_SOLVE] = W->t_solve; stats[S_T_LS] = t_ls;
  stats[S_N_EVAL] = W->n_eval; stats[S_N_FG] = W->n_fg; stats[S_N_HESS] = W->n_hess;
  stats[S_T_TOTAL] = sip_now() - t_start;
  free(mem); free(filt); free(fix_idx); free(W->arg); free(W->res); free(W->iw); free(W->w);
  free(fixed); free(hlz); free(huz); free(hls); free(hus); free(bnd);
  free(jcol); free(jrow); free(W->perm);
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
