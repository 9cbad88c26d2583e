"""sim/robustness.py: perturbations drawn per run from their own seed, success rates with Wilson and
Clopper-Pearson intervals (checked against their closed forms), the per-link plant, the table, JSON
and figure written atomically, and `standup robustness` on a run folder (its errors named)."""
import json
import math

import numpy as np
import pytest

from conftest import assert_png
from sim.robustness import (Perturbation, RunItem, Study, check_cases, monte_carlo_perturbations, run_seed,
                            study_items, success_rates, write_study)


def _rows(name, k, n, why="fell at 1.00 s; foot tipped"):
    return [{"perturbation": name, "stood_up": i < k, "why_not": "" if i < k else why} for i in range(n)]


def _wilson(k, n, z):
    """The Wilson score interval, written out (Wilson 1927; no continuity correction)."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def test_wilson_intervals_match_the_closed_form():
    z = 1.959963984540054             # the 97.5 % normal quantile (95 % two-sided)
    rows = _rows("a", 7, 10) + _rows("b", 0, 20) + _rows("c", 100, 100)
    rates = success_rates(rows, 0.95, "wilson")
    assert [r["perturbation"] for r in rates] == ["a", "b", "c"]
    for r, (k, n) in zip(rates, [(7, 10), (0, 20), (100, 100)]):
        lo, hi = _wilson(k, n, z)
        assert (r["runs"], r["stood_up"], r["rate"]) == (n, k, k / n)
        assert r["ci_low"] == pytest.approx(lo, abs=1e-9) and r["ci_high"] == pytest.approx(hi, abs=1e-9)
    # 7/10 by hand: centre (0.7 + 0.19207) / 1.38415 = 0.64449, half-width 1.41600 x 0.17493 = 0.24770
    assert rates[0]["ci_low"] == pytest.approx(0.39677, abs=1e-4) and rates[0]["ci_high"] == pytest.approx(0.89222, abs=1e-4)
    assert rates[0]["failures"] == {"fell at # s; foot tipped": 3}


def test_clopper_pearson_bounds_at_zero_and_all_successes():
    """All failed: upper bound 1 - (alpha/2)^(1/n); all stood up: lower bound (alpha/2)^(1/n)."""
    rates = success_rates(_rows("none", 0, 10) + _rows("all", 30, 30), 0.95, "clopper-pearson")
    assert rates[0]["ci_low"] == 0.0 and rates[0]["ci_high"] == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-9)
    assert rates[1]["ci_high"] == 1.0 and rates[1]["ci_low"] == pytest.approx(0.025 ** (1 / 30), rel=1e-9)
    with pytest.raises(ValueError, match="interval 'normal'"):
        success_rates(_rows("a", 1, 2), 0.95, "normal")


def test_perturbation_ranges_are_checked():
    with pytest.raises(ValueError, match="'x' mass = \\(1.1, 0.9\\): finite, low <= high"):
        Perturbation("x", mass=(1.1, 0.9))
    with pytest.raises(ValueError, match="must be > 0"):
        Perturbation("x", length=(0.0, 1.0))
    with pytest.raises(ValueError, match="whole numbers"):
        Perturbation("x", delay_cycles=(1, 2.5))
    with pytest.raises(ValueError, match="must be >= 0"):
        Perturbation("x", fsr_noise=(-1.0, 1.0))
    with pytest.raises(ValueError, match="non-empty"):
        Perturbation(" ")
    with pytest.raises(ValueError, match="must differ"):
        study_items([Perturbation("a"), Perturbation("a")], 4)


def test_draws_depend_on_the_run_seed_only():
    p = Perturbation("all", mass=(0.9, 1.1), length=(0.8, 1.2), per_link=True, delay_cycles=(1, 5),
                     encoder_noise=(1, 5), fsr_noise=(1.0, 5.0), chair_cm=(-1.0, 1.0), foot_mass_kg=(0.6, 2.0))
    a = p.sample(np.random.default_rng([11, 1]), 3)
    assert a == p.sample(np.random.default_rng([11, 1]), 3)
    assert a != p.sample(np.random.default_rng([12, 1]), 3)
    assert all(0.9 <= m <= 1.1 for m in a["mass"]) and len(set(a["mass"])) == 3
    assert 1 <= a["delay_cycles"] <= 5 and isinstance(a["delay_cycles"], int) and -1 <= a["chair_cm"] <= 1
    fixed = Perturbation("f", mass=(1.1, 1.1), delay_cycles=(5, 5)).sample(np.random.default_rng(0), 3)
    assert fixed["mass"] == [1.1, 1.1, 1.1] and fixed["delay_cycles"] == 5 and fixed["encoder_noise"] is None
    # runs spread over the perturbations in turn; a run's seed is its study seed and index, whatever the order
    items = study_items(monte_carlo_perturbations(), 25, seed=4)
    assert len(items) == 25 and items[10].perturbation == items[0].perturbation
    assert items[7].seed == run_seed(4, 7) and len({i.seed for i in items}) == 25
    assert study_items(monte_carlo_perturbations(), 5, seed=5)[0].seed != items[0].seed


def test_per_link_plant_scales_each_links_own_parameters():
    from derive import Model
    from hoap3 import load_robot
    from sim.robustness import _plant
    for name in ("fatip3", "hoap3seg"):
        model = Model.load(name)
        p = load_robot().model_params(model)
        out = _plant(model, p, [1.1, 0.9, 1.0], [1.0, 1.2, 0.8])
        for k, pn in enumerate(model.param_names):
            kind, _, link = pn.partition("_")
            f = {"m": [1.1, 0.9, 1.0], "I": [1.1, 0.9, 1.0], "l": [1.0, 1.2, 0.8], "c": [1.0, 1.2, 0.8],
                 "d": [1.0, 1.2, 0.8]}.get(kind)
            assert out[k] == pytest.approx(p[k] * (f[int(link) - 1] if f else 1.0), rel=1e-15), pn
        assert np.array_equal(_plant(model, p, [1.1] * 3, [0.9] * 3), model.scaled(p, mass=1.1, length=0.9))


def test_check_cases_are_the_main_jobs_eight():
    names = [c.name for c in check_cases()]
    assert names == ["all masses +10 %", "all masses -10 %", "all lengths +10 %", "all lengths -10 %",
                     "command delay 5 cycles", "sensor noise x5", "chair +1 cm, re-planned", "chair -1 cm, re-planned"]
    assert len(check_cases(replan=False)) == 6
    assert not any(p.replan for p in monte_carlo_perturbations(replan=False))


def test_study_files_are_written(tmp_path):
    rows = [dict(r, index=i, seed=i, wall_s=0.1, cpu_s=0.1) for i, r in enumerate(_rows("a", 3, 4) + _rows("b", 0, 2))]
    study = Study(rows, success_rates(rows), 0.95, "wilson", 0, "serial", 1.0, [Perturbation("a"), Perturbation("b")])
    paths = write_study(tmp_path, study)
    lines = paths["csv"].read_text().splitlines()
    assert lines[1] == "perturbation,runs,stood_up,rate,ci_low,ci_high,failures"
    assert lines[2].startswith('"a",4,3,0.7500,') and lines[3].startswith('"b",2,0,0.0000,0.0000,')
    data = json.loads(paths["json"].read_text())
    assert data["runs"] == 6 and len(data["rows"]) == 6 and data["rates"][1]["failures"] == {"fell at # s; foot tipped": 2}
    assert_png(paths["png"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robustness.csv", "robustness.json", "robustness.png"]


# --- standup robustness on a run folder ---------------------------------------------------------------
@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A run folder holding a short plan (0.8 s posture plan, 20 ms points) as the deployed OCP
    trajectory and its results.json problem (no config.toml: no re-plan)."""
    from derive import Model
    from hoap3 import load_robot
    from sim.plans import posture_plan
    run = tmp_path_factory.mktemp("run")
    model, robot = Model.load(), load_robot()
    t, q, qd, qdd = posture_plan(model, t_lean=0.35, duration=0.8, dt=0.02)
    qd[-1] = 0.0
    np.savez(run / "trajectory_ocp_chair_trapezoidal.npz", t=t, q=q, qd=qd, qdd=qdd, zmp=np.zeros_like(t))
    (run / "results.json").write_text(json.dumps({
        "deployed": {"method": "ocp_chair_trapezoidal"},
        "problem": {"model": model.name, "params": robot.model_params(model).tolist(),
                    "u_max": robot.torque_limits(model, "peak").tolist(), "support": list(robot.support),
                    "seat_off": 0.5, "q_end_deg": np.degrees(q[-1]).tolist()}}))
    return run


