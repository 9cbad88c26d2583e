"""Human demonstrations: anthropometry, the built-in SYNTHETIC cohort and reward profiles (paper
sections II and IV-B).  Reading a lab's own motion-capture files is issue 3 (in progress)."""
from .anthropometry import COHORT, Subject, pendulum_from_subject
from .cohort import CohortResult, build_cohort

__all__ = ["COHORT", "Subject", "pendulum_from_subject", "CohortResult", "build_cohort"]
