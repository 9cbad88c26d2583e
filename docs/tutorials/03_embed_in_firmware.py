"""Tutorial 3: embed the generated C and the controller in a firmware build.

Solves an OCP, writes its trajectory as the controller's checked binary blob, builds
docs/tutorials/firmware (a minimal C main linking generated/fatip3 and hoap3/controller with CMake)
and runs it on the blob.

    python docs/tutorials/03_embed_in_firmware.py [BUILD_DIR]
"""
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hoap3.controller import write_trajectory_blob
from ocp.collocation import OCPConfig, StandupOCP, interpolate_solution
from ocp.problem import hoap3_problem

here = Path(__file__).resolve().parent
build = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tutorial3-"))

s = np.linspace(0, 1, 51)
problem = hoap3_problem(s, 0.2 + 0.6 * (3 * s**2 - 2 * s**3))
res = StandupOCP(OCPConfig(n_intervals=60)).solve(problem, verify=False)
t = np.arange(0, res.duration + 1e-9, 0.001)
q, qd, qdd = interpolate_solution(res.t, res.q, res.qd, res.qdd, "trapezoidal", t)
blob = write_trajectory_blob(build / "trajectory.bin", t, q, qd, qdd, dt=0.001)
print("trajectory blob:", blob, blob.stat().st_size, "bytes")

subprocess.run(["cmake", "-S", str(here / "firmware"), "-B", str(build)], check=True, capture_output=True)
subprocess.run(["cmake", "--build", str(build), "--target", "firmware"], check=True, capture_output=True)
run = subprocess.run([str(build / "firmware"), str(blob)], capture_output=True, text=True)
print(run.stdout.strip())
sys.exit(run.returncode)
