"""One HTML page per run: the paper's figures re-made from the run, the OCP-vs-DE table, the
identification with its uncertainty, and where every number came from."""
from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from hoap3.atomic import write_atomic

__all__ = ["write_report", "write_animation"]


def write_animation(path, problem, res, frames: int = 40):
    """A GIF of the pendulum standing up, with the ZMP on the sole."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from ocp.plots import stick_points
    lengths = np.array(problem.model.lengths(problem.params), dtype=float)
    h = float(problem.model.ankle_height(problem.params))
    fig, ax = plt.subplots(figsize=(3.2, 3.6))
    ax.set_aspect("equal")
    ax.set_xlim(-0.35, 0.25)
    ax.set_ylim(-0.06, float(np.sum(lengths)) + 0.05)
    ax.plot(problem.support, [-h] * 2, color="0.3", lw=4)
    line, = ax.plot([], [], "-o", color="tab:blue", lw=2.5)
    dot, = ax.plot([], [], "r^", ms=8)
    title = ax.set_title("")
    idx = np.linspace(0, res.t.size - 1, frames).astype(int)

    def draw(i):
        k = idx[i]
        pts = stick_points(res.q[k], lengths)
        line.set_data(pts[:, 0], pts[:, 1])
        dot.set_data([res.zmp[k]], [-h])
        title.set_text(f"t = {res.t[k]:.2f} s")
        return line, dot, title

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(path, writer=PillowWriter(fps=12))
    plt.close(fig)
    return Path(path)


def _table(rows, cols):
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(c))}</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _table_t(columns: dict, rows):
    """A transposed table: one column per entry of ``columns`` (name -> dict), one row per key."""
    head = "<th></th>" + "".join(f"<th>{html.escape(n)}</th>" for n in columns)
    body = "".join(f"<tr><th>{html.escape(k)}</th>" + "".join(f"<td>{_fmt(c.get(k))}</td>" for c in columns.values())
                   + "</tr>" for k in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
        return ", ".join(_fmt(float(x)) for x in v)
    return html.escape(str(v))


def _demonstrations_section(cohort: dict, out: Path) -> list:
    """The recordings: how each one with several rises was cut into trials, and the measured centre of
    pressure against the pendulum's ZMP where there were force plates (results.json "cohort")."""
    parts = []
    fp = cohort.get("force_plates") or {}
    segs = sorted(out.glob("segmentation_*.png"))
    if not (fp or segs):
        return parts
    parts.append("<h2>Demonstrations: segmentation and force plates</h2>")
    if fp:
        rm = np.array([v["rmse_mm"] for v in fp.values()], dtype=float)
        ra = np.array([v["rmse_after_seat_off_mm"] for v in fp.values()], dtype=float)
        parts.append(f"<p>Force plates in {len(fp)} trials: RMSE of the measured centre of pressure against the "
                     f"pendulum's ZMP, median {np.nanmedian(rm):.1f} mm (range {np.nanmin(rm):.1f}..{np.nanmax(rm):.1f}"
                     f" mm); after seat-off median {np.nanmedian(ra):.1f} mm. This checks the human pendulum the way "
                     "the FSRs check the robot's.</p>")
        if (out / "fig3_cop_vs_zmp.png").exists():
            cap = "Measured centre of pressure vs the pendulum's ZMP (paper Fig. 3 style)"
            parts.append(f"<figure><img src='fig3_cop_vs_zmp.png' alt='{cap}'><figcaption>{cap}</figcaption></figure>")
    for seg in segs:
        cap = f"Segmentation of {seg.stem[len('segmentation_'):]}: hip height with onset, seat-off and end of each rise"
        parts.append(f"<figure><img src='{html.escape(seg.name)}' alt='{html.escape(cap)}'><figcaption>"
                     f"{html.escape(cap)}</figcaption></figure>")
    return parts


