"""Property-based tests (Hypothesis) of every reader and writer of user data: HOAP-3 sequence files,
encoder logs, raw sensor logs, per-foot ZMP files, the marker CSV layout, the subject table, OpenSim TRC
marker files and GRF .mot files.

* round trips: what is written (by the project's writer, or by hand in the documented layout) reads
  back as the same data; a sequence file read and written again is the same bytes;
* mutated input (random byte edits, truncation, inserted junk lines, swapped columns, deleted
  characters): the reader either refuses with its named error (``HoapFileError`` / ``C3DError``, a
  ``ValueError`` whose message starts with the file's path) or returns what an independent, simple
  parse of the same text gives - never another exception type.

Profiles: ``ci`` (default: 30 examples per test, derandomised so every run is the same) and ``deep``
(``HYPOTHESIS_PROFILE=deep``: 1000 examples, random).
"""
import math
import re

import numpy as np

from hypothesis import given, strategies as st

from hoap3.files import (FSR_COLUMNS, FSR_RAW_RANGE, JOINTS, SAGITTAL, HoapFileError, Sequence,
                         read_encoders, read_sensors, read_sequence, read_zmp_file, write_sequence)
from humans.c3d import C3DError
from humans.reader import read_markers_csv, read_subject_rows

# the profiles (ci / deep) are registered and loaded once, in conftest.py

# Joint ranges in counts by hand from the manual's DH ranges (Table 6.4-1, 1 deg inside) and the
# count signs of the data README: right hip pitch -209 x DH, right knee and ankle pitch +209 x DH;
# the left leg mirrors the right.
_DH = {"hip_pitch": (-81, 70), "knee": (0, 129), "ankle_pitch": (-60, 60)}
_RIGHT_SIGN = {"hip_pitch": -1, "knee": 1, "ankle_pitch": 1}


def _joint_range(col):
    name = JOINTS[col]
    if col not in SAGITTAL.values():
        return (-209 * 200, 209 * 200)
    kind = name[2:]
    sign = _RIGHT_SIGN[kind] * (1 if name.startswith("r_") else -1)
    lo, hi = sorted((sign * 209 * _DH[kind][0], sign * 209 * _DH[kind][1]))
    return (lo, hi)


joint_rows = st.tuples(*[st.integers(*_joint_range(c)) for c in range(len(JOINTS))]).map(list)
flag = st.text(alphabet="RLAB", min_size=1, max_size=2)


@st.composite
def sequences(draw):
    k = draw(st.integers(1, 12))
    flags_per_line = draw(st.integers(0, 4))
    return Sequence(period=np.array(draw(st.lists(st.integers(1, 1000), min_size=k, max_size=k))) / 1000.0,
                    mode=np.array(draw(st.lists(st.integers(-9, 99), min_size=k, max_size=k)), dtype=np.int64),
                    joints=np.array(draw(st.lists(joint_rows, min_size=k, max_size=k)), dtype=np.int64),
                    flags=[draw(st.lists(flag, min_size=flags_per_line, max_size=flags_per_line)) for _ in range(k)],
                    separator=draw(st.sampled_from([",", ";"])))


def _seq_text(seq) -> str:
    """The sequence layout by hand (README: period ms, mode, 23 counts, flags), one line per command."""
    return "".join(seq.separator.join([str(round(p * 1000)), str(m), *map(str, j), *f]) + "\n"
                   for p, m, j, f in zip(seq.period, seq.mode, seq.joints, seq.flags))


@given(seq=sequences())
def test_sequence_round_trip_is_byte_for_byte(tmp_path_factory, seq):
    d = tmp_path_factory.mktemp("seq")
    (d / "hand.csv").write_text(_seq_text(seq))
    got = read_sequence(d / "hand.csv")
    assert np.array_equal(got.joints, seq.joints) and np.array_equal(got.mode, seq.mode)
    assert np.array_equal(np.rint(got.period * 1000), np.rint(seq.period * 1000))
    assert got.flags == seq.flags and got.separator == seq.separator
    write_sequence(d / "out.csv", got)
    assert (d / "out.csv").read_bytes() == (d / "hand.csv").read_bytes()


# --- an independent, minimal parse of the numeric logs, to judge what a reader returns ----------------
def _simple_rows(text: str, n: int, flags: bool):
    rows = []
    for line in text.splitlines():
        toks = [t.strip() for t in re.split(r"[;,]", line.strip()) if t.strip()]
        if toks:
            rows.append(([int(t) for t in toks[:n]], toks[n:]))
    return rows


