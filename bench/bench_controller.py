"""One controller step (measured ZMP, model ZMP and inverse dynamics, watchdogs, commands), timed in C
on the replay of the real run (issue: deploy).  Target: median <= 20 us.

    .venv/bin/python bench/bench_controller.py
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import generated  # noqa: E402
from derive import pack_params  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from hoap3.controller import CONTROLLER_DIR, default_config, trajectory_blob  # noqa: E402
from hoap3.files import read_encoders, read_sensors, read_sequence  # noqa: E402
from hoap3.signals import smooth_derivatives  # noqa: E402
from ocp.problem import SPEC  # noqa: E402


def main():
    d = ROOT.parent / "shared" / "data" / "hoap3"
    seq = read_sequence(d / "identification" / "levantate.csv")
    enc = read_encoders(d / "standup_levantate" / "readsequence.csv")
    sen = read_sensors(d / "standup_levantate" / "readsensors.csv")
    q, qd, qdd = smooth_derivatives(seq.t, seq.q, 0.1, 3)
    p = pack_params(SPEC, load_robot().params())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "traj.bin").write_bytes(trajectory_blob(seq.t, q, qd, qdd, 0.002))
        cfg = default_config(p, period_s=0.002, seat_off_s=0.4)
        (tmp / "cfg.bin").write_bytes(bytes(cfg))
        rows = np.hstack([enc, sen.fsr_right, sen.fsr_left])
        np.savetxt(tmp / "inputs.txt", rows, fmt="%d")
        exe = tmp / "bench"
        subprocess.run(["gcc", *generated.STRICT_CFLAGS, "-O2", f"-I{generated.model_dir('fatip3')}",
                        f"-I{CONTROLLER_DIR}", str(ROOT / "bench/c/bench_controller.c"),
                        str(CONTROLLER_DIR / "standup_controller.c"), *map(str, generated.sources("fatip3")),
                        "-o", str(exe), "-lm"], check=True)
        print(subprocess.run([str(exe), str(tmp / "traj.bin"), str(tmp / "inputs.txt"), str(tmp / "cfg.bin")],
                             capture_output=True, text=True, check=True).stdout.strip())


if __name__ == "__main__":
    main()