def test_robustness_command_writes_rates_and_names_a_bad_scheduler(run_folder, tmp_path, capsys, monkeypatch):
    pytest.importorskip("mujoco")
    from standup import cli
    from standup.executor import Executor
    out = tmp_path / "out"
    rc = cli.main(["robustness", str(run_folder), "--runs", "2", "--workers", "1", "--out", str(out), "--interval",
                   "clopper-pearson"])
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "the chair is not re-planned" in text.out and "serial (this process)" in text.out
    data = json.loads((out / "robustness.json").read_text())
    assert data["runs"] == 2 and data["interval"] == "clopper-pearson"
    assert [r["perturbation"] for r in data["rates"]] == [p.name for p in monte_carlo_perturbations(False)[:2]]
    assert_png(out / "robustness.png")
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(Executor, "CONNECT_TIMEOUT_S", 1.0)
    rc = cli.main(["--scheduler", f"tcp://127.0.0.1:{port}", "robustness", str(run_folder), "--runs", "2",
                   "--out", str(tmp_path / "bad")])
    err = capsys.readouterr().err
    assert rc == 2 and f"--scheduler tcp://127.0.0.1:{port}: nothing answers at 127.0.0.1:{port}" in err, err
    assert not (tmp_path / "bad" / "robustness.json").exists()
    # the main job reaches its scheduler before the first stage: refused at once, no run folder
    rc = cli.main(["--scheduler", f"tcp://127.0.0.1:{port}", "run", "--runs", str(tmp_path / "runs")])
    assert rc == 2 and "nothing answers at" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())
    assert cli.main(["robustness", str(tmp_path / "nowhere"), "--runs", "2"]) == 2
    assert "no such run folder" in capsys.readouterr().err
    assert cli.main(["robustness", str(run_folder), "--runs", "0"]) == 2


def test_robustness_refuses_more_workers_than_the_machine_can_use(run_folder, tmp_path, capsys, monkeypatch):
    """`--workers 1000` (or [compute] workers = 1000 in the configuration) is refused before any run
    (exit 2, the limit named; it started one process per run and said "1000 local processes")."""
    from standup import cli, executor
    monkeypatch.setattr(executor, "default_workers", lambda: 2)
    out = tmp_path / "out"
    rc = cli.main(["robustness", str(run_folder), "--runs", "4", "--workers", "1000", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "--workers 1000: more local worker processes than this machine can use (at most 8: 4 per " \
                      "core, 2 cores here" in err, err
    assert "Traceback" not in err and not out.exists()
    cfg = tmp_path / "c.toml"
    cfg.write_text("[compute]\nworkers = 1000\n")
    rc = cli.main(["solve", "--config", str(cfg), "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert rc == 2 and f"{cfg}: [compute] workers = 1000: more local worker processes" in err, err
    assert not (tmp_path / "runs").exists()
