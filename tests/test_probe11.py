"""Probe 11: the human-recording import against files written the way lab software writes them.

C3D files here are written by an independent minimal writer (``_write_c3d`` below: the C3D user guide's
header, parameter and data layout, Intel byte order; float or int16 storage, residual -1 for invalid
samples, any first frame, analog channels with SCALE / OFFSET / GEN_SCALE, FORCE_PLATFORM groups), not by
``humans.c3d.write_markers``; TRC files are written line by line here.  Ground truth: the SYNTHETIC body
model (``humans.bodymodel``) driven by known pendulum angles, its ground reaction (``synthetic_forces``)
turned into plate channels by hand (force on the plate, moments about the transducer), and onsets by the
paper's rule applied to the TRUE angles.

Cases marked ``xfail(strict=True)`` are findings: each asserts the right behaviour and flips when fixed.
"""
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from humans.anthropometry import COHORT, pendulum_from_subject
from humans.bodymodel import marker_trajectories
from humans.c3d import C3DError, read_markers
from humans.cohort import process_folder, read_trial_file
from humans.markers import load_marker_table
from humans.reader import fit_subject_pendulum, read_subject_rows, sagittal_trial
from humans.synthetic import _rise, _style, lab_markers, synthetic_forces, synthetic_pendulum_trials

ROOT = Path(__file__).resolve().parents[1]
SUBJ = COHORT[0]
PIG = load_marker_table("plugin_gait")


# --- an independent C3D writer ---------------------------------------------------------------------------
def _param(gid: int, name: str, value) -> tuple[bytes, bytes]:
    """One parameter record: (name part, body after the offset pointer)."""
    if isinstance(value, str):
        dtype, dims, data = -1, [len(value)], value.encode()
    elif isinstance(value, list):                                   # a list of strings: char (width, n)
        w = max([1] + [len(s) for s in value])
        dtype, dims, data = -1, [w, len(value)], b"".join(s.ljust(w).encode() for s in value)
    else:
        arr = np.asarray(value)
        dtype = 2 if arr.dtype.kind in "iu" else 4
        data = arr.astype("<i2" if dtype == 2 else "<f4").tobytes(order="F")
        dims = list(arr.shape)
    body = struct.pack("<bb", dtype, len(dims)) + bytes(dims) + data + b"\0"      # + empty description
    return struct.pack("<bb", len(name), gid) + name.encode(), body


def _write_c3d(path, labels, xyz, rate, *, units="mm", scale=-0.1, first_frame=1, resid=None, analog=None,
               ratio=1, analog_scale=None, analog_offset=None, gen_scale=1.0, plates=None, groups=None):
    """``xyz`` (N, K, 3) in ``units``; ``resid`` (N, K), -1 = invalid; ``scale`` < 0: float storage, > 0:
    int16 storage (stored integer * scale = value); ``analog`` (C, K * ratio) as stored (physical = (stored -
    OFFSET) * SCALE * GEN_SCALE); ``plates``: the FORCE_PLATFORM group {name: value}; ``groups``: more groups."""
    xyz = np.asarray(xyz, float)
    n, k, _ = xyz.shape
    resid = np.zeros((n, k)) if resid is None else np.asarray(resid, float)
    nch = 0 if analog is None else analog.shape[0]
    par = {"POINT": {"USED": np.int16(n), "SCALE": np.float32(scale), "RATE": np.float32(rate),
                     "DATA_START": np.int16(0), "FRAMES": np.uint16(k), "LABELS": list(labels),
                     "DESCRIPTIONS": [" "] * n, "UNITS": units},
           "ANALOG": {"USED": np.int16(nch), "RATE": np.float32(rate * ratio), "GEN_SCALE": np.float32(gen_scale)}}
    if nch:
        par["ANALOG"].update({
            "LABELS": [f"Ch{i + 1}" for i in range(nch)], "DESCRIPTIONS": [" "] * nch, "UNITS": ["V"] * nch,
            "SCALE": np.asarray(np.ones(nch) if analog_scale is None else analog_scale, np.float32),
            "OFFSET": np.asarray(np.zeros(nch) if analog_offset is None else analog_offset, np.int16)})
    if plates:
        par["FORCE_PLATFORM"] = plates
    par.update(groups or {})

    def blob(data_start):
        par["POINT"]["DATA_START"] = np.int16(data_start)
        recs = []
        for gi, (g, d) in enumerate(par.items(), start=1):
            recs.append((struct.pack("<bb", len(g), -gi) + g.encode(), b"\0"))
            recs += [_param(gi, name, v) for name, v in d.items()]
        return b"".join(h + struct.pack("<h", 0 if i == len(recs) - 1 else 2 + len(b)) + b
                        for i, (h, b) in enumerate(recs))

    nblocks = (4 + len(blob(0))) // 512 + 1
    params = (struct.pack("<BBBB", 1, 80, nblocks, 84) + blob(2 + nblocks)).ljust(nblocks * 512, b"\0")
    hdr = bytearray(512)
    struct.pack_into("<BBhhHHh", hdr, 0, 2, 0x50, n, nch * ratio, first_frame, (first_frame + k - 1) & 0xFFFF, 10)
    struct.pack_into("<fHhf", hdr, 12, scale, 2 + nblocks, ratio, rate)
    frames = []
    for f in range(k):
        a = None if not nch else analog[:, f * ratio:(f + 1) * ratio].T
        if scale < 0:
            frames.append(np.column_stack([xyz[:, f], resid[:, f]]).astype("<f4").tobytes()
                          + (b"" if a is None else a.astype("<f4").tobytes()))
        else:
            frames.append(np.column_stack([np.round(xyz[:, f] / scale), resid[:, f]]).astype("<i2").tobytes()
                          + (b"" if a is None else np.round(a).astype("<i2").tobytes()))
    data = b"".join(frames)
    Path(path).write_bytes(bytes(hdr) + params + data + b"\0" * ((-len(data)) % 512))
    return Path(path)