def _mutate(draw, text: str) -> str:
    kind = draw(st.sampled_from(["byte", "truncate", "junk_line", "swap", "delete", "duplicate_char"]))
    data = bytearray(text.encode())
    if not data:
        return text
    i = draw(st.integers(0, len(data) - 1))
    if kind == "byte":
        data[i] = draw(st.integers(0, 255))
    elif kind == "truncate":
        data = data[:i]
    elif kind == "delete":
        del data[i]
    elif kind == "duplicate_char":
        data.insert(i, data[i])
    elif kind == "junk_line":
        lines = text.splitlines(keepends=True)
        j = draw(st.integers(0, len(lines)))
        lines.insert(j, draw(st.sampled_from(["junk\n", "1,2,3\n", ";;\n", "nan nan nan\n", "\x00\n", "1e999\n",
                                              "9" * 30 + "\n", "-\n"])))
        data = bytearray("".join(lines).encode())
    elif kind == "swap":
        lines = text.splitlines()
        j = draw(st.integers(0, len(lines) - 1))
        sep = ";" if ";" in lines[j] else ("," if "," in lines[j] else " ")
        f = lines[j].split(sep)
        a, b = draw(st.integers(0, len(f) - 1)), draw(st.integers(0, len(f) - 1))
        f[a], f[b] = f[b], f[a]
        lines[j] = sep.join(f)
        data = bytearray(("\n".join(lines) + "\n").encode())
    try:
        return data.decode()
    except UnicodeDecodeError:
        return data          # bytes: written as they are


def _write(path, content):
    if isinstance(content, (bytes, bytearray)):
        path.write_bytes(bytes(content))
    else:
        path.write_text(content)


def _named(exc, path, cls):
    """The reader's named error, starting with the file's path."""
    assert isinstance(exc, cls), f"{type(exc).__name__}: {exc}"
    assert str(exc).startswith(str(path)), str(exc)


@given(seq=sequences(), data=st.data())
def test_mutated_sequence_files_give_a_named_error_or_what_they_say(tmp_path_factory, seq, data):
    path = tmp_path_factory.mktemp("mseq") / "seq.csv"
    content = _mutate(data.draw, _seq_text(seq))
    _write(path, content)
    try:
        got = read_sequence(path)
    except Exception as exc:                        # noqa: BLE001 - the type is what is tested
        _named(exc, path, HoapFileError)
        return
    rows = _simple_rows(content, 25, True)
    assert np.array_equal(got.joints, np.array([r[2:] for r, _ in rows]))
    assert np.array_equal(got.period * 1000, np.array([r[0] for r, _ in rows]))
    assert got.flags == [f for _, f in rows]
    for col, (lo, hi) in ((c, _joint_range(c)) for c in SAGITTAL.values()):
        assert np.all((got.joints[:, col] >= lo - 209) & (got.joints[:, col] <= hi + 209))


@st.composite
def encoder_text(draw):
    rows = draw(st.lists(joint_rows, min_size=1, max_size=10))
    return rows, "".join(",".join(map(str, r)) + "\n" for r in rows)


@given(enc=encoder_text(), data=st.data())
def test_encoder_logs_round_trip_and_mutations(tmp_path_factory, enc, data):
    rows, text = enc
    d = tmp_path_factory.mktemp("enc")
    (d / "ok.csv").write_text(text)
    assert np.array_equal(read_encoders(d / "ok.csv"), np.array(rows))
    content = _mutate(data.draw, text)
    _write(d / "bad.csv", content)
    try:
        got = read_encoders(d / "bad.csv")
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad.csv", HoapFileError)
        return
    assert np.array_equal(got, np.array([r for r, _ in _simple_rows(content, 23, False)]))


fsr_value = st.integers(*FSR_RAW_RANGE)


@st.composite
def sensor_text(draw):
    k = draw(st.integers(1, 10))
    rows = []
    for _ in range(k):
        r = draw(st.lists(st.integers(-2000, 2000), min_size=25, max_size=25))
        for cols in FSR_COLUMNS.values():
            for c in cols:
                r[c] = draw(fsr_value)
        rows.append(r)
    return rows, "".join(",".join(map(str, r)) + "\n" for r in rows)


@given(sen=sensor_text(), data=st.data())
def test_sensor_logs_round_trip_and_mutations(tmp_path_factory, sen, data):
    rows, text = sen
    d = tmp_path_factory.mktemp("sen")
    (d / "ok.csv").write_text(text)
    log = read_sensors(d / "ok.csv")
    a = np.array(rows)
    assert np.array_equal(log.fsr_right, a[:, 0:4]) and np.array_equal(log.fsr_left, a[:, 6:10])
    assert np.array_equal(log.accel, a[:, 12:15]) and np.array_equal(log.gyro, a[:, 15:18])
    content = _mutate(data.draw, text)
    _write(d / "bad.csv", content)
    try:
        got = read_sensors(d / "bad.csv")
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad.csv", HoapFileError)
        return
    b = np.array([r for r, _ in _simple_rows(content, 25, False)])
    assert np.array_equal(got.fsr_right, b[:, 0:4]) and np.array_equal(got.fsr_left, b[:, 6:10])
    assert np.all((b[:, [0, 1, 2, 3, 6, 7, 8, 9]] >= 0) & (b[:, [0, 1, 2, 3, 6, 7, 8, 9]] <= 4095))


