"""Bad inputs at the command line, classified: named error, traceback, partial output, silent wrong.

    .venv/bin/python bench/bad_inputs.py                  # this checkout
    .venv/bin/python bench/bad_inputs.py --project DIR    # another checkout (e.g. an older commit)

Each case builds its input in a temporary folder, runs ``python -m standup.cli ...`` with the working
directory at the project (so that project's code runs) and classifies the outcome:

- named error: exit 1 or 2, a message starting ``error:`` that names the file, key or argument, no traceback;
- traceback: a Python traceback on stderr;
- partial output: a file or folder left that the command should not have written (``.partial-*``,
  ``*.tmp``, an output of a refused command, ``MUJOCO_LOG.TXT``);
- misleading error: refused, but the message does not name the file or argument at fault;
- silent wrong: exit 0, or exit 1 with a verdict about the robot and no error message, on an input
  that should have been refused (checked first: a silent wrong result with files is counted here).

Configuration values are classified at load (``standup.config.load_config``): "accepted" there means
the value reaches the stages (issue 12: a traceback or a wrong number later).  Prints one row per input
kind and the cases.  Not part of the test run (``tests/test_cli_inputs.py`` and ``tests/test_config.py``
hold the same cases as tests).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]

CONFIG_CASES = {
    "duration_s = inf": "[problem]\nduration_s = inf\n", "reversed duration_bounds_s": "[ocp]\nduration_bounds_s = [6.0, 1.0]\n",
    "NaN duration_bounds_s": "[ocp]\nduration_bounds_s = [nan, 6.0]\n", "max_iter = -5": "[ocp]\nmax_iter = -5\n",
    "tol = -1": "[ocp]\ntol = -1.0\n", "tol = NaN": "[ocp]\ntol = nan\n", "regularisation = -1": "[ocp]\nregularisation = -1.0\n",
    "start_amplitude_deg = inf": "[ocp]\nstart_amplitude_deg = inf\n", "trials = 0": "[cohort]\ntrials = 0\n",
    "NaN servo gains": "[sil]\nservo_kp_Nm_per_rad = [nan, 2000.0, 1200.0]\n", "seed = -1": "[baseline]\nseed = -1\n",
    "bootstrap = -1": "[identification]\nbootstrap = -1\n", "popsize = 0": "[baseline]\npopsize = 0\n",
    "maxiter = -1": "[baseline]\nmaxiter = -1\n", "max_step_deg = NaN": "[export]\nmax_step_deg = nan\n",
    "line_period_ms = 0": "[export]\nline_period_ms = 0\n", "n_intervals = 1e9": "[ocp]\nn_intervals = 1000000000\n",
    "seat_off = 1.5": "[problem]\nseat_off = 1.5\n", "torque_margin = 0": "[problem]\ntorque_margin = 0.0\n",
    "q_start_deg = [nan, 0, 0]": "[problem]\nq_start_deg = [nan, 0.0, 0.0]\n",
}


def classify(proc, leftovers, names=()):
    err = proc.stderr
    if "Traceback" in err:
        return "traceback"
    if proc.returncode == 0 or (proc.returncode == 1 and "error" not in err):
        return "silent wrong"           # accepted, or a verdict about the robot on garbage
    if leftovers:
        return "partial output"
    if proc.returncode in (1, 2) and "error" in err:
        named = all(any(str(a) in err for a in (n if isinstance(n, tuple) else (n,))) for n in names)
        return "named error" if named else "misleading error"
    return "other"


def cli(project, *args, cwd=None, timeout=120):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(project))
    try:
        return subprocess.run([sys.executable, "-m", "standup.cli", *map(str, args)], capture_output=True, text=True,
                              cwd=cwd or project, env=env, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        return subprocess.CompletedProcess(exc.cmd, -9, exc.stdout or "", (exc.stderr or "") + "\n(timed out)")


def left(folder: Path, allowed=()):
    if not folder.exists():
        return []
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.name not in allowed and not p.is_dir() or p.name.startswith(".partial"))


def fake_run(folder: Path, project: Path):
    """A run folder with a minimum-jerk stand-up (what `standup solve` leaves, without the OCP)."""
    folder.mkdir(parents=True)
    q0 = np.radians([27.54066986, -53.31578947, 11.51674641])
    q1 = np.radians([27.68421053, -17.60287081, -0.6794258373])
    t = np.linspace(0, 3.0, 31)
    s = t / 3.0
    b = 10 * s**3 - 15 * s**4 + 6 * s**5
    bd = (30 * s**2 - 60 * s**3 + 30 * s**4) / 3.0
    bdd = (60 * s - 180 * s**2 + 120 * s**3) / 9.0
    np.savez(folder / "trajectory_ocp_trapezoidal.npz", t=t, q=q0 + np.outer(b, q1 - q0), qd=np.outer(bd, q1 - q0),
             qdd=np.outer(bdd, q1 - q0), zmp=np.zeros(t.size))
    params = [9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264]
    (folder / "config.toml").write_text((project / "standup" / "default.toml").read_text())
    (folder / "results.json").write_text(json.dumps({
        "cohort": {"label": "SYNTHETIC"}, "deployed": {"method": "ocp_trapezoidal"},
        "problem": {"params": params, "u_max": [9.0, 9.0, 6.0], "support": [-0.04, 0.068], "seat_off": 0.25}}))
    return folder


def config_rows(project: Path, tmp: Path):
    code = ("import sys; from standup.config import load_config\n"
            "try:\n    load_config(sys.argv[1])\nexcept Exception as e:\n"
            "    print(type(e).__name__ + ': ' + str(e)); sys.exit(2)\nprint('accepted')")
    out = []
    for label, text in CONFIG_CASES.items():
        p = tmp / "c.toml"
        p.write_text(text)
        proc = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, cwd=project,
                              env=dict(os.environ, PYTHONPATH=str(project)))
        key = text.split("\n")[1].split(" =")[0]
        named = proc.returncode == 2 and "ConfigError" in proc.stdout and key in proc.stdout
        out.append(("config value", label, "named error" if named else
                    ("accepted at load" if "accepted" in proc.stdout else "other: " + proc.stdout.strip()[:80])))
    return out


def file_rows(project: Path, tmp: Path):
    rows = []

    def case(kind, label, args, outdir=None, allowed=(), cwd=None, names=()):
        proc = cli(project, *args, cwd=cwd)
        lo = left(outdir, allowed) if outdir is not None else []
        rows.append((kind, label, classify(proc, lo, names), proc.returncode,
                     (proc.stderr.strip().splitlines() or [""])[-1][:110]))

    runs = tmp / "runs"
    afile = tmp / "afile"
    afile.write_text("x")
    binary = tmp / "bin.toml"
    binary.write_bytes(b"\x00\xff\xfe\x89PNG")
    bom = tmp / "bom.toml"
    bom.write_bytes("\ufeff[ocp]\nmax_iter = 50\n".encode())
    syntax = tmp / "syntax.toml"
    syntax.write_text("[ocp]\nmax_iter = = 5\n")
    case("config file", "a folder", ("demonstrations", "--config", tmp, "--runs", runs), runs, names=[tmp])
    case("config file", "binary", ("demonstrations", "--config", binary, "--runs", runs), runs, names=[binary])
    case("config file", "TOML syntax error (line named)", ("demonstrations", "--config", syntax, "--runs", runs), runs,
         names=[syntax, (f"{syntax}:2", "line 2")])
    code = "import sys; from standup.config import load_config; print(load_config(sys.argv[1])['ocp']['max_iter'])"
    r = subprocess.run([sys.executable, "-c", code, str(bom)], capture_output=True, text=True, cwd=project,
                       env=dict(os.environ, PYTHONPATH=str(project)))
    rows.append(("config file", "UTF-8 BOM (should load)", "accepted" if r.stdout.strip() == "50" else
                 ("traceback" if "Traceback" in r.stderr else "refused"), r.returncode, r.stderr.strip()[-110:]))
    case("folder argument", "--trials a file", ("demonstrations", "--trials", afile, "--runs", runs), runs, names=[afile])
    case("folder argument", "--data a file", ("identify", "--data", afile, "--runs", runs), runs, names=[afile])
    case("folder argument", "--runs a file", ("demonstrations", "--runs", afile), None, names=[afile])
    for command in ("report", "export", "simulate"):
        for label, content in (("empty", b""), ("truncated", b'{"problem": {"params": [9.8'), ("a list", b"[1]"),
                               ("binary", b"\x00\x9f\x92")):
            run = fake_run(tmp / f"r-{command}-{label}", project)
            (run / "results.json").write_bytes(content)
            before = set(p.name for p in run.iterdir())
            case("results.json", f"{command}: {label}", (command, run), None, names=["results.json"])
            extra = set(p.name for p in run.iterdir()) - before
            if extra and rows[-1][2] != "traceback":
                rows[-1] = rows[-1][:2] + ("partial output",) + rows[-1][3:]
    for command in ("export", "simulate"):
        for label in ("truncated", "empty", "no q", "q wrong shape", "NaN q", "t not increasing"):
            run = fake_run(tmp / f"n-{command}-{label}", project)
            path = run / "trajectory_ocp_trapezoidal.npz"
            z = dict(np.load(path))
            if label == "truncated":
                path.write_bytes(path.read_bytes()[:300])
            elif label == "empty":
                path.write_bytes(b"")
            else:
                if label == "no q":
                    del z["q"]
                elif label == "q wrong shape":
                    z["q"] = z["q"][:, :2]
                elif label == "NaN q":
                    z["q"][7, 1] = np.nan
                else:
                    z["t"][[5, 6]] = z["t"][[6, 5]]
                np.savez(path, **z)
            case("trajectory .npz", f"{command}: {label}", (command, run, "--out", tmp / f"o-{command}-{label}"),
                 tmp / f"o-{command}-{label}", cwd=tmp, names=["trajectory_ocp_trapezoidal.npz"])
    run = fake_run(tmp / "good", project)
    for period in ("0", "1000000"):
        case("export argument", f"--period-ms {period}", ("export", run, "--out", tmp / f"p{period}", "--period-ms", period),
             tmp / f"p{period}", names=["--period-ms"])
    for i, args in enumerate((("--mass-error", "nan"), ("--mass-error", "-100"), ("--length-error", "inf"))):
        case("simulate argument", " ".join(args), ("simulate", run, "--out", tmp / f"s{i}", *args), tmp / f"s{i}",
             cwd=tmp, names=[args[0]])
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--project", type=Path, default=HERE, help="checkout to run (default: this one)")
    ap.add_argument("--json", type=Path, help="also write the cases to this file")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bad-inputs-") as d:
        tmp = Path(d)
        rows = [r + (None, "") for r in config_rows(args.project, tmp)] + file_rows(args.project, tmp)
        left_in_cwd = (tmp / "MUJOCO_LOG.TXT").exists()
    kinds = {}
    for kind, label, verdict, *_ in rows:
        k = kinds.setdefault(kind, {"cases": 0})
        k["cases"] += 1
        k[verdict] = k.get(verdict, 0) + 1
    print(f"project: {args.project}")
    cols = ["named error", "misleading error", "traceback", "partial output", "silent wrong", "accepted at load"]
    print("| input kind | cases | " + " | ".join(cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for kind, k in kinds.items():
        print(f"| {kind} | {k['cases']} | " + " | ".join(str(k.get(c, 0)) for c in cols) + " |")
    print(f"MUJOCO_LOG.TXT left in the simulate commands' working folder: {left_in_cwd}")
    for r in rows:
        print("  ", " | ".join(str(x) for x in r))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
