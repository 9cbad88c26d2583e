"""The command line: the main job, exit codes and messages a script can rely on."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, assert_png, need_module, need_shared


def standup(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "standup.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def test_main_job_writes_a_complete_run_folder(tmp_path):
    need_shared()
    proc = standup("run", "--runs", tmp_path)
    assert proc.returncode == 0, proc.stderr
    runs = [p for p in tmp_path.iterdir()]
    assert len(runs) == 1 and not runs[0].name.startswith(".partial")
    run = runs[0]
    for name in ("report.html", "results.json", "config.toml", "versions.json", "comparison.csv",
                 "standup_sequence.csv", "animation.gif", "target_profile.csv"):
        assert (run / name).is_file(), name
    report_html = (run / "report.html").read_text()
    for name in ("fig5_rewards.png", "fig2_zmp.png", "fig4_torques.png", "fig6_snapshots.png", "fig3_human_zmp.png",
                 "fig2_identification_zmp.png", "mujoco_deployed.png", "mujoco_baseline.png", "mujoco_rewards.png",
                 "sil.png", "likeness.png", "fig3_cop_vs_zmp.png"):
        assert_png(run / name)
        assert f"<img src='{name}'" in report_html, name
    res = json.loads((run / "results.json").read_text())
    assert all(c["passed"] for c in res["checks"].values()), res["checks"]
    assert f"{res['comparison'][0]['kl']:.4g}" in report_html and "All checks passed." in report_html
    assert res["ocp"]["success"] and res["ocp"]["max_violation"] == 0.0
    assert res["identification"]["used"] == "identified"
    assert res["ocp"]["kl"] <= res["baseline"]["kl"]
    assert set(res["likeness"]["plans"]) == {"ocp_trapezoidal", "de_spline_pd", "ocp_chair_trapezoidal"}
    assert res["likeness"]["plans"]["ocp_chair_trapezoidal"]["seat_off_source"] == "seat force"
    assert "SYNTHETIC" in res["cohort"]["label"] and "SYNTHETIC" in (run / "report.html").read_text()
    assert str(run / "report.html") in proc.stdout
    from hoap3.files import read_sequence
    seq = read_sequence(run / "standup_sequence.csv")
    # the deployed plan is the chair-model OCP: it stands up in MuJoCo; the exported sequence is it
    assert res["deployed"]["method"] == "ocp_chair_trapezoidal" and res["deployed"]["success"]
    assert res["mujoco"]["deployed"]["stood_up"], res["mujoco"]["deployed"]
    rob = res["mujoco"]["robustness"]
    assert len(rob) == 8 and all(r["stood_up"] for r in rob.values()), rob
    assert "Robustness of the deployed plan" in (run / "report.html").read_text()
    assert res["sil"]["success"]
    dep = np.load(run / "trajectory_ocp_chair_trapezoidal.npz")
    k = len(dep["t"]) // 2
    mid = int(round(dep["t"][k] / seq.period[0]))
    assert np.degrees(np.abs(seq.q[mid] - dep["q"][k])).max() < 0.05
    assert np.degrees(np.abs(seq.q[-1] - dep["q"][-1])).max() < 0.01
    sim = standup("simulate", run, "--out", tmp_path / "sim")
    assert sim.returncode == 0 and "STOOD UP" in sim.stdout, sim.stdout + sim.stderr
    assert_png(tmp_path / "sim" / "mujoco_simulate.png")
    assert json.loads((tmp_path / "sim" / "mujoco_simulate.json").read_text())["stood_up"] is True
    sim = standup("simulate", run, "--out", tmp_path / "sim", "--chair-offset-cm", 1, "--replan")
    assert sim.returncode == 0 and "re-planned from the measured seated posture" in sim.stdout, sim.stdout + sim.stderr
    bad = standup("simulate", run, "--chair-offset-cm", 50)
    assert bad.returncode == 2 and "hip cannot reach the seat" in bad.stderr and "Traceback" not in bad.stderr
    report = standup("report", run)
    import re
    again = (run / "report.html").read_text()
    assert report.returncode == 0 and "All checks passed." in again
    assert re.findall(r"<img src='([^']+)'", again) == re.findall(r"<img src='([^']+)'", report_html)
    assert (run / "standup_trajectory.bin").is_file()
    exp = standup("export", run, "--out", tmp_path / "deploy", "--period-ms", 5)
    assert exp.returncode == 0, exp.stderr
    assert read_sequence(tmp_path / "deploy" / "standup_sequence.csv").period[0] == 0.005
    from hoap3.controller import Controller, default_config
    res_p = np.array(res["problem"]["params"])
    Controller((tmp_path / "deploy" / "standup_trajectory.bin").read_bytes(), default_config(res_p), seq.joints[0])


def test_bad_configuration_names_the_key(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[ocp]\nn_interval = 50\n")
    proc = standup("solve", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 2 and "unknown key [ocp] n_interval" in proc.stderr and "Traceback" not in proc.stderr
    cfg.write_text("[ocp]\nn_intervals = 'fifty'\n")
    proc = standup("solve", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 2 and "[ocp] n_intervals = 'fifty': expected int" in proc.stderr
    cfg.write_text("[ocp]\nkl_variant = 'kl'\n")
    proc = standup("solve", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 2 and "choose one of literal, normalised, generalised" in proc.stderr
    cfg.write_text("[ocp]\nstarts = 0\n")
    proc = standup("solve", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 2 and "[ocp] starts = 0: must be in [1, 1000]" in proc.stderr
    # a stage-wise solver with the deployed plan's chair model: refused before any stage, both keys named
    cfg.write_text("[ocp]\nsolver = 'riccati'\n")
    proc = standup("solve", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 2 and "[ocp] solver = 'riccati' takes the default structure only" in proc.stderr
    assert "[deploy] chair_model = true" in proc.stderr and "Traceback" not in proc.stderr


def test_infeasible_main_job_leaves_no_run_folder(tmp_path):
    cfg = tmp_path / "avg.toml"
    cfg.write_text('[robot]\ntorque_limits = "average"\nparameters = "table1"\n[cohort]\ntrials = 3\n')
    proc = standup("run", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 1
    assert "infeasible: holding the seated (start) posture at rest needs knee torque" in proc.stderr
    assert list((tmp_path / "runs").iterdir()) == []


def test_derive_check_passes_and_no_command_is_usage_error():
    assert standup("derive", "--check").returncode == 0
    proc = standup()
    assert proc.returncode == 2 and "usage" in proc.stdout
    for sub in ("derive", "demonstrations", "identify", "solve", "baseline", "compare", "export", "simulate", "run",
                "report"):
        h = standup(sub, "--help")
        assert h.returncode == 0 and "usage: standup " + sub in h.stdout


def test_demonstrations_from_a_folder_and_a_bad_file_leaves_nothing(tmp_path):
    from humans.synthetic import write_synthetic_cohort
    from humans import COHORT
    trials = tmp_path / "trials"
    write_synthetic_cohort(trials, n_trials=2, subjects=COHORT[:2])
    (trials / "subjects.csv").write_text("id,mass_kg,height_m\nP1,68.3,1.79\nP2,60.9,1.68\n")
    ok = standup("demonstrations", "--trials", trials, "--runs", tmp_path / "runs")
    assert ok.returncode == 0, ok.stderr
    (run,) = list((tmp_path / "runs").iterdir())
    assert_png(run / "fig3_human_zmp.png")
    tab = np.loadtxt(run / "target_profile.csv", delimiter=",")
    assert tab.shape[1] == 3 and tab[0, 0] == 0.0 and tab[-1, 0] == 1.0 and np.all((tab[:, 1] > 0) & (tab[:, 1] <= 1))
    data = (trials / "P2_02.c3d").read_bytes()
    (trials / "P2_02.c3d").write_bytes(data[:2000])
    bad = standup("demonstrations", "--trials", trials, "--runs", tmp_path / "runs2")
    assert bad.returncode == 2 and "P2_02.c3d: truncated" in bad.stderr and "Traceback" not in bad.stderr
    assert list((tmp_path / "runs2").iterdir()) == []


# a main job of ~15 s: 2 trials per participant, Table I, one OCP start, no DE, no MuJoCo; SIL on
FAST = ('[cohort]\ntrials = 2\n[identification]\nenabled = false\n[ocp]\nstarts = 1\nn_intervals = 40\n'
        '[baseline]\nenabled = false\n[mujoco]\nenabled = false\n')
STAGES = {"cohort": ("building the SYNTHETIC human cohort", 0.3), "solve": ("solving with Ipopt", 0.0),
          "sil": ("software in the loop:", 1.0)}


def _interrupt_at(tmp_path, stage, sig):
    """Start `standup run`, wait for the log line of ``stage``, send ``sig``; (exit code, stderr, what
    is left in the runs folder)."""
    import signal
    import threading
    import time
    marker, delay = STAGES[stage]
    work = tmp_path / f"{stage}-{sig}"
    work.mkdir()
    (work / "fast.toml").write_text(FAST)
    proc = subprocess.Popen([sys.executable, "-m", "standup.cli", "run", "--config", str(work / "fast.toml"),
                             "--runs", str(work / "runs")], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    watchdog = threading.Timer(120, proc.kill)
    watchdog.start()
    seen = []
    try:
        for line in proc.stdout:
            seen.append(line)
            if marker in line:
                time.sleep(delay)
                proc.send_signal(getattr(signal, sig))
                break
        out, err = proc.communicate(timeout=120)
    finally:
        watchdog.cancel()
    assert any(marker in line for line in seen), "".join(seen) + err
    return proc.returncode, err, sorted(p.name for p in (work / "runs").iterdir())


@pytest.mark.parametrize("stage", list(STAGES))
def test_sigint_and_sigterm_at_every_stage_exit_130_and_leave_no_run_folder(tmp_path, stage):
    """Ctrl-C used to be swallowed in the SIL stage (CasADi calls in a loop) and SIGTERM left a
    .partial folder: each signal, at each stage, now ends with exit 130 and nothing in runs/."""
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as pool:
        for sig, (rc, err, left) in zip(("SIGINT", "SIGTERM"),
                                        pool.map(lambda s: _interrupt_at(tmp_path, stage, s), ("SIGINT", "SIGTERM"))):
            assert rc == 130, (sig, rc, err)
            assert "interrupted: no run folder was left behind" in err and "Traceback" not in err, (sig, err)
            assert left == [], (sig, left)


def test_a_failed_check_exits_1_names_it_and_still_writes_the_run_folder(tmp_path):
    """Servos 100x softer than HOAP-3's: the SIL check fails (tracking fault); the README: a failed
    check exits 1, and the run folder (the result) is written, saying which check failed."""
    cfg = tmp_path / "soft.toml"
    cfg.write_text(FAST + "[sil]\nservo_kp_Nm_per_rad = [20.0, 20.0, 12.0]\n")
    proc = standup("run", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 1, proc.stderr
    assert "FAILED check: sil: " in proc.stderr and "faults: tracking" in proc.stderr
    (run,) = list((tmp_path / "runs").iterdir())
    assert not run.name.startswith(".partial")
    res = json.loads((run / "results.json").read_text())
    assert res["checks"]["sil"]["passed"] is False and res["sil"]["success"] is False
    assert res["checks"]["ocp"]["passed"] and res["checks"]["deployed plan"]["passed"] and res["checks"]["export"]["passed"]
    assert "FAILED: sil" in (run / "report.html").read_text()
    for name in ("config.toml", "versions.json", "standup_sequence.csv", "sil.png", "report.html"):
        assert (run / name).is_file(), name


def test_mujoco_stage_is_skipped_and_said_so_without_the_extra(tmp_path, monkeypatch):
    """With a plain `pip install -e .` (no [sim]) the main job's physics-engine check is skipped,
    the step says how to get it, and the report carries the reason."""
    from standup.config import load_config
    from standup.pipeline import RunContext, stage_mujoco
    monkeypatch.setitem(sys.modules, "mujoco", None)          # `import mujoco` now raises ImportError
    said = []
    ctx = RunContext(load_config(), tmp_path, say=said.append)
    assert stage_mujoco(ctx, None, None) is None
    assert "pip install -e '.[sim]'" in ctx.results["mujoco"]["skipped"]
    assert any("MuJoCo check skipped" in s for s in said)
    from standup.report import write_report
    ctx.results.setdefault("cohort", {"label": "test"})
    html = write_report(ctx).read_text()
    assert "Skipped: the optional package mujoco is not installed" in html


def test_main_job_on_the_second_shipped_model_hoap3seg(tmp_path):
    """The whole chain follows [model] name: hoap3seg (COM offsets and inertias) is identified (its
    masses), planned, exported (its blob names it), software-in-the-loop and MuJoCo checked; export and
    simulate of its run folder use its model, found from the run's config.toml.  Budgets cut for time."""
    need_shared()
    need_module("mujoco")
    cfg = tmp_path / "hoap3seg.toml"
    cfg.write_text('[model]\nname = "hoap3seg"\n[cohort]\ntrials = 3\n[ocp]\nstarts = 2\n[baseline]\nmaxiter = 3\n'
                   '[identification]\nbootstrap = 2\n[mujoco]\nrobustness = false\nbaseline = false\n')
    proc = standup("run", "--config", cfg, "--runs", tmp_path / "runs")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr
    run, = (tmp_path / "runs").iterdir()
    res = json.loads((run / "results.json").read_text())
    from derive import Model
    model = Model.load("hoap3seg")
    assert res["model"]["name"] == "hoap3seg" and res["model"]["hash"] == model.hash
    assert json.loads((run / "versions.json").read_text())["model_hash"] == model.hash
    assert all(c["passed"] for c in res["checks"].values()), res["checks"]
    assert res["problem"]["param_names"] == model.param_names and len(res["problem"]["params"]) == 17
    ident = res["identification"]
    assert ident["used"] == "identified" and ident["model"] == "hoap3seg"
    # masses fitted, the geometry held at the manual's (robot.toml [models.hoap3seg.estimate])
    from hoap3 import load_robot
    p_est = load_robot().model_params(model)
    p = np.array(res["problem"]["params"])
    geometry = [k for k, n in enumerate(model.param_names) if n[0] in "lcdI" or n in ("g", "h")]
    assert np.allclose(p[geometry], p_est[geometry]) and not np.allclose(p, p_est)
    assert abs(sum(model.masses(p)) - sum(model.masses(p_est))) < 1e-6      # the mass scale is held
    assert res["mujoco"]["deployed"]["stood_up"] and res["sil"]["success"]
    assert "hoap3seg" in (run / "report.html").read_text()
    blob = (run / "standup_trajectory.bin").read_bytes()
    from hoap3.controller import load_trajectory_blob
    load_trajectory_blob(blob, 0.001, model=model)                         # its own model accepts it
    with pytest.raises(ValueError):
        load_trajectory_blob(blob, 0.001, model=Model.load("fatip3"))      # fatip3's controller refuses it
    exp = standup("export", run, "--out", tmp_path / "deploy")
    assert exp.returncode == 0 and "model hoap3seg" in exp.stdout, exp.stderr
    assert (tmp_path / "deploy" / "standup_trajectory.bin").read_bytes() == blob
    sim = standup("simulate", run, "--out", tmp_path / "sim", "--mass-error", 5)
    assert sim.returncode == 0 and "STOOD UP" in sim.stdout, sim.stdout + sim.stderr
