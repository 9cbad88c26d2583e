"""Human demonstrations: the reading path on C3D files, its round trip, bad files, and realism."""
import numpy as np
import pytest

from hoap3.signals import smooth_derivatives
from humans import COHORT
from humans.anthropometry import pendulum_from_subject
from humans.bodymodel import marker_trajectories
from humans.c3d import C3DError, read_markers, write_markers
from humans.cohort import detect_onset_end, process_folder
from humans.markers import MARKERS
from humans.profiles import trial_dynamics
from humans.reader import read_markers_csv, sagittal_trial
from humans.synthetic import synthetic_pendulum_trials, write_synthetic_cohort


@pytest.fixture(scope="module")
def cohort(default_cohort):
    return default_cohort


@pytest.fixture
def one_trial(tmp_path, rng):
    subj = COHORT[0]
    tr = synthetic_pendulum_trials(subj.id, 1, rng)[0]
    pts = marker_trajectories(subj, tr.q)
    return subj, tr, pts


def test_round_trip_recovers_pendulum_angles_zmp_and_torques(tmp_path):
    subjects = COHORT[:1]
    truth = write_synthetic_cohort(tmp_path, seed=5, n_trials=4, subjects=subjects)
    res = process_folder(tmp_path)
    pend = res.pendulums["P1"]
    ref = pendulum_from_subject(subjects[0])
    assert np.abs(pend.l - ref["l"]).max() < 0.002                    # link lengths within 2 mm
    assert pend.m == pytest.approx(ref["m"])
    assert pend.ankle_height == pytest.approx(ref["ankle_height"], abs=0.002)
    assert pend.foot_length == pytest.approx(ref["foot_length"], abs=0.003)
    for name, tr in truth.items():
        t, q, onset, end = res.trials[name]
        sel = (t > onset + 0.05) & (t < end - 0.05)
        assert np.degrees(np.sqrt(np.mean((q[sel] - tr.q[sel]) ** 2))) < 0.3   # angles: RMS < 0.3 deg
        assert abs((end - onset) - tr.meta["duration"]) < 0.15
        qs, qd, qdd = smooth_derivatives(t, tr.q, 0.05, 3)
        zt, _, ut = trial_dynamics(qs[sel], qd[sel], qdd[sel], ref["m"], ref["l"], ref["ankle_height"])
        qr, qdr, qddr = smooth_derivatives(t, q, 0.05, 3)
        zr, _, ur = trial_dynamics(qr[sel], qdr[sel], qddr[sel], pend.m, pend.l, pend.ankle_height)
        assert np.sqrt(np.mean((zr - zt) ** 2)) < 0.02 * np.ptp(zt)      # ZMP: RMS < 2 % of its excursion
        assert np.sqrt(np.mean((ur - ut) ** 2)) < 0.02 * np.abs(ut).max()   # torques: RMS < 2 % of the peak
        assert np.abs(ur - ut).max() < 0.1 * np.abs(ut).max()             # worst sample < 10 %


def test_documented_csv_layout_reads_like_c3d(tmp_path, one_trial):
    subj, tr, pts = one_trial
    header = ["frame"] + [f"{m}_{a}" for m in MARKERS for a in "xyz"]
    rows = [",".join(header)]
    for k in range(tr.t.size):
        rows.append(",".join([str(k + 1)] + [f"{v * 1000:.4f}" for m in MARKERS for v in pts[m][k]]))
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    write_markers(tmp_path / "t.c3d", pts, 240.0)
    a = sagittal_trial(read_markers_csv(tmp_path / "t.csv", 240.0)).angles()
    b = sagittal_trial(read_markers(tmp_path / "t.c3d")).angles()
    assert np.abs(a - b).max() < 1e-5


@pytest.mark.parametrize("damage, msg", [
    ("nan_marker", "marker L_LEPI has no valid sample"),
    ("long_gap", r"marker R_GTRO is missing in frames 101..130 \(30 frames\)"),
    ("metres", "C7 rises to 0.00"),
    ("rate", "frame rate 20 Hz is outside 50..1000 Hz"),
    ("missing", "marker C7 \\(label 'C7'\\) is missing"),
])
def test_bad_trials_are_refused_with_file_marker_and_frames(tmp_path, one_trial, damage, msg):
    subj, tr, pts = one_trial
    rate = 240.0
    if damage == "nan_marker":
        pts["L_LEPI"][:] = np.nan
    elif damage == "long_gap":
        pts["R_GTRO"][100:130] = np.nan
    elif damage == "metres":
        pts = {k: v / 1000.0 for k, v in pts.items()}      # written as if millimetres were metres
    elif damage == "rate":
        rate = 20.0
    elif damage == "missing":
        del pts["C7"]
    path = write_markers(tmp_path / "bad.c3d", pts, rate)
    with pytest.raises(C3DError, match=msg) as info:
        sagittal_trial(read_markers(path))
    assert "bad.c3d" in str(info.value)