def _likeness_section(lk, out: Path) -> list:
    """The plans' motion against the humans' (results.json "likeness", standup.pipeline.stage_likeness)."""
    if not lk:
        return []
    hum = lk["humans"]
    rows = [{"plan": "humans (mean +- std)",
             "trunk at seat-off [deg]": "{:+.1f} +- {:.1f}".format(*hum["trunk_lean_at_seat_off_deg"]),
             "seat-off fraction": "{:.2f} +- {:.2f}".format(*hum["seat_off_fraction"]),
             "trunk min [deg]": f"{hum['trunk_min_deg']:+.1f}", "seat-off from": "segmentation (hip rise)"}]
    for name, d in lk["plans"].items():
        rows.append({"plan": name, "trunk at seat-off [deg]": f"{d['trunk_lean_at_seat_off_deg']:+.1f}",
                     "seat-off fraction": f"{d['seat_off_fraction']:.2f}", "trunk min [deg]": f"{d['trunk_min_deg']:+.1f}",
                     **{f"RMSE {k} [deg]": f"{v:.1f}" for k, v in d["rmse_deg"].items()},
                     **{f"RMSE {k} (norm.)": f"{v:.2f}" for k, v in d["rmse_posture_normalised"].items()},
                     "seat-off from": d["seat_off_source"]})
    angles = list(next(iter(lk["plans"].values()))["rmse_deg"])
    cols = (["plan", "trunk at seat-off [deg]", "seat-off fraction", "trunk min [deg]"]
            + [f"RMSE {k} [deg]" for k in angles] + [f"RMSE {k} (norm.)" for k in angles] + ["seat-off from"])
    rows[0] = {c: rows[0].get(c, "") for c in cols}
    w = lk.get("similarity_weight", 0.0)
    parts = [f"<h2>How human is the motion ({hum['trials']} human rises)</h2>",
             "<p>" + (f"The OCP's objective includes the kinematic-similarity term, weight {w:g} ([ocp] "
                      "similarity_weight; the DE baseline minimises the reward KL alone)." if w > 0 else
                      "The OCP minimises the reward KL alone ([ocp] similarity_weight = 0).") + "</p>",
             _table(rows, cols),
             "<p>Angles: ankle (shank from vertical), knee and hip (joint angles), trunk lean from vertical (forward "
             "positive; negative = behind vertical). Each motion from onset to end (5 deg/s rule) on normalised time; "
             "RMSE against the humans' mean profile, in degrees and posture-normalised (angle minus its standing "
             "value, over the humans' range of that angle). Seat-off: a chair-model plan's from its seat force, the "
             "others' from the trunk's largest lean before the hip is half way up (humans/likeness.py).</p>"]
    if (out / "likeness.png").exists():
        cap = "Joint-angle profiles of each plan against the humans' (normalised time, posture-normalised angles)"
        parts.append(f"<figure><img src='likeness.png' alt='{html.escape(cap)}'><figcaption>{html.escape(cap)}"
                     "</figcaption></figure>")
    return parts