# --- ground truth ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def single():
    return synthetic_pendulum_trials(SUBJ.id, 1, np.random.default_rng(7))[0]          # 240 Hz, ~2.8 s


def _at(tr, rate):
    t = np.arange(0, tr.t[-1], 1 / rate)
    return t, np.column_stack([np.interp(t, tr.t, tr.q[:, j]) for j in range(3)])


def _lab(q, up="z", table=PIG):
    lab = lab_markers(marker_trajectories(SUBJ, q, extra=True), up=up, table=table)
    return list(lab), np.stack(list(lab.values()))                                     # labels, (N, K, 3) [m]


def _angle_err_deg(s, t, q, rate):
    qs = np.column_stack([np.interp(t, s.t, s.angles()[:, j]) for j in range(3)])
    sel = slice(int(0.2 * rate), -int(0.2 * rate))
    return float(np.degrees(np.abs(qs[sel] - q[sel]).max()))


def _read(path, table=PIG):
    return sagittal_trial(read_trial_file(path, table), table)


# --- C3D: storage, units, axes, rates, gaps (regression: these real-lab variants read right today) ---------
def test_c3d_with_events_subject_metadata_and_unlabelled_trajectories(tmp_path, single):
    """What Vicon Nexus adds: EVENT (contexts, labels, times [minutes, seconds]), SUBJECTS, PROCESSING
    Bodymass / Height [mm], unlabelled trajectories '*0', '*1' (NaN where lost)."""
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    extra = np.full((2, xyz.shape[1], 3), np.nan)
    extra[0, :40] = 0.5
    groups = {"EVENT": {"USED": np.int16(2), "CONTEXTS": ["General", "General"], "LABELS": ["Seat off", "Standing"],
                        "TIMES": np.array([[0.0, 1.1], [0.0, 2.4]], np.float32).T},
              "SUBJECTS": {"USED": np.int16(1), "NAMES": ["Subject1"]},
              "PROCESSING": {"Bodymass": np.float32(SUBJ.mass), "Height": np.float32(SUBJ.height * 1000)}}
    f = _write_c3d(tmp_path / "P1_01.c3d", labels + ["*0", "*1"], np.concatenate([xyz * 1e3, extra * 1e3]), 100.0,
                   groups=groups)
    md = read_markers(f)
    assert md.meta["mass"] == pytest.approx(SUBJ.mass) and md.meta["height"] == pytest.approx(SUBJ.height * 1000)
    assert _angle_err_deg(sagittal_trial(md, PIG), t, q, 100.0) < 0.05


@pytest.mark.parametrize("units, scale, up, rate, first, gap", [
    ("mm", -0.1, "z", 100.0, 1, None),          # Vicon Nexus: float, mm, z up
    ("m", -1.0, "z", 200.0, 1, None),           # metres
    ("mm", 0.1, "z", 120.0, 1, None),           # int16 storage, positive POINT:SCALE
    ("m", 0.0001, "y", 240.0, 1, None),         # int16 in metres, y up (a Qualisys lab set up for OpenSim)
    ("mm", -0.1, "z", 100.0, 300, "resid"),     # first frame 300; a gap as Vicon writes it: 0,0,0 residual -1
    ("mm", 0.1, "z", 100.0, 1, "resid"),        # the same gap in int16 storage
    ("mm", -0.1, "z", 100.0, 1, "nan"),         # a gap written as NaN
])
def test_c3d_storage_units_axes_rates_and_gaps_give_the_true_angles(tmp_path, single, units, scale, up, rate, first,
                                                                    gap):
    t, q = _at(single, rate)
    labels, xyz = _lab(q, up)
    xyz = xyz * {"mm": 1e3, "m": 1.0}[units]
    resid = np.zeros(xyz.shape[:2])
    j = labels.index("LKNE")
    if gap == "resid":
        xyz[j, 50:55], resid[j, 50:55] = 0.0, -1.0
    elif gap == "nan":
        xyz[j, 50:55] = np.nan
    f = _write_c3d(tmp_path / "P1_01.c3d", labels, xyz, rate, units=units, scale=scale, first_frame=first, resid=resid)
    s = _read(f)
    assert s.meta["vertical"] == up and s.meta["rate_in"] == rate
    tol = 0.05 if scale < 0 else 0.1                          # int16 storage: 0.1 mm / 0.1 mm quantisation
    assert _angle_err_deg(s, t, q, rate) < tol