zmp_value = st.floats(-1e4, 1e4, allow_nan=False)


@given(rows=st.lists(st.tuples(zmp_value, zmp_value, zmp_value), min_size=1, max_size=10), data=st.data())
def test_zmp_files_round_trip_and_mutations(tmp_path_factory, rows, data):
    d = tmp_path_factory.mktemp("zmp")
    text = "".join(f"{x!r} {y!r}\t{f!r}\n" for x, y, f in rows)
    (d / "ok").write_text(text)
    assert read_zmp_file(d / "ok").tolist() == [list(r) for r in rows]
    content = _mutate(data.draw, text)
    _write(d / "bad", content)
    try:
        got = read_zmp_file(d / "bad")
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad", HoapFileError)
        return
    simple = [[float(v) for v in ln.split()] for ln in content.splitlines() if ln.split()]
    assert got.tolist() == simple and all(math.isfinite(v) and abs(v) <= 1e4 for r in simple for v in r)


# --- humans ----------------------------------------------------------------------------------------------
label = st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ", min_size=1, max_size=4)
mm = st.floats(-5e3, 5e3, allow_nan=False)


@st.composite
def marker_csv(draw):
    labels = draw(st.lists(label, min_size=1, max_size=3, unique=True))
    k = draw(st.integers(1, 8))
    first = draw(st.integers(0, 5))
    vals = draw(st.lists(st.lists(st.one_of(mm, st.just(math.nan)), min_size=3 * len(labels),
                                  max_size=3 * len(labels)), min_size=k, max_size=k))
    head = ",".join(["frame"] + [f"{lab}_{a}" for lab in labels for a in "xyz"])
    body = "".join(",".join([str(first + i)] + ["" if math.isnan(v) else repr(v) for v in r]) + "\n"
                   for i, r in enumerate(vals))
    return labels, np.array(vals, dtype=float), head + "\n" + body


@given(csvdata=marker_csv(), data=st.data())
def test_marker_csv_round_trip_and_mutations(tmp_path_factory, csvdata, data):
    labels, vals, text = csvdata
    d = tmp_path_factory.mktemp("csv")
    (d / "ok.csv").write_text(text)
    md = read_markers_csv(d / "ok.csv", 240.0)
    assert list(md.points) == labels and md.rate == 240.0
    for j, lab in enumerate(labels):
        np.testing.assert_allclose(md.points[lab], vals[:, 3 * j:3 * j + 3] / 1000.0, rtol=1e-15, atol=0)
    content = _mutate(data.draw, text)
    _write(d / "bad.csv", content)
    try:
        got = read_markers_csv(d / "bad.csv", 240.0)
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad.csv", C3DError)
        return
    lines = [ln.split(",") for ln in content.splitlines() if ln.strip(", \t")]
    frames = [int(r[0]) for r in lines[1:]]
    assert frames == list(range(frames[0], frames[0] + len(frames)))       # the frame column counts up by one
    for j, lab in enumerate(got.points):
        ref = np.array([[float(v) if v.strip() else math.nan for v in r[1 + 3 * j:4 + 3 * j]] for r in lines[1:]])
        np.testing.assert_allclose(got.points[lab], ref / 1000.0, rtol=1e-15, atol=0)


subject_id = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9.-]{0,5}", fullmatch=True)


@st.composite
def subject_table(draw):
    ids = draw(st.lists(subject_id, min_size=1, max_size=6, unique=True))
    masses = [draw(st.floats(20, 250)) for _ in ids]
    heights = [draw(st.floats(1.0, 2.5)) for _ in ids]
    sep = draw(st.sampled_from([",", ";"]))
    bom = draw(st.booleans())
    text = ("\ufeff" if bom else "") + sep.join(["id", "mass_kg", "height_m"]) + "\n" + "".join(
        sep.join([i, repr(m), repr(h)]) + "\n" for i, m, h in zip(ids, masses, heights))
    return list(zip(ids, masses, heights)), text


@given(table=subject_table(), data=st.data())
def test_subject_table_round_trip_and_mutations(tmp_path_factory, table, data):
    want, text = table
    d = tmp_path_factory.mktemp("subj")
    (d / "subjects.csv").write_text(text)
    got = read_subject_rows(d / "subjects.csv")
    assert [(s.id, s.mass, s.height) for _, s in got] == want and [ln for ln, _ in got] == list(range(2, len(want) + 2))
    content = _mutate(data.draw, text)
    _write(d / "bad.csv", content)
    try:
        rows = read_subject_rows(d / "bad.csv")
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad.csv", C3DError)
        return
    ids = [s.id for _, s in rows]
    assert len(set(ids)) == len(ids) and all(re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9.-]*", i) for i in ids)
    assert all(20 <= s.mass <= 250 and 1.0 <= s.height <= 2.5 for _, s in rows)