def test_truncated_and_garbage_files(tmp_path, one_trial):
    subj, tr, pts = one_trial
    good = write_markers(tmp_path / "good.c3d", pts, 240.0)
    data = good.read_bytes()
    (tmp_path / "cut.c3d").write_bytes(data[: len(data) // 3])
    with pytest.raises(C3DError, match=r"cut.c3d: truncated: the header announces \d+ frames, the file holds \d+"):
        read_markers(tmp_path / "cut.c3d")
    (tmp_path / "junk.c3d").write_bytes(b"not a c3d file at all" * 10)
    with pytest.raises(C3DError, match="junk.c3d: not a readable C3D file"):
        read_markers(tmp_path / "junk.c3d")


def test_short_gaps_are_filled(one_trial):
    subj, tr, pts = one_trial
    from humans.c3d import MarkerData
    gappy = {k: v.copy() for k, v in pts.items()}
    gappy["L_LEPI"][200:208] = np.nan
    a = sagittal_trial(MarkerData(gappy, 240.0, "gappy")).angles()
    b = sagittal_trial(MarkerData(pts, 240.0, "clean")).angles()
    assert np.degrees(np.abs(a - b).max()) < 0.2


def test_onset_detection():
    t = np.linspace(0, 3, 721)
    qd = np.zeros((721, 3))
    qd[(t > 0.5) & (t < 2.5), 1] = 1.0
    onset, end = detect_onset_end(t, qd)
    assert onset == pytest.approx(0.5, abs=0.01) and end == pytest.approx(2.5, abs=0.01)
    with pytest.raises(ValueError, match="no movement"):
        detect_onset_end(t, np.zeros((721, 3)))


def test_cohort_looks_like_people(cohort):
    """domain.md's literature ranges, measured on the read-back cohort (not on the generator's inputs)."""
    durations, seat_off, trunk, knee0, hip0, zmp0, zmp1, early, late = ([] for _ in range(9))
    for name, (t, q, onset, end) in cohort.trials.items():
        durations.append(end - onset)
        theta = np.column_stack([q[:, 0], np.diff(q, axis=1)])
        k0 = np.searchsorted(t, onset)
        knee0.append(-np.degrees(theta[k0, 1]))
        hip0.append(np.degrees(theta[k0, 2]))
        # seat-off: the hip starts to rise (thigh link turns up from horizontal by 3 deg)
        ko = k0 + np.argmax(q[k0:, 1] > q[k0, 1] + np.radians(3))
        seat_off.append((t[ko] - onset) / (end - onset))
        trunk.append(90 - np.degrees(q[ko, 2]))            # trunk angle from the horizontal
    for sp in cohort.subjects:
        pend = cohort.pendulums[sp.subject]
        lo, hi = pend.support
        for tp in sp.trials:
            zmp0.append(tp.zmp[0] < lo)
            early.append(np.abs(tp.u[tp.s < 0.4]).max())
            late.append(np.abs(tp.u[-1]).max())
    for name, (t, q, onset, end) in cohort.trials.items():
        pend = cohort.pendulums[name.split("_")[0]]
        z = np.zeros((1, 3))
        x_end, _, _ = trial_dynamics(q[-1:], z, z, pend.m, pend.l, pend.ankle_height)   # quiet standing
        lo, hi = pend.support
        zmp1.append(lo + 0.15 * (hi - lo) < x_end[0] < lo + 0.65 * (hi - lo))
    assert 1.7 <= np.min(durations) and np.max(durations) <= 2.3
    assert 0.20 <= np.median(seat_off) <= 0.45
    assert 45.7 - 2 * 5.8 <= np.median(trunk) <= 45.7 + 2 * 5.8
    assert 85 <= np.median(knee0) <= 110 and 80 <= np.median(hip0) <= 110
    assert np.mean(zmp0) > 0.95                            # seated: behind the heel (chair not modelled)
    assert np.mean(zmp1) > 0.9                             # standing: mid-foot
    assert np.median(np.array(early) / np.array(late)) > 3  # torques largest early, smallest upright
    assert "SYNTHETIC" in cohort.label


def test_target_profile_shape(cohort):
    tg = cohort.target
    assert tg.s.shape == tg.mean.shape == tg.std.shape == (101,)
    assert np.all((tg.mean > 0) & (tg.mean <= 1)) and np.all(tg.std >= 0)
    assert len(cohort.subjects) == 8 and all(len(sp.trials) == 20 for sp in cohort.subjects)


# --- subject tables and trials a user may hand in (issue 12) ---------------------------------------------
from humans.reader import MAX_MARKER_SPEED, SubjectTableError, read_subject_rows, read_subject_table  # noqa: E402

_HEAD = "id,mass_kg,height_m\n"


@pytest.mark.parametrize("content, msg", [
    ("", "subjects.csv: empty"),
    ("\n\n", "subjects.csv: empty"),
    (_HEAD, "subjects.csv: no subjects"),
    ("id,mass,height_m\nP1,68.3,1.79\n", "subjects.csv:1: column 'mass_kg' is missing"),
    (_HEAD + "P1,68.3\n", "subjects.csv:2: 2 fields, the header has 3"),
    (_HEAD + "P1,68.3,1.79\nP2,60.9,1.68,7\n", "subjects.csv:3: 4 fields, the header has 3"),
    (_HEAD + "P1,nan,1.79\n", r"subjects.csv:2: column 2 \(mass_kg\) = nan is not a human body mass in kg"),
    (_HEAD + "P1,-68.3,1.79\n", r"subjects.csv:2: column 2 \(mass_kg\) = -68.3 is not a human body mass"),
    (_HEAD + "P1,68300,1.79\n", r"subjects.csv:2: column 2 \(mass_kg\) = 68300 .*: grams\?"),
    (_HEAD + "P1,68.3,179\n", r"subjects.csv:2: column 3 \(height_m\) = 179 .*: centimetres\?"),
    (_HEAD + "P1,68.3,inf\n", r"subjects.csv:2: column 3 \(height_m\) = inf is not a human stature"),
    (_HEAD + "P1,heavy,1.79\n", r"subjects.csv:2: column 2 \(mass_kg\) = 'heavy' is not a number"),
    (_HEAD + ",68.3,1.79\n", r"subjects.csv:2: column 1 \(id\) is empty"),
    (_HEAD + "*,68.3,1.79\n", r"subjects.csv:2: column 1 \(id\) = '\*': an id is letters, digits"),
    (_HEAD + "P1_a,68.3,1.79\n", r"subjects.csv:2: column 1 \(id\) = 'P1_a'"),
    (_HEAD + "P[12],68.3,1.79\n", r"subjects.csv:2: column 1 \(id\) = 'P\[12\]'"),
    (_HEAD + "P1,68.3,1.79\n\nP1,60.9,1.68\n", r"subjects.csv:4: column 1 \(id\) = 'P1' is already on line 2"),
])
def test_bad_subject_tables_name_file_line_and_column(tmp_path, content, msg):
    path = tmp_path / "subjects.csv"
    path.write_text(content)
    with pytest.raises(SubjectTableError, match=msg):
        read_subject_table(path)


def test_subject_table_bom_semicolons_and_unreadable_files(tmp_path):
    want = [("P1", 68.3, 1.79), ("P2", 60.9, 1.68)]
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbfid,mass_kg,height_m\r\nP1,68.3,1.79\r\nP2,60.9,1.68\r\n")
    (tmp_path / "semi.csv").write_text("id;height_m;mass_kg;note\nP1;1.79;68.3;x\nP2;1.68;60.9;\n")
    for name in ("bom.csv", "semi.csv"):
        got = read_subject_rows(tmp_path / name)
        assert [(ln, s.id, s.mass, s.height) for ln, s in got] == [(2, *want[0]), (3, *want[1])]
    with pytest.raises(SubjectTableError, match="nope.csv: no such subject table"):
        read_subject_table(tmp_path / "nope.csv")
    with pytest.raises(SubjectTableError, match="is a folder, not a subject table"):
        read_subject_table(tmp_path)
    (tmp_path / "bin.csv").write_bytes(b"id,mass_kg\xff\xfe\x00")
    with pytest.raises(SubjectTableError, match=r"bin.csv: not a UTF-8 text file \(binary: a NUL byte at line 1, byte offset 12\)"):
        read_subject_table(tmp_path / "bin.csv")


def test_a_subject_without_trials_names_the_table_line(tmp_path, one_trial):
    subj, tr, pts = one_trial
    write_markers(tmp_path / "P1_01.c3d", pts, 240.0)
    (tmp_path / "subjects.csv").write_text(_HEAD + "P1,68.3,1.79\nP9,70,1.7\n")
    with pytest.raises(SubjectTableError, match=r"subjects.csv:3: no trial files P9_\*.c3d, P9_\*.trc or P9_\*.csv for subject P9"):
        process_folder(tmp_path)
    with pytest.raises(C3DError, match="no such folder of trials"):
        process_folder(tmp_path / "nope")


def _csv_text(pts, frames=None, rows=None):
    k = next(iter(pts.values())).shape[0]
    frames = list(range(1, k + 1)) if frames is None else frames
    order = range(k) if rows is None else rows
    lines = [",".join(["frame"] + [f"{m}_{a}" for m in MARKERS for a in "xyz"])]
    for f, r in zip(frames, order):
        lines.append(",".join([str(f)] + [f"{v * 1000:.4f}" for m in MARKERS for v in pts[m][r]]))
    return "\n".join(lines) + "\n"


def test_bad_marker_csv_rows_and_frames(tmp_path, one_trial):
    subj, tr, pts = one_trial
    k = tr.t.size
    perm = np.random.default_rng(3).permutation(k)
    cases = {
        "shuffled": (_csv_text(pts, frames=list(perm + 1), rows=perm), r"shuffled.csv:3: frame \d+ follows frame \d+"),
        "doubled": (_csv_text(pts, frames=[i // 2 + 1 for i in range(k)], rows=[i // 2 for i in range(k)]),
                    "doubled.csv:3: frame 1 follows frame 1: the frame column must count up by one"),
        "gap": (_csv_text(pts, frames=[i + 1 + (i >= 10) for i in range(k)]), "gap.csv:12: frame 12 follows frame 10"),
    }
    good = _csv_text(pts).splitlines()
    cases["cut"] = ("\n".join(good[:40] + [good[40][:30]] + good[41:]) + "\n", r"cut.csv:41: \d+ fields, the header has 64")
    bad = good[5].split(",")
    bad[7] = "inf"
    cases["inf"] = ("\n".join(good[:5] + [",".join(bad)] + good[6:]) + "\n",
                    r"inf.csv:6: column 8 \(L_MT5_x\) = 'inf' is not a position in mm")
    bad[7] = "1.5.3"
    cases["junk"] = ("\n".join(good[:5] + [",".join(bad)] + good[6:]) + "\n", r"junk.csv:6: column 8 \(L_MT5_x\) = '1.5.3'")
    cases["noframe"] = ("\n".join(good[:5] + ["x" + good[5]] + good[6:]) + "\n", r"noframe.csv:6: column 1 \(frame\)")
    for name, (text, msg) in cases.items():
        (tmp_path / f"{name}.csv").write_text(text)
        with pytest.raises(C3DError, match=msg):
            read_markers_csv(tmp_path / f"{name}.csv", 240.0)
    (tmp_path / "bin.csv").write_bytes(b"frame,\x00\xff\xfe")
    with pytest.raises(C3DError, match="bin.csv: not a UTF-8 text file"):
        read_markers_csv(tmp_path / "bin.csv", 240.0)
    with pytest.raises(C3DError, match="is a folder, not a marker CSV file"):
        read_markers_csv(tmp_path, 240.0)
    (tmp_path / "ok.csv").write_text(_csv_text(pts))
    with pytest.raises(C3DError, match="frame rate nan Hz"):
        read_markers_csv(tmp_path / "ok.csv", float("nan"))


def test_bad_c3d_header_directory_and_unreadable(tmp_path, one_trial):
    subj, tr, pts = one_trial
    data = bytearray(write_markers(tmp_path / "good.c3d", pts, 240.0).read_bytes())
    assert np.frombuffer(bytes(data[20:24]), "<f4")[0] == 240.0       # the header's frame rate (C3D spec: words 11-12)
    data[20:24] = np.array([np.nan], "<f4").tobytes()
    (tmp_path / "nanrate.c3d").write_bytes(bytes(data))
    with pytest.raises(C3DError, match="nanrate.c3d: the header's frame rate is nan Hz"):
        read_markers(tmp_path / "nanrate.c3d")
    (tmp_path / "dir.c3d").mkdir()
    with pytest.raises(C3DError, match="dir.c3d: is a folder, not a C3D file"):
        read_markers(tmp_path / "dir.c3d")
    with pytest.raises(C3DError, match="frame rate 0.0 Hz: must be a positive number"):
        write_markers(tmp_path / "zero.c3d", pts, 0.0)
    assert not (tmp_path / "zero.c3d").exists()


def _sag(pts, name="t"):
    from humans.c3d import MarkerData
    return sagittal_trial(MarkerData(pts, 240.0, name))


def test_silently_wrong_trials_are_refused_with_marker_and_frames(one_trial):
    subj, tr, pts = one_trial
    spiked = {k: v.copy() for k, v in pts.items()}
    spiked["R_ACRO"][150, 0] += 1e6                                     # one frame 1000 km away
    with pytest.raises(C3DError, match=r"spiked: marker R_ACRO jumps by 1e\+06 m from frame 150 to frame 151"):
        _sag(spiked, "spiked")
    quick = {k: v.copy() for k, v in pts.items()}
    quick["L_WRI"][300:, 2] += 1.2 * MAX_MARKER_SPEED / 240.0          # one frame at 1.2 x the limit
    with pytest.raises(C3DError, match=r"quick: marker L_WRI jumps by 0.05\d* m from frame 300 to frame 301"):
        _sag(quick, "quick")
    slow = {k: v.copy() for k, v in pts.items()}
    slow["L_WRI"][300:, 2] += 0.7 * MAX_MARKER_SPEED / 240.0           # 7 m/s: fast, but a person can
    assert _sag(slow, "slow").points["ankle"].shape == pts["C7"][:, :2].shape
    with pytest.raises(C3DError, match=r"reversed: the hip \(GTRO\) goes from 0.9\d m to 0.5\d m high"):
        _sag({k: v[::-1].copy() for k, v in pts.items()}, "reversed")
    with pytest.raises(C3DError, match="still: the hip .* no movement"):
        _sag({k: np.repeat(v[:1], v.shape[0], axis=0) for k, v in pts.items()}, "still")
    with pytest.raises(C3DError, match=r"doubled: \d+ single frames \(frames 148, 150, 152, .*repeat the frame before"):
        # 0.3 s (72 frames) seated, then moving: 1-based frame 148 is the first doubled moving one
        _sag({k: np.repeat(v, 2, axis=0)[: v.shape[0]] for k, v in pts.items()}, "doubled")


def test_a_trial_facing_the_other_way_is_mirrored_and_said(one_trial, caplog):
    subj, tr, pts = one_trial
    turned = {k: v * np.array([-1.0, -1.0, 1.0]) for k, v in pts.items()}     # turned 180 deg about z
    with caplog.at_level("WARNING", logger="humans.reader"):
        a = _sag(turned, "turned")
    b = _sag(pts, "ok")
    assert np.abs(a.angles() - b.angles()).max() < 1e-9
    assert a.notes and "turned: the participant faces -x, not x" in a.notes[0] and "mirrored" in a.notes[0]
    assert not b.notes and "faces -x" in caplog.text
    # the pendulum angles are those the synthetic trial was made from (independent of the reader's path)
    assert np.degrees(np.abs(a.angles() - tr.q).max()) < 0.5


def test_reader_edges_by_hand(one_trial):
    """Limits of the reading rules, each at and just past its edge (docs/method.md)."""
    from dataclasses import replace
    from humans.c3d import MarkerData
    from humans.markers import load_marker_table
    from humans.reader import SagittalTrial, fit_subject_pendulum, prepare_markers
    subj, tr, pts = one_trial
    table = load_marker_table()
    assert table.max_gap_frames == 10 and table.frame_rate_hz == 240.0
    short = {k: v[:180] for k, v in pts.items()}            # 0.75 s at 240 Hz: the shortest accepted
    assert prepare_markers(MarkerData(short, 240.0, "s"), table)["C7"].shape == (180, 3)
    with pytest.raises(C3DError, match="s: 179 frames is too short for a stand-up"):
        prepare_markers(MarkerData({k: v[:179] for k, v in pts.items()}, 240.0, "s"), table)
    assert prepare_markers(MarkerData(pts, 240.0 * 1.001, "r"), table)["C7"].shape[0] == tr.t.size
    assert prepare_markers(MarkerData(pts, 240.3, "r"), table)["C7"].shape[0] == tr.t.size   # any rate 50..1000
    with pytest.raises(C3DError, match="r: frame rate 1001 Hz is outside 50..1000 Hz"):
        prepare_markers(MarkerData(pts, 1001.0, "r"), table)
    with pytest.raises(C3DError, match="r: frame rate nan Hz"):
        prepare_markers(MarkerData(pts, float("nan"), "r"), table)
    gaps = {k: v.copy() for k, v in pts.items()}
    gaps["L_LEPI"][:10] = np.nan                             # 10 frames at the start: held from frame 11
    gaps["R_LEPI"][300:310] = np.nan                         # 10 inside: a cubic spline
    gaps["C7"][-10:] = np.nan                                # 10 at the end: held from the last valid one
    raw = prepare_markers(MarkerData(gaps, 240.0, "g"), replace(table, cutoff_hz=118.0))   # nearly no filtering (below 0.99 x Nyquist)
    assert np.abs(raw["L_LEPI"][:10] - pts["L_LEPI"][10]).max() < 2e-3
    assert np.abs(raw["R_LEPI"][300:310] - pts["R_LEPI"][300:310]).max() < 2e-3
    assert np.abs(raw["C7"][-10:] - pts["C7"][-11]).max() < 2e-3
    for name, sl, frames in (("L_LEPI", slice(0, 11), "1..11"), ("R_LEPI", slice(300, 311), "301..311"),
                             ("C7", slice(-11, None), f"{tr.t.size - 10}..{tr.t.size}")):
        bad = {k: v.copy() for k, v in pts.items()}
        bad[name][sl] = np.nan
        with pytest.raises(C3DError, match=rf"g: marker {name} is missing in frames {frames} \(11 frames\)"):
            prepare_markers(MarkerData(bad, 240.0, "g"), table)
    # the forward axis: the same trial turned to face +y, -y or -x reads the same with that table
    b = sagittal_trial(MarkerData(pts, 240.0, "x"), table)
    for axis, rot in (("y", [[0, -1, 0], [1, 0, 0], [0, 0, 1]]), ("-y", [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
                      ("-x", [[-1, 0, 0], [0, -1, 0], [0, 0, 1]])):
        turned = {k: v @ np.array(rot, dtype=float).T for k, v in pts.items()}
        a = sagittal_trial(MarkerData(turned, 240.0, axis), replace(table, forward_axis=axis))
        assert not a.notes and np.abs(a.angles() - b.angles()).max() < 1e-9
    assert b.t[1] == pytest.approx(1 / 240) and b.t.size == tr.t.size
    # the pendulum of one trial, against the body model that made the markers
    pend = fit_subject_pendulum(subj, [b])
    ref = pendulum_from_subject(subj)
    assert np.abs(pend.l - ref["l"]).max() < 0.002 and pend.m == pytest.approx(ref["m"], rel=1e-12)
    assert pend.ankle_height == pytest.approx(ref["ankle_height"], abs=0.002) and pend.n_frames == tr.t.size
    assert pend.foot_length == pytest.approx(ref["foot_length"], abs=0.003)
    assert pend.support == pytest.approx((-0.2 * pend.foot_length, 0.8 * pend.foot_length))
    back = SagittalTrial({**b.points, "metatarsals": b.points["ankle"] - [0.01, 0.0]}, 240.0, "behind")
    with pytest.raises(C3DError, match="P1: the metatarsal markers are not in front of the ankle"):
        fit_subject_pendulum(subj, [back])


def test_subject_table_csv_errors_and_trial_file_order(tmp_path, one_trial):
    from humans.reader import trial_files
    (tmp_path / "subjects.csv").write_text(_HEAD + 'P1,"68.3\n')
    with pytest.raises(SubjectTableError, match="subjects.csv:2: 2 fields, the header has 3"):   # open quote
        read_subject_table(tmp_path / "subjects.csv")
    (tmp_path / "subjects.csv").write_text(_HEAD + "P1,68.3,1.79\x00\n")
    with pytest.raises(SubjectTableError, match=r"subjects.csv: not a UTF-8 text file \(binary: a NUL byte at line 2, byte offset 32\)"):
        read_subject_table(tmp_path / "subjects.csv")
    (tmp_path / "subjects.csv").write_text("id,mass_kg,height_m,id\nP1,68.3,1.79,P2\n")
    with pytest.raises(SubjectTableError, match="subjects.csv:1: column 'id' appears twice in the header"):
        read_subject_table(tmp_path / "subjects.csv")
    (tmp_path / "subjects.csv").write_text(" id , mass_kg ,height_m\n P1 , 68.3 , 1.79 \n")
    assert read_subject_table(tmp_path / "subjects.csv")[0] == COHORT[0]
    subj = COHORT[0]
    for name in ("P1_02.csv", "P1_01.c3d", "P1_03.c3d", "P10_01.c3d", "P1.c3d", "xP1_01.c3d"):
        (tmp_path / name).write_text("")
    assert [p.name for p in trial_files(tmp_path, subj)] == ["P1_01.c3d", "P1_03.c3d", "P1_02.csv"]
    with pytest.raises(C3DError, match="no such folder of trials"):
        trial_files(tmp_path / "nope", subj)
    with pytest.raises(SubjectTableError) as info:
        trial_files(tmp_path, COHORT[2])
    assert str(info.value) == f"no trial files P3_*.c3d, P3_*.trc or P3_*.csv for subject P3 in {tmp_path}"


def test_reader_messages_in_full(tmp_path, one_trial, monkeypatch):
    """The user reads these messages: each is pinned word for word (and where it points)."""
    p = tmp_path / "subjects.csv"
    cases = [
        ("", f"{p}: empty; a subject table has the header id,mass_kg,height_m and one line per subject"),
        (",,,\n,,\n", f"{p}: no header (only separators)"),
        ("id,mass_kg;height_m\nP1,68.3;1.79\n",
         f"{p}:1: column 'mass_kg' is missing from the header ['id', 'mass_kg;height_m'] (need id,mass_kg,height_m)"),
        (_HEAD + "*,68.3,1.79\n", f"{p}:2: column 1 (id) = '*': an id is letters, digits, '.' and '-' starting with a "
                                  "letter or digit (it names the trial files <id>_*.c3d; '*', '?', '_' or a space would "
                                  "match other subjects' files)"),
        (_HEAD + "P1,20000,1.79\n", f"{p}:2: column 2 (mass_kg) = 20000 is not a human body mass in kg (20..250): grams?"),
        (_HEAD + "P1,250000,1.79\n", f"{p}:2: column 2 (mass_kg) = 250000 is not a human body mass in kg (20..250): grams?"),
        (_HEAD + "P1,250001,1.79\n", f"{p}:2: column 2 (mass_kg) = 250001 is not a human body mass in kg (20..250)"),
        (_HEAD + "P1,19.9,1.79\n", f"{p}:2: column 2 (mass_kg) = 19.9 is not a human body mass in kg (20..250)"),
        (_HEAD + "P1,68.3,2500\n", f"{p}:2: column 3 (height_m) = 2500 is not a human stature in m (1..2.5): millimetres?"),
    ]
    for text, msg in cases:
        p.write_text(text)
        with pytest.raises(SubjectTableError) as info:
            read_subject_table(p)
        assert str(info.value) == msg
    p.write_text("id,mass_kg,height_m,note\nP1,68.3,1.79,a;b\n")          # a ';' in a note: still ','
    assert read_subject_table(p)[0] == COHORT[0]
    p.write_text(_HEAD + "P1,68.3,1.79," + "x" * 200_000 + "\n")          # beyond the csv module's field limit
    with pytest.raises(SubjectTableError, match=rf"^{p}:2: field larger than field limit"):
        read_subject_table(p)

    def deny(self):
        raise PermissionError(13, "Permission denied")
    with monkeypatch.context() as mp:
        mp.setattr(type(p), "read_bytes", deny)
        with pytest.raises(SubjectTableError) as info:
            read_subject_table(p)
    assert str(info.value) == f"{p}: cannot be read (Permission denied)"
    with pytest.raises(SubjectTableError) as info:
        read_subject_table(tmp_path / "none.csv")
    assert str(info.value) == f"{tmp_path / 'none.csv'}: no such subject table (CSV id,mass_kg,height_m)"
    subj, tr, pts = one_trial
    with pytest.raises(SubjectTableError) as info:
        process_folder(tmp_path, [COHORT[1]])                              # no subject table line to point at
    assert str(info.value) == f"no trial files P2_*.c3d, P2_*.trc or P2_*.csv for subject P2 in {tmp_path}"
    # marker CSV
    c = tmp_path / "t.csv"
    good = _csv_text({k: v[:200] for k, v in pts.items()})
    for text, msg in [("frame,A_x,A_y,A_z\n", f"{c}: a marker CSV starts with a header 'frame,<label>_x,<label>_y,"
                                              "<label>_z,...' and has one row per frame"),
                      ("frame,A_x,A_y,A_z\n1,2,3,4\n" + "x" * 200_000 + "\n", f"{c}:3: field larger than field limit (131072)"),
                      ("frame,A_x,A_y\n1,2,3\n", f"{c}:1: header columns must come in <label>_x, <label>_y, <label>_z triples"),
                      ("frame,A_x,A_y,B_z\n1,2,3,4\n", f"{c}:1: header columns must come in <label>_x, <label>_y, <label>_z triples"),
                      ("frame,A_x,A_z,A_y\n1,2,3,4\n", f"{c}:1: header columns must come in <label>_x, <label>_y, <label>_z triples"),
                      ("frame,_x,_y,_z\n1,2,3,4\n", f"{c}:1: header columns must come in <label>_x, <label>_y, <label>_z triples"),
                      ("frame,A_x,A_y,A_z,A_x,A_y,A_z\n1,2,3,4,5,6,7\n", f"{c}:1: marker A appears twice in the header"),
                      ("frame,A_x,A_y,A_z\nx1,2,3,4\n", f"{c}:2: column 1 (frame) = 'x1' is not a frame number")]:
        c.write_text(text)
        with pytest.raises(C3DError) as info:
            read_markers_csv(c, 240.0)
        assert str(info.value) == msg
    c.write_text("frame,A_x,A_y,A_z\n7,1,NAN,\n8,nan,NaN,-2.5\n")
    md = read_markers_csv(c, 0.5)                                          # any positive rate is read
    assert md.path == str(c) and md.rate == 0.5 and md.n_frames == 2
    np.testing.assert_array_equal(md.points["A"], [[1e-3, np.nan, np.nan], [np.nan, np.nan, -2.5e-3]])
    for rate in (0.0, -1.0, np.inf):
        with pytest.raises(C3DError, match=f"frame rate {rate!r} Hz: must be a positive number"):
            read_markers_csv(c, rate)
    c.write_text(good)
    assert read_markers_csv(c, 240.0).n_frames == 200
    # trial data
    from humans.c3d import MarkerData
    spiked = {k: v.copy() for k, v in pts.items()}
    spiked["C7"][150:152] = np.inf                                         # inf - inf in the speed: no FP error
    with np.errstate(all="raise"), pytest.raises(C3DError) as info:
        sagittal_trial(MarkerData(spiked, 240.0, "sp"))
    assert str(info.value) == ("sp: marker C7 jumps by inf m from frame 150 to frame 151 (inf m/s; no marker on a "
                               "person moves faster than 10 m/s): a spike or a swapped label")
    spiked["C7"][150:152] = 1e300                                          # its square overflows: no FP error
    with np.errstate(all="raise"), pytest.raises(C3DError, match="sp: marker C7 jumps by inf m from frame 150"):
        sagittal_trial(MarkerData(spiked, 240.0, "sp"))
    many = {k: v for k, v in pts.items() if k != "C7"}
    many.update({f"X{i:02d}": pts["C7"] for i in range(12)})
    with pytest.raises(C3DError) as info:
        sagittal_trial(MarkerData(many, 240.0, "m"))
    assert str(info.value) == ("m: marker C7 (label 'C7') is missing; labels in the file: " + ", ".join(sorted(many)[:30])
                               + " (another lab's names: the marker table \"auto\" matches common ones by name, or "
                                 "write a table for them, docs/method.md \"Demonstrations\")")
    with pytest.raises(C3DError) as info:
        sagittal_trial(MarkerData(pts, 49.0, "r"))
    assert str(info.value) == "r: frame rate 49 Hz is outside 50..1000 Hz"
    with pytest.raises(C3DError, match=r"big: C7 rises to 2.4\d m, not a human height \(0.9..2.3 m\)"):
        sagittal_trial(MarkerData({k: v * 1.6 for k, v in pts.items()}, 240.0, "big"))


def _moving(pts, a=100, b=400):
    """The trial's frames a..b, all moving (the hip rises throughout)."""
    return {k: v[a:b].copy() for k, v in pts.items()}


def test_gap_filling_holds_the_nearest_sample_and_splines_inside(one_trial):
    """Against the rule computed in the test: hold at the ends, a cubic spline through the valid samples
    inside, then the same filter (so the comparison is exact)."""
    from scipy.interpolate import CubicSpline
    from humans.c3d import MarkerData
    from humans.markers import load_marker_table
    from humans.reader import prepare_markers
    subj, tr, pts = one_trial
    table = load_marker_table()
    mv = _moving(pts)
    k = mv["C7"].shape[0]
    gappy = {n: v.copy() for n, v in mv.items()}
    hand = {n: v.copy() for n, v in mv.items()}
    gappy["L_LEPI"][:6] = np.nan
    hand["L_LEPI"][:6] = mv["L_LEPI"][6]
    gappy["C7"][-6:] = np.nan
    hand["C7"][-6:] = mv["C7"][-7]
    t = np.arange(k)
    for name, gap in (("R_LEPI", slice(1, 7)), ("R_GTRO", slice(k - 7, k - 1)), ("L_WRI", slice(100, 110))):
        gappy[name][gap] = np.nan                                          # right after the first / before the last
        good = np.ones(k, bool)
        good[gap] = False
        hand[name][gap] = CubicSpline(t[good], mv[name][good], axis=0)(t[gap])
    got = prepare_markers(MarkerData(gappy, 240.0, "g"), table)
    want = prepare_markers(MarkerData(hand, 240.0, "h"), table)
    for name in ("L_LEPI", "C7", "R_LEPI", "R_GTRO", "L_WRI"):
        np.testing.assert_allclose(got[name], want[name], rtol=0, atol=1e-12)
    assert np.abs(hand["L_LEPI"][0] - mv["L_LEPI"][0]).max() > 1e-3     # the hold really differs from the truth


def test_low_pass_is_a_4th_order_zero_lag_butterworth_at_the_cutoff(one_trial):
    """A zero-lag Butterworth of order 2 run twice has gain 1 / (1 + (f / fc)^4) at f: at 2 fc, 1/17."""
    from humans.c3d import MarkerData
    from humans.markers import load_marker_table
    from humans.reader import prepare_markers
    subj, tr, pts = one_trial
    table = load_marker_table()
    t = np.arange(tr.t.size) / 240.0
    wiggle = {k: v.copy() for k, v in pts.items()}
    wiggle["L_WRI"][:, 0] += 1e-3 * np.sin(2 * np.pi * 2 * table.cutoff_hz * t)
    d = prepare_markers(MarkerData(wiggle, 240.0, "w"), table)["L_WRI"][:, 0] - \
        prepare_markers(MarkerData(pts, 240.0, "p"), table)["L_WRI"][:, 0]
    mid = slice(100, -100)
    amp = np.sqrt(2 * np.mean(d[mid] ** 2))
    assert amp == pytest.approx(1e-3 / 17, rel=0.03)
    assert np.abs(np.corrcoef(d[mid], np.sin(2 * np.pi * 2 * table.cutoff_hz * t[mid]))[0, 1]) > 0.999   # no lag


def test_doubled_frame_threshold_and_facing_details(one_trial, tmp_path):
    from dataclasses import replace
    from humans.c3d import MarkerData
    from humans.markers import load_marker_table
    from humans.reader import fit_subject_pendulum, prepare_markers
    subj, tr, pts = one_trial
    table = load_marker_table()
    mv = _moving(pts, 100, 300)                                            # 200 frames: > 10 repeats refused
    for n_rep, refused in ((10, False), (11, True)):
        rep = {k: v.copy() for k, v in mv.items()}
        for j in range(n_rep):
            f = 10 + 15 * j
            for k in rep:
                rep[k][f] = rep[k][f - 1]
        if refused:
            with pytest.raises(C3DError) as info:
                prepare_markers(MarkerData(rep, 240.0, "d"), table)
            assert str(info.value) == ("d: 11 single frames (frames 11, 26, 41, 56, 71, ...) repeat the frame before "
                                       "them exactly while the markers move on both sides: a doubled or padded "
                                       "recording, not the lab's frame rate")
        else:
            assert prepare_markers(MarkerData(rep, 240.0, "d"), table)["C7"].shape == (200, 3)
    one = {k: v.copy() for k, v in pts.items()}
    one["C7"][1::2] = one["C7"][0::2][: one["C7"][1::2].shape[0]]          # one marker doubled: not the recording
    assert prepare_markers(MarkerData(one, 240.0, "one"), table)["C7"].shape[0] == tr.t.size
    # facing: the lab origin 2 m away and the table's axis -x; the mm figure is 0.525 foot lengths
    shifted = {k: v + np.array([2.0, 0.5, 0.0]) for k, v in pts.items()}
    turned = {k: v * np.array([-1.0, -1.0, 1.0]) + np.array([2.0, 0.0, 0.0]) for k, v in pts.items()}
    ref = sagittal_trial(MarkerData(pts, 240.0, "ref"), table)
    a = sagittal_trial(MarkerData(shifted, 240.0, "s"), table)
    b = sagittal_trial(MarkerData(turned, 240.0, "t"), table)
    c = sagittal_trial(MarkerData(pts, 240.0, "c"), replace(table, forward_axis="-x"))
    fl = 0.152 * subj.height
    assert not a.notes and b.notes == [f"t: the participant faces -x, not x (metatarsals {0.525 * fl * 1e3:.0f} mm behind "
                                       "the ankle along x): mirrored the forward axis for this trial"]
    assert c.notes[0].startswith("c: the participant faces x, not -x (metatarsals 143 mm")
    for tri in (a, b, c):
        assert np.abs(tri.angles() - ref.angles()).max() < 1e-9
        pend = fit_subject_pendulum(subj, [tri])
        assert pend.subject is subj and pend.foot_length == pytest.approx(fl, abs=0.003)
        assert pend.as_dict() == {"m": pend.m, "l": pend.l, "ankle_height": pend.ankle_height,
                                  "foot_length": pend.foot_length}
    acro = (pts["L_ACRO"] + pts["R_ACRO"]) / 2
    assert np.abs(ref.points["shoulder"] - acro[:, [0, 2]]).max() < 2e-3   # shoulder: the ACRO markers, filtered


def test_the_same_trial_twice_is_refused(tmp_path):
    """A copy of a trial under another name would weigh its subject's profile silently (probe finding)."""
    write_synthetic_cohort(tmp_path, seed=3, n_trials=2, subjects=COHORT[:1])
    first = sorted(tmp_path.glob("*.c3d"))[0]
    copy = tmp_path / (first.stem + "copy.c3d")
    copy.write_bytes(first.read_bytes())
    with pytest.raises(C3DError, match=r"the same bytes as .*" + first.name):
        process_folder(tmp_path)