# --- C3D force plates: centre of pressure against the truth -------------------------------------------------
def _plate(F, P, t, rate, centre, rot, origin, ratio):
    """Six channels (Fx Fy Fz Mx My Mz, force ON the plate [N], moments about the transducer [N mm], plate
    axes) from the reaction on the person ``F`` [N] at ``P`` [m] (lab); the surface centre ``centre`` [mm],
    plate -> lab ``rot``, ``origin`` = FORCE_PLATFORM:ORIGIN (transducer -> surface centre, plate axes, mm)."""
    ta = np.arange(len(t) * ratio) / (rate * ratio)
    Fi = np.column_stack([np.interp(ta, t, F[:, j]) for j in range(3)])
    Pi = np.column_stack([np.interp(ta, t, P[:, j]) for j in range(3)]) * 1e3
    f = (-Fi) @ rot
    p = (Pi - centre) @ rot
    return np.vstack([f.T, np.cross(p + np.asarray(origin), f).T])


def _corners(centre, rot, a=300.0, b=200.0):
    x, y = rot[:, 0], rot[:, 1]              # the C3D convention: x along corner 1 - 2, y along corner 1 - 4
    return np.column_stack([centre + a * x + b * y, centre - a * x + b * y, centre - a * x - b * y,
                            centre + a * x - b * y])


Z_UP = np.eye(3)
Z_DOWN = np.column_stack([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])   # AMTI: the plate's z into the floor


def _plate_file(path, single, rate=100.0, rot=Z_DOWN, origin=(0.5, -0.3, -40.0), ratio=1, two=False, typ=2,
                ascale=None, aoffset=None, gen=1.0, scale=-0.1, emg=0):
    """``emg``: that many other channels (EMG) first, the plates' channels after them in a shuffled order."""
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    side = np.array([0, 0.1, 0])
    feet = [(F / 2, P + side, np.array([100.0, 100.0, 0])), (F / 2, P - side, np.array([100.0, -100.0, 0]))] \
        if two else [(F, P, np.array([100.0, 0.0, 0.0]))]
    phys = np.vstack([_plate(f, p, t, rate, c, rot, origin, ratio) for f, p, c in feet])
    nch = phys.shape[0]
    sc = np.ones(nch) if ascale is None else np.tile(ascale, len(feet))
    off = np.zeros(nch) if aoffset is None else np.tile(aoffset, len(feet))
    stored = phys / (sc[:, None] * gen) + off[:, None]
    chan = np.arange(nch).reshape(len(feet), 6).T + 1
    if emg:
        order = np.random.default_rng(3).permutation(nch)             # stored row r holds plate channel order[r]
        stored, sc, off = stored[order], sc[order], off[order]
        chan = np.argsort(order)[chan - 1] + 1 + emg
        stored = np.vstack([np.random.default_rng(4).normal(0, 1e-3, (emg, stored.shape[1])), stored])
        sc, off = np.concatenate([np.ones(emg), sc]), np.concatenate([np.zeros(emg), off])
    fp = {"USED": np.int16(len(feet)), "TYPE": np.full(len(feet), typ, np.int16), "ZERO": np.array([1, 0], np.int16),
          "CHANNEL": chan.astype(np.int16),
          "CORNERS": np.stack([_corners(c, rot) for _, _, c in feet], axis=2).astype(np.float32),
          "ORIGIN": np.array([origin] * len(feet), np.float32).T}
    if typ == 4:
        fp["CAL_MATRIX"] = np.stack([np.eye(6)] * len(feet), axis=2).astype(np.float32)
    _write_c3d(path, labels, xyz * 1e3, rate, scale=scale, analog=stored, ratio=ratio, analog_scale=sc,
               analog_offset=off, gen_scale=gen, plates=fp)
    return t, F, P


def _cop_err_mm(md, t, P):
    fp = md.forces
    truth = np.column_stack([np.interp(fp.t, t, P[:, j]) for j in range(3)])
    return float(np.nanmax(np.abs(fp.cop - truth)) * 1e3), float(np.mean(np.isfinite(fp.cop[:, 0])))


@pytest.mark.parametrize("kw", [
    dict(rot=Z_UP, origin=(0, 0, 0)),                  # the plain case (this project's own vectorised path)
    dict(rot=Z_DOWN, origin=(0, 0, 0), two=True, ratio=4),     # the plain path: two plates, z down, 4x analog
    dict(rot=Z_DOWN, origin=(0, 0, 0), two=True, emg=8),      # 8 EMG channels first, the plates' shuffled after
    dict(two=True, emg=8),                                    # the same through ezc3d (ORIGIN not 0)
    dict(),                                            # AMTI: z down, the transducer 40 mm below the surface
    dict(ratio=10),                                    # analog at 10x the point rate
    dict(two=True, ratio=5),                           # one foot on each of two plates
    dict(typ=4),                                       # type 4: a calibration matrix
    dict(ascale=[0.05] * 3 + [20.0] * 3, aoffset=[100, 12, 7, 0, 3, 1], scale=0.1),   # int16, scaled, offsets
    dict(ascale=[0.5] * 6, aoffset=[3] * 6, gen=2.0),  # float storage, SCALE, OFFSET, GEN_SCALE
])
def test_force_plates_as_labs_write_them_give_the_true_centre_of_pressure(tmp_path, single, kw):
    t, F, P = _plate_file(tmp_path / "P1_01.c3d", single, **kw)
    err, covered = _cop_err_mm(read_markers(tmp_path / "P1_01.c3d"), t, P)
    assert covered == 1.0 and err < 1.0, err