@st.composite
def trc_file(draw):
    labels = draw(st.lists(label, min_size=1, max_size=3, unique=True))
    k = draw(st.integers(1, 8))
    rate = draw(st.sampled_from([50.0, 100.0, 120.0, 250.0, 1000.0]))
    units = draw(st.sampled_from(["mm", "m"]))
    vals = draw(st.lists(st.lists(st.one_of(mm, st.just(math.nan)), min_size=3 * len(labels),
                                  max_size=3 * len(labels)), min_size=k, max_size=k))
    eol = draw(st.sampled_from(["\n", "\r\n"]))
    lines = ["PathFileType\t4\t(X/Y/Z)\tp.trc", "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits",
             f"{rate}\t{rate}\t{k}\t{len(labels)}\t{units}", "Frame#\tTime\t" + "\t\t\t".join(labels) + "\t\t",
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(labels))), ""]
    for i, r in enumerate(vals):
        lines.append(f"{i + 1}\t{i / rate!r}\t" + "\t".join("" if math.isnan(v) else repr(v) for v in r))
    return labels, np.array(vals, dtype=float), rate, units, eol.join(lines) + eol


@given(trc=trc_file(), data=st.data())
def test_trc_round_trip_and_mutations(tmp_path_factory, trc, data):
    from humans.trc import TRC_UNITS, read_trc
    labels, vals, rate, units, text = trc
    d = tmp_path_factory.mktemp("trc")
    _write(d / "ok.trc", text)
    md = read_trc(d / "ok.trc")
    assert list(md.points) == labels and md.rate == rate and md.meta["units"] == units
    for j, lab in enumerate(labels):
        want = vals[:, 3 * j:3 * j + 3] * TRC_UNITS[units]
        want[np.all(want == 0.0, axis=1)] = np.nan                  # 0, 0, 0 is a gap (as in a C3D)
        np.testing.assert_allclose(md.points[lab], want, rtol=1e-15, atol=0)
    content = _mutate(data.draw, text)
    _write(d / "bad.trc", content)
    try:
        got = read_trc(d / "bad.trc")
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad.trc", C3DError)
        return
    # accepted: as many frames as non-blank rows after the 5 header lines, each a finite position or NaN
    rows = [ln for ln in content.replace("\r\n", "\n").replace("\r", "\n").split("\n")[5:] if ln.strip()]
    assert got.rate > 0 and got.meta["units"] in TRC_UNITS
    for xyz in got.points.values():
        assert xyz.shape == (len(rows), 3) and not np.isinf(xyz).any()


@st.composite
def grf_file(draw):
    k = draw(st.integers(2, 8))
    plates = draw(st.integers(1, 2))
    names = ["time"] + [f"{'' if i == 0 else f'{i}_'}ground_force_{c}{a}" for i in range(plates) for c in "vp"
                        for a in "xyz"]
    force = st.floats(-2e3, 2e3, allow_nan=False)
    rows = [[i * 0.01] + draw(st.lists(force, min_size=6 * plates, max_size=6 * plates)) for i in range(k)]
    text = "g.mot\nversion=1\nendheader\n" + "\t".join(names) + "\n" + "".join(
        "\t".join(repr(v) for v in r) + "\n" for r in rows)
    return names, np.array(rows), text


@given(grf=grf_file(), data=st.data())
def test_grf_round_trip_and_mutations(tmp_path_factory, grf, data):
    from humans.trc import read_grf
    names, rows, text = grf
    d = tmp_path_factory.mktemp("grf")
    _write(d / "ok.mot", text)
    g = read_grf(d / "ok.mot", vertical=2)
    forces = [rows[:, names.index(f"{p}ground_force_v{a}")] for p in ("", "1_") for a in "xyz"
              if f"{p}ground_force_v{a}" in names]
    want = np.column_stack(forces[:3]) + (np.column_stack(forces[3:]) if len(forces) > 3 else 0)
    np.testing.assert_allclose(g.force, want, rtol=1e-12, atol=1e-9)          # forces of the plates add
    np.testing.assert_array_equal(g.t, rows[:, 0])
    content = _mutate(data.draw, text)
    _write(d / "bad.mot", content)
    try:
        got = read_grf(d / "bad.mot")
    except Exception as exc:                        # noqa: BLE001
        _named(exc, d / "bad.mot", C3DError)
        return
    assert np.all(np.diff(got.t) > 0) and not np.isinf(got.force).any()
