"""Speed of the demonstrations path (issue: human demonstrations).

    .venv/bin/python bench/bench_humans.py

Generating the built-in cohort (8 x 20 SYNTHETIC trials written as C3D) and processing it (read, fill,
filter, fit, angles, ZMP, torques, rewards, target), and the processing time of one trial.
"""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from humans import COHORT, build_cohort  # noqa: E402
from humans.cohort import process_folder  # noqa: E402
from humans.synthetic import write_synthetic_cohort  # noqa: E402


def main():
    totals = []
    for _ in range(3):
        t0 = time.perf_counter()
        build_cohort()
        totals.append(time.perf_counter() - t0)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_synthetic_cohort(tmp)
        t_write = time.perf_counter() - t0
        per = []
        for subj in COHORT[:2]:
            for f in sorted(Path(tmp).glob(f"{subj.id}_*.c3d"))[:10]:
                one = Path(tmp) / "one"
                one.mkdir(exist_ok=True)
                for old in one.glob("*"):
                    old.unlink()
                (one / f.name).write_bytes(f.read_bytes())
                (one / "subjects.csv").write_text(f"id,mass_kg,height_m\n{subj.id},{subj.mass},{subj.height}\n")
                t0 = time.perf_counter()
                process_folder(one, [subj])
                per.append(time.perf_counter() - t0)
    print(f"generate + process 160 trials: median {statistics.median(totals):.1f} s over 3 (target <= 30 s); "
          f"writing the C3D files alone {t_write:.1f} s")
    print(f"process one trial (read C3D ... reward profile): median {statistics.median(per) * 1e3:.0f} ms over "
          f"{len(per)} (target <= 100 ms)")


if __name__ == "__main__":
    main()