def _kistler_file(path, single, rot, az0, a=120.0, b=200.0, rate=100.0, centre=(100.0, 0.0, 0.0)):
    """Type 3 (fx12 fx34 fy14 fy23 fz1..fz4, ORIGIN = (a, b, az0)) from the Kistler manual's equations inverted:
    Mx = b (fz1 + fz2 - fz3 - fz4), My = a (-fz1 + fz2 + fz3 - fz4), ax = (Fx az0 - My) / Fz,
    ay = (Fy az0 + Mx) / Fz; az0 the sensor plane to the surface along the plate's z (negative: z down)."""
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    centre = np.array(centre)
    f, p = (-F) @ rot, (P * 1e3 - centre) @ rot
    fx, fy, fz = f.T
    my, mx = fx * az0 - p[:, 0] * fz, p[:, 1] * fz - fy * az0
    A = np.array([[1, 1, 1, 1], [1, 1, -1, -1], [-1, 1, 1, -1], [1, -1, 1, -1]], float)
    fz4 = np.linalg.solve(A, np.vstack([fz, mx / b, my / a, np.zeros_like(fz)]))
    fp = {"USED": np.int16(1), "TYPE": np.array([3], np.int16), "ZERO": np.array([1, 0], np.int16),
          "CHANNEL": (np.arange(8).reshape(8, 1) + 1).astype(np.int16),
          "CORNERS": _corners(centre, rot)[:, :, None].astype(np.float32),
          "ORIGIN": np.array([[a, b, az0]], np.float32).T}
    _write_c3d(path, labels, xyz * 1e3, rate, analog=np.vstack([fx / 2, fx / 2, fy / 2, fy / 2, fz4]), plates=fp)
    return t, F, P


def test_a_kistler_type_3_plate_gives_the_true_centre_of_pressure(tmp_path, single):
    """Type 3 (Kistler: fx12 fx34 fy14 fy23 fz1..fz4, ORIGIN = (a, b, az0)), channels made by the Kistler
    manual's equations inverted here: Mx = b (fz1 + fz2 - fz3 - fz4), My = a (-fz1 + fz2 + fz3 - fz4),
    ax = (Fx az0 - My) / Fz, ay = (Fy az0 + Mx) / Fz."""
    t, F, P = _kistler_file(tmp_path / "P1_01.c3d", single, Z_DOWN, -45.0)
    err, covered = _cop_err_mm(read_markers(tmp_path / "P1_01.c3d"), t, P)
    assert covered == 1.0 and err < 1.0, err


# --- TRC ---------------------------------------------------------------------------------------------------
def _trc(path, single, rate, tfmt="%.6f", sep="\t", units="mm", nl="\n", trailing=True, first=1):
    """A TRC as OpenSim / Cortex write it (names every third column, X1 Y1 Z1 line, a blank line)."""
    t, q = _at(single, rate)
    labels, xyz = _lab(q, "y")
    u = {"mm": 1e3, "cm": 100.0, "m": 1.0}[units]
    k = len(t)
    lines = [sep.join(["PathFileType", "4", "(X/Y/Z)", Path(path).name]),
             sep.join("DataRate CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame "
                      "OrigNumFrames".split()),
             sep.join([f"{rate:.2f}", f"{rate:.2f}", str(k), str(len(labels)), units, f"{rate:.2f}", str(first),
                       str(k)]),
             sep.join(["Frame#", "Time"]) + sep + (sep * 3).join(labels) + (sep * 2 if trailing else ""),
             sep * 2 + sep.join(f"X{i + 1}{sep}Y{i + 1}{sep}Z{i + 1}" for i in range(len(labels))), ""]
    for i in range(k):
        lines.append(sep.join([str(first + i), tfmt % (i / rate)] + [f"{v * u:.4f}" for v in xyz[:, i].ravel()]))
    Path(path).write_bytes((nl.join(lines) + nl).encode())
    return t, q


@pytest.mark.parametrize("rate, kw", [
    (240.0, dict(tfmt="%.5f")),                       # 5 decimals at 240 Hz
    (120.0, dict(tfmt="%g")),                         # OpenSim's default stream precision
    (100.0, dict(tfmt="%.3f", units="cm", nl="\r\n", trailing=False, first=250)),
])
def test_trc_variants_give_the_true_angles(tmp_path, single, rate, kw):
    t, q = _trc(tmp_path / "P1_01.trc", single, rate, **kw)
    assert _angle_err_deg(_read(tmp_path / "P1_01.trc"), t, q, rate) < 0.05


