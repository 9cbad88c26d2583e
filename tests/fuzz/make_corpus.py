"""Write the seed corpus of the fuzz targets (tests/fuzz/corpus/<target>/): a few valid inputs and one
of each kind of refusal, so that libFuzzer starts from every branch of the loaders.  Re-run after a
change of the blob format or of fuzz_step.c's input layout:

    .venv/bin/python tests/fuzz/make_corpus.py
    .venv/bin/python tests/fuzz/make_corpus.py --model chain4 --root DIR --out WORK/corpus
                                          # another model's blob seeds (tests/fuzz/run.sh does this)
"""
from __future__ import annotations

import argparse
import struct
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from derive import Model, pack_params  # noqa: E402
from hoap3 import load_robot  # noqa: E402
from hoap3.controller import blob_checksum, default_config, trajectory_blob  # noqa: E402
from derive import Model  # noqa: E402
SPEC = Model.load().spec  # the default model

HASH = "0123456789abcdef" + "0" * 48


def reseal(b: bytearray) -> bytes:
    struct.pack_into("<I", b, 60, blob_checksum(b))
    return bytes(b)


def blobs(model=None) -> dict:
    t = np.arange(4) * 0.001
    q = np.column_stack([np.full(4, 0.48), np.linspace(-0.93, -0.9, 4), np.linspace(0.2, 0.19, 4)])
    n = 3 if model is None else model.n
    q = np.column_stack([q] + [q[:, 2:3] + 0.05] * (n - 3))
    good = trajectory_blob(t, q, 0 * q, 0 * q, 0.001, model=model, model_hash=HASH)
    good2 = trajectory_blob(np.arange(3) * 0.002, q[:3], q[:3], q[:3], 0.002, model=model, model_hash=HASH)
    out = {"valid_1ms": good, "valid_2ms": good2, "truncated": good[:-5], "header_only": good[:64]}
    for name, fmt, at, v in [("dt_wrong", "<d", 16, 1e-300), ("count_big", "<I", 8, 9), ("count_one", "<I", 8, 1),
                             ("magic_v1", "8s", 0, b"SUTRAJ01"), ("nan_sample", "<d", 64 + 8, float("nan")),
                             ("reserved", "<B", 50, 7), ("sample_size", "<I", 12, 80), ("nq_other", "<I", 44, n + 1)]:
        b = bytearray(good)
        struct.pack_into(fmt, b, at, v)
        out[name] = reseal(b)
    b = bytearray(good)
    b[70] ^= 1
    out["checksum"] = bytes(b)
    return out


def steps(n: int, seed: int, flags=0) -> bytes:
    rng = np.random.default_rng(seed)
    out = b""
    for k in range(n):
        off = rng.integers(-1, 2, 23).astype(np.int8).tobytes()
        raw = np.array([400, 410, 420, 430, 380, 390, 400, 410]) + rng.integers(-3, 4, 8)
        out += off + raw.astype("<u2").tobytes() + bytes([flags if k == n - 1 else 0])
    return out


def step_inputs() -> dict:
    p = pack_params(SPEC, load_robot().params())
    cfg = bytes(default_config(p, period_s=0.001))
    samples = np.tile([0.48, -0.93, 0.2, 0, 0, 0, 0, 0, 0], (3, 1)).astype("<f8").tobytes()
    hold = np.zeros(23, dtype="<i4")
    hold[[2, 3, 4, 12, 13, 14]] = [13550, 16899, -5756, -13550, -16899, 5756]
    return {
        "valid_run": bytes([0, 10]) + bytes(36) + steps(60, 1),
        "sensor_nan": bytes([0, 3]) + bytes(15) + steps(20, 2, flags=1 | 32),
        "encoder_extreme": bytes([0, 3]) + bytes(15) + steps(20, 3, flags=2 | 128),
        "overrides": bytes([2]) + b"".join(bytes([i]) + struct.pack("<d", v)
                                           for i, v in [(7, 0.25), (11, 0.02), (13, 0.0), (22, 0.0)])
        + bytes([5]) + bytes(21) + steps(40, 4),
        "override_nan": bytes([2]) + b"".join(bytes([i]) + struct.pack("<d", float("nan")) for i in (12, 3, 19, 0))
        + bytes([1]) + bytes(9) + steps(3, 5),
        "raw_config": bytes([1]) + cfg + bytes([1]) + bytes(9) + steps(30, 6),
        "raw_samples_hold": bytes([4 | 8, 1]) + samples + hold.tobytes() + steps(30, 7),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", help="blob seeds for this generated model (default: the default model's, and "
                                    "the step seeds)")
    ap.add_argument("--root", help="the folder the model was generated into (default: generated/)")
    ap.add_argument("--out", type=Path, default=HERE / "corpus", help="corpus folder (default: tests/fuzz/corpus)")
    a = ap.parse_args(argv)
    if a.model:
        todo = (("blob", blobs(Model.load(a.model, root=a.root))),)
    else:
        todo = (("blob", blobs()), ("step", step_inputs()))
    for target, items in todo:
        d = a.out / target
        d.mkdir(parents=True, exist_ok=True)
        for name, data in items.items():
            (d / name).write_bytes(data)
        print(f"{d}: {len(items)} inputs")


if __name__ == "__main__":
    main()