def write_report(ctx) -> Path:
    out = ctx.out
    res = ctx.results
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>standup run</title><style>"
             "body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 8px;font-size:90%}"
             "img{max-width:100%;border:1px solid #eee;margin:0.5em 0}.warn{background:#fff3cd;padding:0.6em}"
             "</style></head><body>",
             "<h1>HOAP-3 stand-up by imitation in reward space</h1>",
             f"<p class='warn'>The human demonstrations of this run are <b>{html.escape(res['cohort']['label'])}</b>."
             " The paper's recordings are not public.</p>"]
    checks = res.get("checks", {})
    if checks:
        failed = [k for k, v in checks.items() if not v["passed"]]
        parts.append("<h2>Checks</h2>" + (f"<p class='warn'><b>FAILED: {html.escape(', '.join(failed))}</b> "
                                           "(the command exited 1)</p>" if failed else "<p>All checks passed.</p>"))
        parts.append(_table([{"check": k, "passed": v["passed"], "detail": v["detail"]} for k, v in checks.items()],
                            ["check", "passed", "detail"]))
    comp = res.get("comparison", [])
    parts.append("<h2>OCP vs the paper's method (DE)</h2>")
    parts.append(_table(comp, ["method", "kl", "max_violation", "fine_grid_max_violation", "success", "wall_time_s",
                               "iterations", "evaluations"]))
    parts.append("<p>KL: the " + html.escape(ctx.cfg["ocp"]["kl_variant"]) + " variant of eq. 18 against the "
                 "humans' mean profile, each on its own samples (OCP: collocation points; DE: 1 kHz rollout). "
                 "max_violation: worst constraint violation on those samples (mm of ZMP, N m, deg); fine grid: "
                 "the OCP re-checked 10x finer than its mesh.</p>")
    for name, caption in (("fig5_rewards.png", "Fig. 5: reward profiles, humans (mean, std, each subject), DE, OCP"),
                          ("fig2_zmp.png", "Fig. 2 (robot): ZMP of both trajectories with the sole's limits"),
                          ("fig4_torques.png", "Fig. 4: joint torques with the limits"),
                          ("joint_angles.png", "Joint angles with the limits"),
                          ("fig6_snapshots.png", "Fig. 6: snapshots of the OCP stand-up"),
                          ("animation.gif", "Animation of the OCP stand-up"),
                          ("sil.png", "Software in the loop: the compiled controller on the simulated robot"),
                          ("fig3_human_zmp.png", "Fig. 3: ZMP of one subject's 20 trials"),
                          ("fig2_identification_zmp.png", "Fig. 2: measured vs pendulum ZMP (identification)")):
        if (out / name).exists():
            parts.append(f"<figure><img src='{name}' alt='{html.escape(caption)}'><figcaption>{html.escape(caption)}"
                         "</figcaption></figure>")
    dep = res.get("deployed")
    if dep:
        parts.append("<h2>The deployed plan</h2>")
        parts.append(f"<p>{html.escape(dep['method'])}: {html.escape(dep['message'])}; KL {dep['kl']:.4f}, ZMP margin "
                     f"{dep['zmp_margin_m'] * 1e3:.0f} mm. "
                     + ("The chair model solves a stricter problem than the comparison above (the legs keep their "
                        "posture while the hip is on the seat, the feet's centre of pressure stays in the sole "
                        "throughout), so its KL is higher; it is the plan that stands up in MuJoCo."
                        if dep["method"].startswith("ocp_chair") else "") + "</p>")
    parts += _likeness_section(res.get("likeness"), out)
    parts += _demonstrations_section(res.get("cohort", {}), out)
    if res.get("sil"):
        parts.append("<h2>Software in the loop</h2>")
        parts.append(_table_t({"deployed plan": res["sil"]}, list(res["sil"].keys())))
    mj = res.get("mujoco")
    if mj:
        parts.append("<h2>Physics engine (MuJoCo): feet, sole-plate FSRs, chair; the C controller in the loop</h2>")
        if "skipped" in mj:
            parts.append(f"<p class='warn'>Skipped: {html.escape(mj['skipped'])}.</p>")
        else:
            cols = ["method", "stood_up", "why_not", "seat_off_s", "final_error_deg", "foot_lift_mm", "foot_tip_deg",
                    "zmp_measured_after_seat_off_mm", "torque_peak_Nm", "reward_kl_plan", "reward_kl_measured_model",
                    "reward_kl_measured_sensors"]
            names = {"deployed": "deployed OCP plan", "baseline": "DE baseline"}
            parts.append(_table_t({names.get(k, k): v for k, v in mj.items() if k != "robustness"}, cols))
            if mj.get("robustness"):
                parts.append("<h3>Robustness of the deployed plan (the simulated robot differs from the plan's model)</h3>")
                parts.append(_table([{"case": k, **v} for k, v in mj["robustness"].items()],
                                    ["case", "stood_up", "why_not", "final_error_deg", "foot_tip_deg", "torque_peak_Nm"]))
            parts.append("<p>Reward KL measured: the pendulum's reward of the simulated joint angles (model) and "
                         "the reward of what the robot measures (FSR ZMP, servo torques). Robustness study: "
                         "<code>python bench/bench_sim.py</code> (docs/simulation.md).</p>")
            for name, caption in (("mujoco_deployed.png", "MuJoCo, deployed plan: ZMP planned / measured by the FSRs "
                                   "with the sole's limits (Fig. 2 style), joint angles, torques, seat force"),
                                  ("mujoco_baseline.png", "MuJoCo, DE baseline's trajectory"),
                                  ("mujoco_rewards.png", "Reward profiles planned and measured in MuJoCo (Fig. 5 style)")):
                if (out / name).exists():
                    parts.append(f"<figure><img src='{name}' alt='{html.escape(caption)}'><figcaption>"
                                 f"{html.escape(caption)}</figcaption></figure>")
    ident = res.get("identification", {})
    parts.append("<h2>Pendulum identification</h2>")
    from .runfiles import identification_fit
    ls = identification_fit(ident, ctx.out / "results.json")
    if ls:
        boot = ident.get("bootstrap", {})
        names = ident.get("names") or [k for k in ls if k[:1] in "lmcdI" and k[1:].isdigit()]
        nid = ls.get("not_identified", {})
        iv = ident.get("identifiability", {}).get("intervals", {})

        def said(k):
            if k in iv:
                return ("yes" + (f" ({iv[k]['why']})" if iv[k]["why"] else "")) if iv[k]["identified"] else "no: " + iv[k]["why"]
            return "no: " + str(nid[k]) if k in nid else "yes"
        rows = [{"parameter": k, "value": ls[k], "interval": f"{_fmt(iv[k]['lo'])} .. {_fmt(iv[k]['hi'])} ({iv[k]['method']})"
                 if k in iv else None, "standard error": iv.get(k, {}).get("se"), "bootstrap std": boot.get("std", {}).get(k),
                 "5 %": boot.get("p05", {}).get(k), "95 %": boot.get("p95", {}).get(k), "identified": said(k)}
                for k in names]
        runs = ident.get("runs") or []
        parts.append(f"<p>Model <b>{html.escape(str(ident.get('model', '')))}</b>; reference: "
                     f"{html.escape(str(ident.get('reference', 'Table I')))}"
                     + (f"; {len(runs)} run{'s' if len(runs) > 1 else ''} fitted jointly: "
                        + html.escape(", ".join(f"{r.get('run')} ({r.get('samples')} samples)" for r in runs)) if runs else "")
                     + (f"; prior {html.escape(str(ident['prior']))}" if ident.get("prior") else "") + ".</p>")
        parts.append(_table(rows, ["parameter", "value", "interval", "standard error", "bootstrap std", "5 %", "95 %",
                                   "identified"]))
        if iv:
            parts.append(f"<p>Interval: the range over which the ZMP RMSE rises by at most "
                         f"{100 * ident['identifiability'].get('interval_rise', 0.01):g} % with the other parameters "
                         "re-fitted (linearised; one-sided from a bound; or the exact profile along the weakest "
                         "direction). Standard error: the linearised covariance with the total mass fixed and the "
                         "bounds not held, over the residual's effective sample count. The mass scale is not identified: "
                         f"{html.escape(ident['identifiability']['mass_scale']['why'])}.</p>")
        info = ident["identifiability"]
        parts.append(f"<p>ZMP RMSE {ls['rmse_mm']:.2f} mm ({html.escape(str(ident.get('reference', 'Table I')))} on the same window: "
                     f"{ident.get('reference_rmse_mm', ident.get('table1_rmse_mm')):.2f} mm)."
                     f" Total mass fixed at {ls['total_mass_kg']:.3f} kg: the ZMP does not see the mass scale "
                     f"(smallest singular value {info['singular_values'][-1]:.1e}, direction = mass scaling to "
                     f"{info['scale_direction_cosine']:.6f}). With the scale fixed the condition number is "
                     f"{info['condition_scale_fixed']:.0f}: a 1 % rise of the RMSE allows moves of "
                     f"{info['weak_range_1pct'][0]:+.2f}..{info['weak_range_1pct'][1]:+.2f} in log-parameters along "
                     "the weakest direction.</p>")
        cv = ident.get("cross_validation")
        if cv:
            parts.append(f"<h3>Cross-validation ({html.escape(cv['kind'])}, {html.escape(cv['method'])})</h3>")
            parts.append("<p>ZMP prediction RMSE [mm] of each held-out " + ("run" if cv["kind"] == "leave-one-run-out"
                         else "block (contiguous blocks of one run: not independent runs)") + " by the model fitted on "
                         f"the others, and by {html.escape(cv['reference'])}: {html.escape(cv['verdict'])}.</p>")
            parts.append(_table(cv["rows"], list(cv["rows"][0])))
            if (out / "identification_cv.png").exists():
                cap = "Cross-validation: measured vs predicted ZMP of each held-out " + (
                    "run" if cv["kind"] == "leave-one-run-out" else "block")
                parts.append(f"<figure><img src='identification_cv.png' alt='{html.escape(cap)}'><figcaption>"
                             f"{html.escape(cap)}</figcaption></figure>")
    else:
        parts.append(f"<p>Not identified: {html.escape(str(ident.get('reason', '')))}; the paper's Table I is used.</p>")
    parts.append("<h2>Problem</h2><pre>" + html.escape(json.dumps(res.get("problem", {}), indent=1,
                                                                   default=lambda o: np.asarray(o).tolist())) + "</pre>")
    parts.append("<h2>Provenance</h2><p>Configuration: <a href='config.toml'>config.toml</a>; versions and input "
                 "hash: <a href='versions.json'>versions.json</a>; all numbers: <a href='results.json'>results.json"
                 "</a>.</p></body></html>")
    path = write_atomic(out / "report.html", "\n".join(parts))
    ctx.files["report.html"] = path
    return path