# --- stand-ups: slow, fast, several, none ------------------------------------------------------------------
def _recording(durations, seed, rate=100.0, pre=0.8, rest=0.8):
    """Rises of the given durations [s] (one subject's rise, time-scaled), each but the last followed by the
    same rise played backwards (a sit-down); ``rest`` [s] still between them."""
    rng = np.random.default_rng(seed)
    Td, _, sp = _rise(_style(rng), rng)
    last = len(durations) - 1
    segs = [(kind, T) for i, T in enumerate(durations) for kind in (("up", "down") if i < last else ("up",))]
    t = np.arange(0, pre + sum(T + rest for _, T in segs) + rest, 1 / rate)
    q = np.tile(sp(0.0), (t.size, 1))
    cur, spans = pre, []
    for kind, T in segs:
        sel = t >= cur
        s = np.clip((t[sel] - cur) / T, 0, 1)
        q[sel] = sp(s * Td) if kind == "up" else sp((1 - s) * Td)
        if kind == "up":
            spans.append((cur, cur + T))
        cur += T + rest
    return t, q, spans


def _paper_rule(t, q, spans, thr=np.radians(5.0)):
    """Onset / end of each rise by the paper's rule (fastest link above 5 deg/s) on the TRUE angles."""
    fast = np.max(np.abs(np.gradient(q, t, axis=0)), axis=1) > thr
    out = []
    for a, b in spans:
        idx = np.flatnonzero(fast & (t >= a - 0.05) & (t <= b + 0.05))
        out.append((t[idx[0]], t[idx[-1]]))
    return out


