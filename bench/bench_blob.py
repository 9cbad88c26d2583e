"""The trajectory blob's cost in Python and in the C loader: ``trajectory_blob`` of a plan (resampling,
packing, checksum), its checksum alone (zlib's CRC-32, format 4), the byte-serial FNV-1a of format 3
in pure Python over the same bytes (what the checksum cost before), and ``load_trajectory_blob`` (the
C ``sc_load_trajectory`` through ctypes).  Medians of ``--repeats`` in one run.

    .venv/bin/python bench/bench_blob.py [--seconds 3.0] [--repeats 9]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hoap3.controller import blob_checksum, load_trajectory_blob, trajectory_blob  # noqa: E402


def fnv1a_python(data: bytes, h: int = 2166136261) -> int:
    """Format 3's checksum as hoap3/controller.py computed it (the reference of the former cost)."""
    for b in data:
        h = ((h ^ b) * 16777619) & 0xFFFFFFFF
    return h


def median_ms(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="plan duration [s], sampled at 1 kHz")
    ap.add_argument("--repeats", type=int, default=9)
    a = ap.parse_args(argv)
    t = np.linspace(0.0, a.seconds, 301)
    q = np.column_stack([0.48 - 0.4 * t / a.seconds, -0.93 + 0.9 * t / a.seconds, 0.2 - 0.2 * t / a.seconds])
    blob = trajectory_blob(t, q, 0 * q, 0 * q, 0.001)
    load_trajectory_blob(blob, 0.001)                     # builds / loads the controller library once
    rows = {"trajectory_blob (all of it)": lambda: trajectory_blob(t, q, 0 * q, 0 * q, 0.001),
            "blob_checksum (CRC-32, zlib)": lambda: blob_checksum(blob),
            "FNV-1a in pure Python (format 3)": lambda: fnv1a_python(blob[64:], fnv1a_python(blob[:60])),
            "load_trajectory_blob (C, ctypes)": lambda: load_trajectory_blob(blob, 0.001)}
    print(f"a {a.seconds:g} s plan at 1 kHz: {len(blob)} bytes; medians of {a.repeats}")
    res = {k: median_ms(f, a.repeats) for k, f in rows.items()}
    for k, v in res.items():
        print(f"  {k:36s} {v:8.3f} ms")
    print(f"  FNV-1a in Python / CRC-32: {res['FNV-1a in pure Python (format 3)'] / res['blob_checksum (CRC-32, zlib)']:.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
