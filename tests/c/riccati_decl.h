/* riccati_decl.h: what the riccati core (ocp/c/riccati_kkt.c + riccati_ip.c) expects from the C that
 * CasADi generates before it (ocp/riccati.py appends the core to that file): casadi_real, casadi_int
 * and the six stage functions with their work and sparsity queries.  Used only by
 * tests/fuzz/check_loops.sh to build the core alone under strict warnings. */
#ifndef RICCATI_DECL_H
#define RICCATI_DECL_H
#define _POSIX_C_SOURCE 200809L
#define casadi_real double
#define casadi_int long long int
#define SIP_DECLARE(fn) \
  int fn(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem); \
  int fn##_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w); \
  const casadi_int *fn##_sparsity_in(casadi_int i); \
  const casadi_int *fn##_sparsity_out(casadi_int i);
SIP_DECLARE(sip_stage_eval)
SIP_DECLARE(sip_stage_fg)
SIP_DECLARE(sip_stage_hess)
SIP_DECLARE(sip_term_eval)
SIP_DECLARE(sip_term_fg)
SIP_DECLARE(sip_term_hess)
#endif
