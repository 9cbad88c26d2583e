"""Write the seed corpus of tests/fuzz/generated_fuzz.c into tests/fuzz/corpus/generated/.

    python tests/fuzz/generated_corpus.py

Each seed is one named situation (the decoding is described in generated_fuzz.c): HOAP-3 seated and
rising, a free fall (no contact), and one seed per documented error (m3 = 0, l1 = 0, a negative
mass, NaN / Inf in q, p and the accelerations, a velocity whose square overflows)."""
from __future__ import annotations

import struct
from pathlib import Path

OUT = Path(__file__).resolve().parent / "corpus" / "generated"
HOAP3 = [9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264]        # g, h, m_1..m_3, l_1..l_3
SEATED = [0.48, -0.45, 0.2]                                          # absolute angles [rad]


def raw(q, qd, acc, p) -> bytes:
    """Mode 1: raw little-endian doubles."""
    return b"\x01" + struct.pack(f"<{len(q) + len(qd) + len(acc) + len(p)}d", *q, *qd, *acc, *p)


def scaled(q, qd, acc, p) -> bytes:
    """Mode 0: 2 bytes per value on the target's plausible ranges (values must lie inside them)."""
    ranges = [(-3.2, 3.2)] * 3 + [(-20.0, 20.0)] * 3 + [(-300.0, 300.0)] * 3 + [(0.0, 12.0), (0.0, 0.1)] \
        + [(-0.5, 6.0)] * 6
    out = bytearray(b"\x00")
    for v, (lo, hi) in zip([*q, *qd, *acc, *p], ranges):
        code = max(6, min(65535, round((v - lo) / (hi - lo) * 65535)))
        out += struct.pack("<H", code)
    return bytes(out)


def seeds() -> dict[str, bytes]:
    nan, inf = float("nan"), float("inf")
    still = [0.0, 0.0, 0.0]
    rising = ([0.3, -0.2, 0.1], [0.5, 1.0, -0.8], [2.0, -4.0, 3.0])
    s = {"seated_raw": raw(SEATED, still, still, HOAP3), "seated_scaled": scaled(SEATED, still, still, HOAP3),
         "rising_raw": raw(*rising, HOAP3), "rising_scaled": scaled(*rising, HOAP3),
         "free_fall_raw": raw(SEATED, still, [-200.0] * 3, HOAP3)}
    for name, idx, value in [("m3_zero", 4, 0.0), ("l1_zero", 5, 0.0), ("negative_mass", 2, -0.5),
                             ("p_nan", 3, nan), ("p_inf", 6, inf), ("g_negative", 0, -9.81)]:
        p = list(HOAP3)
        p[idx] = value
        s[f"{name}_raw"] = raw(SEATED, still, still, p)
    s["q_nan_raw"] = raw([nan, 0.0, 0.0], still, still, HOAP3)
    s["qd_inf_raw"] = raw(SEATED, [0.0, -inf, 0.0], still, HOAP3)
    s["acc_nan_raw"] = raw(SEATED, still, [0.0, 0.0, nan], HOAP3)
    s["qd_overflow_raw"] = raw(SEATED, [1e200, 0.0, 0.0], still, HOAP3)
    s["short_input"] = b"\x01\x00\x00"
    return s


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, data in seeds().items():
        (OUT / name).write_bytes(data)
    print(f"wrote {len(seeds())} seeds to {OUT}")


if __name__ == "__main__":
    main()