def _session(folder, t, q, name="P1_sts.c3d", rate=100.0):
    folder.mkdir(exist_ok=True)
    labels, xyz = _lab(q)
    _write_c3d(folder / name, labels, xyz * 1e3, rate)
    (folder / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
    return folder


@pytest.mark.parametrize("durations", [[4.5], [5.0], [0.8], [1.0, 3.0, 2.0], [2.0] * 10])
def test_slow_fast_and_repeated_rises_have_the_paper_rules_onsets(tmp_path, durations):
    """A slow (4.5-5 s) and a fast (0.8 s) rise, three of mixed speed, and ten in a 59 s recording: each
    rise found, onset and end within 40 ms of the rule applied to the true angles."""
    t, q, spans = _recording(durations, seed=1)
    res = process_folder(_session(tmp_path / "lab", t, q), table="plugin_gait")
    got = [(r.onset, r.end) for r in res.rises.values()]
    want = _paper_rule(t, q, spans)
    assert len(got) == len(want)
    np.testing.assert_allclose(np.array(got), np.array(want), atol=0.04)


def test_a_trial_without_a_stand_up_exits_2_naming_the_file(tmp_path):
    t, q, _ = _recording([2.0], seed=5)
    lab = _session(tmp_path / "lab", t, np.tile(q[0], (t.size, 1)), name="P1_seated.c3d")      # sits still
    before = {p.name: p.read_bytes() for p in lab.iterdir()}
    p = subprocess.run([sys.executable, "-m", "standup.cli", "demonstrations", "--trials", str(lab), "--markers",
                        "plugin_gait", "--runs", str(tmp_path / "runs")], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "P1_seated.c3d" in p.stderr and "stand-up raises it by at least" in p.stderr
    assert {q.name: q.read_bytes() for q in lab.iterdir()} == before                # nothing of the user's touched


def test_subject_tables_with_extra_columns_another_order_quotes_and_a_trailing_comma(tmp_path):
    for i, text in enumerate(["id,sex,age,mass_kg,height_m,notes\nP1,F,34,68.3,1.79,ok\n",
                              "height_m,id,mass_kg\n1.79,P1,68.3\n",
                              '"id","mass_kg","height_m"\r\n"P1","68.3","1.79"\r\n',
                              "\ufeffid, mass_kg, height_m,\nP1, 68.3, 1.79,\n,,,\n"]):
        p = tmp_path / f"s{i}.csv"
        p.write_bytes(text.encode())
        (ln, s), = read_subject_rows(p)
        assert (s.id, s.mass, s.height) == ("P1", 68.3, 1.79), text


# --- findings ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".c3d", ".trc"])
def test_finding_1_vicon_subject_prefixed_labels_are_matched(tmp_path, single, suffix):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    f = tmp_path / f"P1_01{suffix}"
    if suffix == ".c3d":
        groups = {"SUBJECTS": {"USED": np.int16(1), "NAMES": ["Subject1"], "USES_PREFIXES": np.int16(1),
                               "LABEL_PREFIXES": ["Subject1:"]}}
        _write_c3d(f, [f"Subject1:{lab}" for lab in labels], xyz * 1e3, 100.0, groups=groups)
    else:                                   # the same labels in a TRC converted from the Nexus C3D
        _trc(f, single, 100.0)
        lines = f.read_text().split("\n")
        lines[3] = "\t".join(c if c in ("", "Frame#", "Time") else f"Subject1:{c}" for c in lines[3].split("\t"))
        f.write_text("\n".join(lines))
    assert _angle_err_deg(_read(f), t, q, 100.0) < 0.05


def test_finding_2_zero_coordinates_are_a_gap(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    xyz = xyz * 1e3
    xyz[labels.index("LKNE"), 50:55] = 0.0                                        # residual left at 0
    f = _write_c3d(tmp_path / "P1_01.c3d", labels, xyz, 100.0)
    assert np.isnan(read_markers(f).points["LKNE"][50:55]).all()
    assert _angle_err_deg(_read(f), t, q, 100.0) < 0.05


def test_finding_3_a_negative_analog_offset(tmp_path, single):
    t, F, P = _plate_file(tmp_path / "P1_01.c3d", single, aoffset=[0, 0, -20, 0, 0, 0])
    err, covered = _cop_err_mm(read_markers(tmp_path / "P1_01.c3d"), t, P)
    assert covered == 1.0 and err < 1.0, err


def test_finding_4_the_force_sign_of_a_conformant_plate(tmp_path, single):
    t, F, P = _plate_file(tmp_path / "P1_01.c3d", single)
    fp = read_markers(tmp_path / "P1_01.c3d").forces
    truth = np.column_stack([np.interp(fp.t, t, F[:, j]) for j in range(3)])
    np.testing.assert_allclose(fp.force, truth, atol=1.0)                          # the reaction: +weight up


@pytest.mark.parametrize("rate, tfmt", [(120.0, "%.3f"), (240.0, "%.3f"), (240.0, "%.4f")])
def test_finding_5_trc_time_rounded_to_its_decimals(tmp_path, single, rate, tfmt):
    t, q = _trc(tmp_path / "P1_01.trc", single, rate, tfmt=tfmt)
    assert _angle_err_deg(_read(tmp_path / "P1_01.trc"), t, q, rate) < 0.05


def test_finding_6_a_space_separated_trc_says_tabs(tmp_path, single):
    t, q = _trc(tmp_path / "P1_01.trc", single, 100.0, sep=" ")
    try:                                                  # read right, or refused saying what is wrong
        assert _angle_err_deg(_read(tmp_path / "P1_01.trc"), t, q, 100.0) < 0.05
    except C3DError as exc:
        assert "tab" in str(exc).lower() and "P1_01.trc" in str(exc), str(exc)


def test_finding_7_an_analog_only_c3d_is_a_named_error(tmp_path):
    f = _write_c3d(tmp_path / "P1_fp.c3d", [], np.zeros((0, 200, 3)), 100.0,
                   analog=np.random.default_rng(0).normal(size=(2, 200)))
    with pytest.raises(C3DError, match="P1_fp.c3d"):
        sagittal_trial(read_markers(f), PIG)


def test_finding_8_a_truncated_long_c3d_is_refused(tmp_path):
    k = 40000
    rng = np.random.default_rng(0)
    f = _write_c3d(tmp_path / "long.c3d", ["A", "B"], rng.normal(size=(2, k, 3)), 1000.0)
    assert read_markers(f).n_frames == k
    raw = f.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[:len(raw) // 2])
    with pytest.raises(C3DError, match="truncated"):
        read_markers(cut)


def test_finding_9_upper_case_suffixes_are_trials(tmp_path):
    t, q, _ = _recording([2.0], seed=1)
    lab = _session(tmp_path / "lab", t, q, name="P1_01.c3d")
    t2, q2, _ = _recording([1.5], seed=2)
    labels, xyz = _lab(q2)
    _write_c3d(lab / "P1_02.C3D", labels, xyz * 1e3, 100.0)
    res = process_folder(lab, table="plugin_gait")
    assert sorted(res.trials) == ["P1_01.c3d", "P1_02.C3D"], res.notes


def test_finding_10_decimal_commas_in_a_semicolon_table(tmp_path):
    p = tmp_path / "subjects.csv"
    p.write_text("id;mass_kg;height_m\nP1;68,3;1,79\n")
    (_, s), = read_subject_rows(p)
    assert (s.mass, s.height) == (68.3, 1.79)


def test_finding_11_a_participant_not_facing_a_lab_axis(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    a = np.radians(30.0)
    yaw = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    f = _write_c3d(tmp_path / "P1_01.c3d", labels, xyz @ yaw.T * 1e3, 100.0)
    s = _read(f)
    if any("30 deg" in n for n in s.notes):              # said (the angle named) is acceptable too
        return
    assert _angle_err_deg(s, t, q, 100.0) < 0.5
    np.testing.assert_allclose(fit_subject_pendulum(SUBJ, [s]).l, pendulum_from_subject(SUBJ)["l"], rtol=0.01)


def test_the_target_profile_does_not_depend_on_the_frame_rate(tmp_path):
    """The same three stand-ups recorded at 100, 240 and 1000 Hz: the same onsets, pendulum and target."""
    trs = synthetic_pendulum_trials(SUBJ.id, 3, np.random.default_rng(7))
    res = {}
    for rate in (100.0, 240.0, 1000.0):
        lab = tmp_path / f"r{int(rate)}"
        lab.mkdir()
        for i, tr in enumerate(trs):
            t, q = _at(tr, rate)
            labels, xyz = _lab(q)
            _write_c3d(lab / f"P1_{i}.c3d", labels, xyz * 1e3, rate)
        (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
        res[rate] = process_folder(lab, table="plugin_gait")
    for rate in (100.0, 1000.0):
        np.testing.assert_allclose(res[rate].target.mean, res[240.0].target.mean, atol=2e-3)
        np.testing.assert_allclose(res[rate].pendulums["P1"].l, res[240.0].pendulums["P1"].l, atol=2e-4)


def test_the_zmp_profile_of_a_lab_file_against_an_independent_computation(tmp_path, single):
    """A y-up int16 C3D at 100 Hz through process_folder: the pendulum is the subject's (Dempster masses, the body
    model's lengths), and the ZMP profile matches one computed here from the TRUE angles (point masses at the
    link tips, the ground h below the ankle: x_zmp = sum m (x (z'' + g) - (z + h) x'') / sum m (z'' + g))."""
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q, "y")
    lab = tmp_path / "lab"
    lab.mkdir()
    _write_c3d(lab / "P1_01.c3d", labels, xyz * 1e3, rate, scale=0.1)
    (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
    res = process_folder(lab, table="plugin_gait")
    pend, truth = res.pendulums["P1"], pendulum_from_subject(SUBJ)
    np.testing.assert_allclose(pend.m, truth["m"], rtol=1e-9)
    np.testing.assert_allclose(pend.l, truth["l"], atol=2e-4)
    assert pend.ankle_height == pytest.approx(truth["ankle_height"], abs=2e-4)
    rise, = res.rises.values()
    m, l_, h, g = truth["m"], truth["l"], truth["ankle_height"], 9.80665
    x, z = np.cumsum(l_ * np.sin(single.q), axis=1), np.cumsum(l_ * np.cos(single.q), axis=1)
    xdd, zdd = (np.gradient(np.gradient(v, single.t, axis=0), single.t, axis=0) for v in (x, z))
    zmp = (m * (x * (zdd + g) - (z + h) * xdd)).sum(1) / (m * (zdd + g)).sum(1)
    tp = res.subjects[0].trials[0]
    want = np.interp(tp.s, (single.t - rise.onset) / (rise.end - rise.onset), zmp)
    inner = (tp.s >= 0.05) & (tp.s <= 0.95)           # the ends: the synthetic rise's acceleration steps at rest
    err = np.abs(tp.zmp - want)[inner]
    assert np.ptp(want) > 0.5 and np.median(err) < 1.5e-3 and err.max() < 0.02, (np.median(err), err.max())


def test_finding_12_a_plate_in_a_c3d_in_metres(tmp_path, single):
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    centre = np.array([0.1, 0.0, 0.0])                          # everything in metres, moments in N m
    f, p = -F, P - centre
    fp = {"USED": np.int16(1), "TYPE": np.array([2], np.int16), "ZERO": np.array([1, 0], np.int16),
          "CHANNEL": (np.arange(6).reshape(6, 1) + 1).astype(np.int16),
          "CORNERS": _corners(centre, Z_UP, 0.3, 0.2)[:, :, None].astype(np.float32),
          "ORIGIN": np.zeros((3, 1), np.float32)}
    _write_c3d(tmp_path / "P1_01.c3d", labels, xyz, rate, units="m", scale=-0.001,
               analog=np.vstack([f.T, np.cross(p, f).T]), plates=fp)
    err, covered = _cop_err_mm(read_markers(tmp_path / "P1_01.c3d"), t, P)
    assert covered == 1.0 and err < 1.0, err


def _grf_mot(path, t, force, cop, names):
    """An OpenSim GRF .mot, one foot on each of two plates named by the ``names`` prefixes (OpenSim's
    examples use '', '1_' or 'r_', 'l_'), with the ground torques."""
    cols = ["time"] + [f"{p}ground_force_{a}{b}" for p in names for a in "vp" for b in "xyz"] + \
           [f"{p}ground_torque_{b}" for p in names for b in "xyz"]
    rows = ["\t".join(cols)]
    for i in range(len(t)):
        v = [t[i], *(force[i] / 2), *(cop[i] + [0, 0, 0.1]), *(force[i] / 2), *(cop[i] - [0, 0, 0.1])] + [0.0] * 6
        rows.append("\t".join(f"{x:.6f}" for x in v))
    Path(path).write_text(f"{Path(path).name}\nversion=1\nnRows={len(t)}\nnColumns={len(cols)}\ninDegrees=yes\n"
                          "endheader\n" + "\n".join(rows) + "\n")


def _y_up(v):
    return np.column_stack([v[:, 0], v[:, 2], -v[:, 1]])       # the body model's frame -> OpenSim's (y up)


@pytest.mark.parametrize("names", [
    ("", "1_"),
    ("r_", "l_"),                    # finding 13: OpenSim's examples
    ("R_", "L_"),
])
def test_finding_13_grf_mot_plate_prefixes(tmp_path, single, names):
    t, q = _trc(tmp_path / "P1_01.trc", single, 100.0)
    F, P = synthetic_forces(SUBJ, t, q)
    _grf_mot(tmp_path / "P1_01.mot", t, _y_up(F), _y_up(P), names)
    md = read_trial_file(tmp_path / "P1_01.trc", PIG)
    assert np.nanmax(np.abs(md.forces.cop[:, 0] - P[:, 0])) < 1e-4


def test_finding_14_a_trc_and_its_mot_that_do_not_start_at_zero(tmp_path, single):
    rate, first = 100.0, 21
    lab = tmp_path / "lab"
    lab.mkdir()
    t, q = _trc(lab / "P1_01.trc", single, rate, first=first)
    t0 = (first - 1) / rate
    text = (lab / "P1_01.trc").read_text().splitlines()
    for i in range(6, len(text)):                               # Time on the capture's clock, as exported
        cells = text[i].split("\t")
        cells[1] = f"{t0 + (int(cells[0]) - first) / rate:.6f}"
        text[i] = "\t".join(cells)
    (lab / "P1_01.trc").write_text("\n".join(text) + "\n")
    F, P = synthetic_forces(SUBJ, t, q)
    _grf_mot(lab / "P1_01.mot", t0 + t, _y_up(F), _y_up(P), ("", "1_"))
    (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
    res = process_folder(lab, table="plugin_gait")
    assert res.force_plates["P1_01.trc"].rmse < 0.01, res.notes


def test_finding_15_a_plate_without_its_analog_channels(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    fp = {"USED": np.int16(1), "TYPE": np.array([2], np.int16), "ZERO": np.array([1, 0], np.int16),
          "CHANNEL": (np.arange(6).reshape(6, 1) + 1).astype(np.int16),
          "CORNERS": _corners(np.array([100.0, 0, 0]), Z_UP)[:, :, None].astype(np.float32),
          "ORIGIN": np.zeros((3, 1), np.float32)}
    f = _write_c3d(tmp_path / "P1_01.c3d", labels, xyz * 1e3, 100.0, plates=fp)
    try:                                    # the markers read (the plate said in the notes), or a named error
        md = read_markers(f)
    except C3DError as exc:
        assert "P1_01.c3d" in str(exc) and "channel" in str(exc).lower()
    else:
        assert md.forces is None and _angle_err_deg(sagittal_trial(md, PIG), t, q, 100.0) < 0.05


def test_finding_16_a_c3d_and_its_trc_export_are_one_trial(tmp_path):
    lab = tmp_path / "lab"
    lab.mkdir()
    trs = synthetic_pendulum_trials(SUBJ.id, 2, np.random.default_rng(7))
    for i, tr in enumerate(trs):
        t, q = _at(tr, 100.0)
        labels, xyz = _lab(q)
        _write_c3d(lab / f"P1_0{i}.c3d", labels, xyz * 1e3, 100.0)
    _trc(lab / "P1_00.trc", trs[0], 100.0)                    # the same recording, exported for OpenSim
    (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
    try:                                    # one of the two used (and said), or refused naming both
        res = process_folder(lab, table="plugin_gait")
    except C3DError as exc:
        assert "P1_00.c3d" in str(exc) and "P1_00.trc" in str(exc)
    else:
        assert len(res.trials) == 2 and any("P1_00" in n for n in res.notes), (list(res.trials), res.notes)


@pytest.mark.parametrize("cut", ["late_start", "early_stop"])
def test_finding_17_a_rise_cut_by_the_recording_is_not_a_trial(tmp_path, cut):
    rate = 100.0
    t, q, spans = _recording([2.0, 2.0, 2.0], seed=1, rate=rate)
    k0 = int(round((spans[0][0] + 0.7) * rate))             # 0.7 s into the first rise
    k1 = int(round((spans[2][0] + 1.5) * rate))             # 1.5 s into the last rise (hip above standing)
    q = q[k0:] if cut == "late_start" else q[:k1]
    t = t[:q.shape[0]]
    lab = _session(tmp_path / "lab", t, q)
    try:                                    # the cut rise left out (and said), or the file refused naming it
        res = process_folder(lab, table="plugin_gait")
    except C3DError as exc:
        assert "P1_sts.c3d" in str(exc)
    else:
        assert len(res.rises) == 2, [(r.onset, r.end) for r in res.rises.values()]
        assert any("P1_sts.c3d" in n and ("start" in n or "end" in n) for n in res.notes), res.notes


def test_finding_18_a_label_swap_across_a_gap_is_refused(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    xyz = xyz * 1e3
    knee, ankle = labels.index("LKNE"), labels.index("LANK")
    xyz[knee, 150:] = xyz[ankle, 150:]
    xyz[knee, 147:150] = np.nan
    f = _write_c3d(tmp_path / "P1_01.c3d", labels, xyz, 100.0)
    with pytest.raises(C3DError, match=r"P1_01\.c3d: marker L_KNE jumps"):
        _read(f)


def test_finding_19_unset_file_metadata_does_not_refuse_a_listed_subject(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    lab = tmp_path / "lab"
    lab.mkdir()
    _write_c3d(lab / "P1_01.c3d", labels, xyz * 1e3, 100.0,
               groups={"PROCESSING": {"Bodymass": np.float32(0.0), "Height": np.float32(0.0)}})
    (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
    res = process_folder(lab, table="plugin_gait")
    assert list(res.trials) == ["P1_01.c3d"]
