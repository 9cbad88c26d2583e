"""The command line on bad files and arguments: a named error (exit 2), never a traceback, nothing
written; the run folder's records (unique names, versions.json, inputs hash); atomic writes."""
import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import need_module
from standup.cli import main

Q_START = np.radians([27.54066986, -53.31578947, 11.51674641])
Q_END = np.radians([27.68421053, -17.60287081, -0.6794258373])


def fake_run(folder, n=31, duration=3.0):
    """A run folder as `standup solve` leaves it, with a minimum-jerk stand-up instead of an OCP."""
    from derive import pack_params
    from hoap3 import load_robot
    from derive import Model
    SPEC = Model.load().spec  # the default model
    from standup.config import dumps_toml, load_config
    folder.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0.0, duration, n)
    s = t / duration
    b, bd, bdd = 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration, \
        (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = Q_END - Q_START
    q, qd, qdd = Q_START + np.outer(b, d), np.outer(bd, d), np.outer(bdd, d)
    np.savez(folder / "trajectory_ocp_trapezoidal.npz", t=t, q=q, qd=qd, qdd=qdd, zmp=np.zeros(n))
    params = pack_params(SPEC, load_robot().params())
    (folder / "results.json").write_text(json.dumps({
        "cohort": {"label": "SYNTHETIC test"}, "deployed": {"method": "ocp_trapezoidal"},
        "problem": {"params": params.tolist(), "u_max": [9.0, 9.0, 6.0], "support": [-0.04, 0.068],
                    "seat_off": 0.25}}))
    (folder / "config.toml").write_text(dumps_toml(load_config()))
    return folder


def run_cli(capsys, *args):
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_named(rc, err, *names):
    assert rc == 2, err
    assert err.startswith("error: ") or "error:" in err, err
    assert "Traceback" not in err
    for n in names:
        assert str(n) in err, (n, err)


def test_config_trials_data_and_runs_that_are_not_what_they_should_be(tmp_path, capsys):
    runs = tmp_path / "runs"
    binary = tmp_path / "c.toml"
    binary.write_bytes(b"\x00\xff\xfe\x89PNG")
    afile = tmp_path / "afile"
    afile.write_text("x")
    for args, names in (
            (("demonstrations", "--config", tmp_path), (tmp_path, "is a folder")),
            (("demonstrations", "--config", binary), (binary, "not a UTF-8 text file")),
            (("demonstrations", "--trials", afile), ("[cohort] folder", "not a folder")),
            (("demonstrations", "--trials", tmp_path / "none"), ("[cohort] folder", "no such folder")),
            (("identify", "--data", afile), ("--data", "not a folder")),
            (("run", "--data", afile), ("--data", "not a folder")),
            (("demonstrations", "--runs", afile), ("--runs", "not a folder"))):
        rc, out, err = run_cli(capsys, *args, *([] if "--runs" in args else ["--runs", runs]))
        assert_named(rc, err, *names)
        assert "SYNTHETIC" not in out            # refused before the first stage
    assert not runs.exists() or list(runs.iterdir()) == []


def test_a_bad_value_is_refused_before_the_first_stage(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sil]\nservo_kp_Nm_per_rad = [nan, 1.0, 1.0]\n")
    rc, out, err = run_cli(capsys, "run", "--config", cfg, "--runs", tmp_path / "runs")
    assert_named(rc, err, f"{cfg}: [sil] servo_kp_Nm_per_rad", "> 0")
    assert "cohort" not in out and not (tmp_path / "runs").exists()


BAD_RESULTS = {"empty": "", "truncated": '{"problem": {"params": [9.8', "a list": "[1, 2]",
               "binary": b"\x00\x9f\x92\x96"}


@pytest.mark.parametrize("command", ["report", "export", "simulate"])
@pytest.mark.parametrize("kind", list(BAD_RESULTS))
def test_bad_results_json_is_a_named_error(tmp_path, capsys, command, kind):
    if command == "simulate":
        need_module("mujoco", "the optional extra [sim]")
    run = fake_run(tmp_path / "run")
    content = BAD_RESULTS[kind]
    (run / "results.json").write_bytes(content if isinstance(content, bytes) else content.encode())
    before = sorted(p.name for p in run.iterdir())
    rc, out, err = run_cli(capsys, command, run)
    assert_named(rc, err, run / "results.json")
    assert sorted(p.name for p in run.iterdir()) == before        # nothing written


def _bad_npz(path, kind):
    z = dict(np.load(path))
    if kind == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        return
    if kind == "empty":
        path.write_bytes(b"")
        return
    if kind == "no q":
        del z["q"]
    elif kind == "q wrong shape":
        z["q"] = z["q"][:, :2]
    elif kind == "NaN q":
        z["q"][7, 1] = np.nan
    elif kind == "t not increasing":
        z["t"][[5, 6]] = z["t"][[6, 5]]
    np.savez(path, **z)


NPZ_KINDS = ["truncated", "empty", "no q", "q wrong shape", "NaN q", "t not increasing"]


@pytest.mark.parametrize("command", ["export", "simulate"])
@pytest.mark.parametrize("kind", NPZ_KINDS)
def test_bad_trajectory_npz_is_a_named_error(tmp_path, capsys, command, kind):
    if command == "simulate":
        need_module("mujoco", "the optional extra [sim]")
    run = fake_run(tmp_path / "run")
    path = run / "trajectory_ocp_trapezoidal.npz"
    _bad_npz(path, kind)
    rc, out, err = run_cli(capsys, command, run, "--out", tmp_path / "out")
    assert_named(rc, err, path)
    assert not (tmp_path / "out").exists() or list((tmp_path / "out").iterdir()) == []


def test_report_with_a_results_json_lacking_fields(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    (run / "results.json").write_text('{"deployed": 5}')
    rc, out, err = run_cli(capsys, "report", run)
    assert_named(rc, err, run / "results.json", "missing or malformed")
    assert not (run / "report.html").exists()
    rc, out, err = run_cli(capsys, "report", tmp_path / "nowhere")
    assert_named(rc, err, "no such run folder")


def test_export_period_and_trajectory_refusals(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    out = tmp_path / "out"
    for period, text in (("0", "not a finite number in [1, inf]"), ("-2", "not a finite number"),
                         ("1000000", "the period must be at most the movement time"), ("2.5", "not an integer")):
        rc, _, err = run_cli(capsys, "export", run, "--out", out, "--period-ms", period)
        assert rc == 2 and text in err and "Traceback" not in err, (period, err)
        assert not (out / "standup_sequence.csv").exists()
    rc, _, err = run_cli(capsys, "export", run, "--out", out, "--period-ms", 5)
    assert rc == 0, err
    from hoap3.files import read_sequence
    seq = read_sequence(out / "standup_sequence.csv")
    assert np.all(seq.period == 0.005) and len(seq.period) == 601          # 3 s / 5 ms + 1 lines
    assert np.degrees(np.abs(seq.q[-1] - Q_END)).max() < 0.01
    assert sorted(p.name for p in out.iterdir()) == ["standup_sequence.csv", "standup_trajectory.bin"]


def test_simulate_refuses_garbage_arguments(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    for args, text in ((("--mass-error", "nan"), "--mass-error: nan is not a finite number"),
                       (("--mass-error", "-100"), "--mass-error: -100 is not a finite number in [-90, 100]"),
                       (("--length-error", "inf"), "--length-error: inf is not a finite number"),
                       (("--delay-cycles", "0"), "--delay-cycles: 0 is not a finite number in [1, 1000]"),
                       (("--chair-offset-cm", "nan"), "--chair-offset-cm: nan is not a finite number"),
                       (("--seed", "-1"), "--seed: -1 is not a finite number in [0, inf]")):
        rc, _, err = run_cli(capsys, "simulate", run, "--out", tmp_path / "o", *args)
        assert rc == 2 and text in err and "Traceback" not in err, (args, err)
    assert not (tmp_path / "o").exists()


def test_simulate_standup_refuses_garbage_and_leaves_no_mujoco_log(tmp_path, monkeypatch):
    mujoco = need_module("mujoco", "the optional extra [sim]")
    from derive import pack_params
    from hoap3 import load_robot
    from derive import Model
    SPEC = Model.load().spec  # the default model
    from sim.closed_loop import simulate_standup
    p = pack_params(SPEC, load_robot().params())
    t = np.arange(0, 0.201, 0.001)
    q = np.tile(Q_START, (t.size, 1))
    z = np.zeros_like(q)
    args = (p, np.array([9.0, 9.0, 6.0]), (-0.04, 0.068), 0.05)
    bad_q = q.copy()
    bad_q[10, 2] = np.nan
    with pytest.raises(ValueError, match=r"the plan's q is not finite at sample 10 \(t = 0.010 s\)"):
        simulate_standup(t, bad_q, z, z, *args)
    bad_t = t.copy()
    bad_t[50] = bad_t[48]
    with pytest.raises(ValueError, match=r"the plan's time must be finite and increase: t\[50\]"):
        simulate_standup(bad_t, q, z, z, *args)
    plant = p.copy()
    plant[2] = -1.0
    with pytest.raises(ValueError, match="plant_params = .*masses and lengths must be finite and > 0"):
        simulate_standup(t, q, z, z, *args, plant_params=plant)
    # MuJoCo writes MUJOCO_LOG.TXT into the cwd on a warning: make one happen mid-simulation (a NaN
    # state stepped in the re-plan callback) and check it went to the summary instead
    monkeypatch.chdir(tmp_path)
    tiny = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body>"
                                          "</worldbody></mujoco>")

    def replan(q_seated):
        d = mujoco.MjData(tiny)
        d.qpos[:] = np.nan
        mujoco.mj_step(tiny, d)
        return t, q, z, z
    sim = simulate_standup(t, q, z, z, *args, replan=replan, settle_s=0.05)
    assert any("Nan, Inf or huge value in QPOS" in w for w in sim.summary["mujoco_warnings"]), sim.summary
    assert list(tmp_path.iterdir()) == []


# records ----------------------------------------------------------------------------------------------
def test_two_runs_in_the_same_second_get_distinct_folders(tmp_path, monkeypatch):
    from standup import pipeline
    from standup.config import load_config
    monkeypatch.setattr(pipeline.time, "strftime", lambda fmt: "20260101-000000")
    cfg = load_config()
    with pipeline.run_folder(cfg, tmp_path, None, say=lambda *a: None) as a:
        with pipeline.run_folder(cfg, tmp_path, None, say=lambda *a: None) as b:       # at the same time
            assert a.out != b.out
    with pipeline.run_folder(cfg, tmp_path, None, say=lambda *a: None) as c:           # after both
        pass
    digest = pipeline.inputs_hash(cfg, None)[:8]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"20260101-000000-{digest}", f"20260101-000000-{digest}-2", f"20260101-000000-{digest}-3"]
    assert {a.out.name, b.out.name, c.out.name} == set(names)


def test_inputs_hash_sees_one_byte_of_a_trial_file(tmp_path):
    from standup.config import load_config
    from standup.pipeline import inputs_hash
    trials = tmp_path / "trials"
    trials.mkdir()
    (trials / "P1_01.c3d").write_bytes(bytes(range(256)) * 4)
    (trials / "subjects.csv").write_text("id,mass_kg,height_m\nP1,68.3,1.79\n")
    cfg = load_config()
    cfg["cohort"]["folder"] = str(trials)
    h0 = inputs_hash(cfg, None)
    data = bytearray((trials / "P1_01.c3d").read_bytes())
    data[700] ^= 1
    (trials / "P1_01.c3d").write_bytes(bytes(data))
    h1 = inputs_hash(cfg, None)
    (trials / "P1_01.c3d").rename(trials / "P1_02.c3d")
    h2 = inputs_hash(cfg, None)
    assert len({h0, h1, h2}) == 3
    cfg["cohort"]["folder"] = ""
    assert inputs_hash(cfg, None) not in (h0, h1, h2)


class _FakeResult:
    def __init__(self, method):
        self.method, self.success, self.message = method, True, "fake"

    def summary(self):
        return {"method": self.method}


@pytest.mark.parametrize("command", ["demonstrations", "identify", "solve", "baseline", "compare", "run"])
def test_every_stage_folder_has_config_and_versions(tmp_path, capsys, monkeypatch, command):
    """Each command writes its run folder through pipeline.run_folder: config.toml that loads back,
    versions.json with the inputs hash.  The stages themselves are replaced by fakes here (they are
    tested elsewhere); what is checked is the folder each command leaves."""
    from standup import pipeline
    from standup.config import load_config
    from hoap3 import load_robot  # noqa: F401  (import cost outside the timing of the fakes)

    class Cohort:
        target, subjects = None, []
    monkeypatch.setattr(pipeline, "stage_cohort", lambda ctx: Cohort)
    monkeypatch.setattr(pipeline, "stage_identify", lambda ctx: (None, "Table I"))
    monkeypatch.setattr(pipeline, "stage_problem", lambda ctx, target, params, cohort=None: None)
    monkeypatch.setattr(pipeline, "stage_likeness", lambda *a, **k: {})
    monkeypatch.setattr(pipeline, "stage_solve", lambda ctx, problem: _FakeResult("ocp_trapezoidal"))
    monkeypatch.setattr(pipeline, "stage_baseline", lambda ctx, problem, full=False: _FakeResult("de"))
    monkeypatch.setattr(pipeline, "stage_compare", lambda *a, **k: [])
    monkeypatch.setattr("ocp.plots.plot_rewards", lambda path, *a, **k: path.write_bytes(b"png"))

    def fake_main(cfg, runs_dir, say=print, verbose=False, data_dir=None, full_baseline=False):
        with pipeline.run_folder(cfg, runs_dir, None, say, verbose, data_dir) as ctx:
            ctx.save_json("results.json", {})
        return ctx.out
    monkeypatch.setattr(pipeline, "run_main_job", fake_main)
    data = tmp_path / "data"
    data.mkdir()
    rc, out, err = run_cli(capsys, command, "--runs", tmp_path / "runs", "--data", data)
    assert rc == 0, err
    (run,) = list((tmp_path / "runs").iterdir())
    assert not run.name.startswith(".partial")
    v = json.loads((run / "versions.json").read_text())
    assert v["inputs_sha256"] == pipeline.inputs_hash(load_config(), data) and v["data_dir"] == str(data)
    assert {"python", "numpy", "casadi", "sympy", "git_commit"} <= set(v)
    assert load_config(run / "config.toml") == load_config()


# atomic writes ----------------------------------------------------------------------------------------
def _full_disk(*a, **k):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_failing_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    from hoap3 import atomic
    from standup.config import load_config
    from standup.pipeline import RunContext
    from standup.report import write_report
    ctx = RunContext(load_config(), tmp_path, say=lambda *a: None)
    ctx.results = {"cohort": {"label": "SYNTHETIC test"}}
    old = write_report(ctx).read_bytes()
    ctx.results["cohort"]["label"] = "changed"
    monkeypatch.setattr(atomic.os, "fsync", _full_disk)                  # the disk fills while writing
    with pytest.raises(OSError, match="No space left"):
        write_report(ctx)
    assert (tmp_path / "report.html").read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]
    monkeypatch.undo()
    assert b"changed" in write_report(ctx).read_bytes()


def test_export_failing_midway_keeps_the_old_sequence_and_no_temp(tmp_path, monkeypatch):
    from hoap3 import export
    t = np.linspace(0, 3, 31)
    q = Q_START + np.outer(t / 3, Q_END - Q_START)
    path = export.export_sequence(tmp_path / "seq.csv", t, q)
    old = path.read_bytes()

    def half_then_fail(p, seq):
        from pathlib import Path
        Path(p).write_text("2,2,0\n")
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(export, "write_sequence", half_then_fail)
    with pytest.raises(OSError):
        export.export_sequence(tmp_path / "seq.csv", t, q + 0.01)
    assert path.read_bytes() == old and sorted(os.listdir(tmp_path)) == ["seq.csv"]


# --- found by a hostile probe of the merged hardening (each failed before its fix) ---------------------
def test_a_missing_deployed_plan_is_refused_not_replaced_by_another(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    other = run / "trajectory_ocp_trapezoidal.npz"
    other.rename(run / "trajectory_ocp_hermite_simpson.npz")        # results.json still names the trapezoidal one
    for cmd in ("export", "simulate"):
        rc, _, err = run_cli(capsys, cmd, run)
        assert_named(rc, err, "results.json", "'ocp_trapezoidal'", "trajectory_ocp_trapezoidal.npz", "missing")
    assert not (run / "standup_sequence.csv").exists()
    # no plan named and two on disk: which one is meant is not guessed
    res = json.loads((run / "results.json").read_text())
    del res["deployed"]
    (run / "results.json").write_text(json.dumps(res))
    np.savez(run / "trajectory_ocp_chair_trapezoidal.npz", **np.load(run / "trajectory_ocp_hermite_simpson.npz"))
    rc, _, err = run_cli(capsys, "export", run)
    assert_named(rc, err, "2 OCP trajectories", "trajectory_ocp_chair_trapezoidal.npz")


def test_a_failed_export_replaces_neither_file(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    rc, _, err = run_cli(capsys, "export", run)
    assert rc == 0, err
    seq = (run / "standup_sequence.csv").read_bytes()
    (run / "standup_trajectory.bin").unlink()
    (run / "standup_trajectory.bin").mkdir()                       # the blob cannot be written
    rc, _, err = run_cli(capsys, "export", run, "--period-ms", 4)
    assert_named(rc, err, str(run / "standup_trajectory.bin"), "is a folder")
    assert ".tmp" not in err                                        # the user's path, not a temporary one
    assert (run / "standup_sequence.csv").read_bytes() == seq       # not rewritten with 4 ms lines


@pytest.mark.parametrize("bad", ["false", None, 0, 1.5])
def test_a_check_verdict_must_be_a_boolean(tmp_path, capsys, bad):
    run = fake_run(tmp_path / "run")
    res = json.loads((run / "results.json").read_text())
    res["checks"] = {"sil": {"passed": bad, "detail": "x"}}
    (run / "results.json").write_text(json.dumps(res))
    rc, _, err = run_cli(capsys, "report", run)
    assert_named(rc, err, "checks.sil.passed must be true or false")
    assert not (run / "report.html").exists()


def test_config_that_is_a_device_or_too_large_is_refused(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    for path, what in ((Path("/dev/zero"), "not a regular file"), (big, "too large")):
        rc, _, err = run_cli(capsys, "solve", "--config", path)
        assert_named(rc, err, str(path), what)


def test_empty_runs_folder_name_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(capsys, "demonstrations", "--runs", "")
    assert_named(rc, err, "--runs ''")
    assert os.listdir(tmp_path) == []


def test_derive_out_as_a_dangling_symlink_is_refused(tmp_path, capsys):
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "nowhere")
    models = tmp_path / "m.toml"
    models.write_text('[[model]]\nname = "p1"\nn_links = 1\n')
    rc, _, err = run_cli(capsys, "derive", "--models", models, "--out", link)
    assert_named(rc, err, str(link), "missing folder")
    assert not (tmp_path / "nowhere").exists()


def test_report_of_a_folder_without_demonstrations_says_what_it_is(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    res = json.loads((run / "results.json").read_text())
    del res["cohort"]
    res["identification"] = {"used": "table1"}
    (run / "results.json").write_text(json.dumps(res))
    rc, _, err = run_cli(capsys, "report", run)
    assert_named(rc, err, "this is an identify folder")
    assert "malformed" not in err


def test_a_relative_cohort_folder_says_where_it_was_looked_for(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "rel.toml"
    cfg.write_text('[cohort]\nfolder = "base"\n')
    rc, _, err = run_cli(capsys, "demonstrations", "--config", cfg)
    assert_named(rc, err, "[cohort] folder = 'base'", "no such folder", f"working directory {tmp_path}")


def _plan_run(tmp_path, model_name="fatip3", n=101):
    """A run folder by hand: config.toml, results.json and a min-jerk deployed plan of the model's
    postures (what export and simulate read)."""
    from standup.config import dumps_toml, load_config
    cfg = load_config(None)
    run = tmp_path / "run"
    run.mkdir(parents=True)
    (run / "config.toml").write_text(dumps_toml(cfg))
    q0, q1 = np.radians(cfg["problem"]["q_start_deg"]), np.radians(cfg["problem"]["q_end_deg"])
    t = np.linspace(0.0, 3.0, n)
    s = t / 3.0
    b = 10 * s**3 - 15 * s**4 + 6 * s**5
    bd = (30 * s**2 - 60 * s**3 + 30 * s**4) / 3.0
    bdd = (60 * s - 180 * s**2 + 120 * s**3) / 9.0
    q = q0 + (q1 - q0) * b[:, None]
    np.savez(run / "trajectory_ocp_chair_trapezoidal.npz", t=t, q=q, qd=(q1 - q0) * bd[:, None],
             qdd=(q1 - q0) * bdd[:, None], zmp=0 * t)
    from derive import Model
    model = Model.load()
    res = {"deployed": {"method": "ocp_chair_trapezoidal"}, "model": model.describe(),
           "problem": {"model": model_name, "params": [9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264],
                       "u_max": [9.0, 9.0, 6.0], "support": [-0.04, 0.068], "seat_off": 0.25,
                       "q_start_deg": np.degrees(q0).tolist(), "q_end_deg": np.degrees(q1).tolist()}}
    (run / "results.json").write_text(json.dumps(res))
    return run


def test_export_refuses_a_run_whose_files_disagree_on_the_model_or_a_truncated_plan(tmp_path, capsys):
    """The probe's silent wrong exports: a run's config.toml edited to another model (the fatip3 plan
    would be written as a hoap3seg blob over the run's own), results of another model, and a plan cut
    short (it would stop the robot mid-rise) are refused, naming the file; the run's files are kept."""
    run = _plan_run(tmp_path)
    rc, out, err = run_cli(capsys, "export", run, "--out", tmp_path / "ok")
    assert rc == 0, err
    cfg = run / "config.toml"
    cfg.write_text(cfg.read_text().replace('name = "fatip3"', 'name = "hoap3seg"'))
    rc, out, err = run_cli(capsys, "export", run)
    assert_named(rc, err, "results.json", "the plan was made for model 'fatip3', but config.toml names 'hoap3seg'")
    assert not (run / "standup_trajectory.bin").exists()
    cfg.unlink()                                  # no config: results.json names the model; its params must fit
    res = json.loads((run / "results.json").read_text())
    res["problem"]["model"] = "hoap3seg"
    res.pop("model")
    (run / "results.json").write_text(json.dumps(res))
    rc, out, err = run_cli(capsys, "export", run)
    assert_named(rc, err, '"problem" params has 8 values; model hoap3seg takes 17')
    run2 = _plan_run(tmp_path / "b")
    npz = run2 / "trajectory_ocp_chair_trapezoidal.npz"
    z = dict(np.load(npz))
    np.savez(npz, **{k: v[:50] for k, v in z.items()})
    rc, out, err = run_cli(capsys, "export", run2)
    assert_named(rc, err, "trajectory_ocp_chair_trapezoidal.npz", "off the run's standing posture", "truncated")
    assert not (run2 / "standup_sequence.csv").exists()


@pytest.mark.parametrize("kind", ["truncated", "NaN q"])
def test_report_refuses_a_run_folder_whose_plan_file_is_damaged(tmp_path, capsys, kind):
    run = fake_run(tmp_path / "run")
    path = run / "trajectory_ocp_trapezoidal.npz"
    _bad_npz(path, kind)
    rc, out, err = run_cli(capsys, "report", run)
    assert_named(rc, err, path)
    assert not (run / "report.html").exists()


def test_report_refuses_params_of_another_length(tmp_path, capsys):
    run = fake_run(tmp_path / "run")
    res = json.loads((run / "results.json").read_text())
    res["problem"]["params"] = res["problem"]["params"][:-1]
    (run / "results.json").write_text(json.dumps(res))
    rc, out, err = run_cli(capsys, "report", run)
    assert_named(rc, err, run / "results.json", "params has 7 values")
    assert not (run / "report.html").exists()


def test_a_missing_folder_in_a_config_file_names_the_file(tmp_path, capsys):
    """[identification] runs (and any folder key) that does not exist: the error names the config file
    that gave it (probe: it said only 'configuration'), exit 2, no run folder."""
    cfg = tmp_path / "my.toml"
    cfg.write_text('[identification]\nruns = ["/no/such/run"]\n')
    rc, out, err = run_cli(capsys, "run", "--config", cfg, "--runs", tmp_path / "runs")
    assert_named(rc, err, f"{cfg}: [identification] runs = '/no/such/run': no such folder")
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
