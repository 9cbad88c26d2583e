"""Reward matching as optimal control: the rewards (eqs. 16-17, ``ocp.reward``), the KL fitness (eq. 18,
``ocp.kl``), the stand-up problem (``ocp.problem``), its direct-collocation OCP solved by Ipopt
(``ocp.collocation``), the paper's spline + PD + Differential Evolution method as baseline
(``ocp.baseline``), evaluation and plots.  Objectives and path constraints are composable terms
(``ocp.terms``); every piece works on the problem's model (a ``derive.Model``, N joints)."""

#: the OCP's NLP solvers (``OCPConfig.solver``, ``[ocp] solver``): Ipopt (any structure); fatrop and the
#: project's own Riccati interior-point method (``ocp.riccati``), both for the default structure;
#: "auto": riccati where the structure allows, else Ipopt
SOLVERS = ("ipopt", "fatrop", "riccati", "auto")
