"""Reward functions (eqs. 16-17), the KL fitness (eq. 18) and the reward-matching optimal control
problem (eq. 19) with the paper's DE method as baseline.  Not implemented yet: see issue 8."""
