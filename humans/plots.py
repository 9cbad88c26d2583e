"""Figures of the demonstrations: the paper's Fig. 3 (a subject's ZMP over 20 trials)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from hoap3.atomic import save_figure


def plot_subject_zmp(path, subject_profile, support=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    trials = subject_profile.trials
    z = np.array([tp.zmp for tp in trials]) * 1e3
    s = trials[0].s
    fig, ax = plt.subplots(figsize=(8, 4))
    for row in z:
        ax.plot(s, row, color="tab:blue", lw=0.6, alpha=0.6)
    ax.plot(s, z.mean(0), color="tab:red", lw=2.2, label="mean")
    ax.fill_between(s, z.mean(0) - z.std(0), z.mean(0) + z.std(0), color="tab:red", alpha=0.2, label="+- 1 std")
    if support is None:
        support = trials[0].support if hasattr(trials[0], "support") else None
    if support is not None:
        for lim in support:
            ax.axhline(lim * 1e3, color="tab:red", ls=":", lw=1.2)
    ax.set_xlabel("normalised time s")
    ax.set_ylabel("ZMP from the ankle (mm)")
    ax.set_title(f"{subject_profile.subject}: ZMP of {len(trials)} trials (paper Fig. 3) - SYNTHETIC demonstrations")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    return Path(path)
