"""Reward matching as optimal control: the rewards (eqs. 16-17, ``ocp.reward``), the KL fitness (eq. 18,
``ocp.kl``), the stand-up problem (``ocp.problem``), its direct-collocation OCP solved by Ipopt
(``ocp.collocation``), the paper's spline + PD + Differential Evolution method as baseline
(``ocp.baseline``), evaluation and plots.  Objectives and path constraints are composable terms
(``ocp.terms``); every piece works on the problem's model (a ``derive.Model``, N joints)."""

#: the OCP's NLP solvers (``OCPConfig.solver``, ``[ocp] solver``): Ipopt (any structure); fatrop and the
#: project's own Riccati interior-point method (``ocp.riccati``), both for the default structure;
#: "auto": riccati where the structure allows, else Ipopt
SOLVERS = ("ipopt", "fatrop", "riccati", "auto")


def coarse_intervals_problem(coarse, n_intervals: int, solver: str, transcription: str) -> str | None:
    """What is wrong with ``coarse`` as the mesh sequencing's coarse grid (``OCPConfig.coarse_intervals``,
    ``[ocp] coarse_intervals``) for that grid, solver and transcription; None when it is right."""
    if not (isinstance(coarse, int) and not isinstance(coarse, bool) and (coarse == 0 or 2 <= coarse < n_intervals)):
        return f"need 0 (off) or an integer in [2, n_intervals = {n_intervals}) (a coarser grid)"
    if coarse and (solver not in ("riccati", "auto") or transcription != "trapezoidal"):
        return (f"mesh sequencing is riccati's, on the trapezoidal rule (got solver {solver!r}, transcription "
                f"{transcription!r}; use coarse_intervals = 0)")
    return None
