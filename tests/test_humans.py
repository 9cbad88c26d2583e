"""Human demonstrations: the reading path on C3D files, its round trip, bad files, and realism."""
import numpy as np
import pytest

from hoap3.signals import smooth_derivatives
from humans import COHORT, build_cohort
from humans.anthropometry import pendulum_from_subject
from humans.bodymodel import marker_trajectories
from humans.c3d import C3DError, read_markers, write_markers
from humans.cohort import detect_onset_end, process_folder
from humans.markers import MARKERS
from humans.profiles import trial_dynamics
from humans.reader import read_markers_csv, sagittal_trial
from humans.synthetic import synthetic_pendulum_trials, write_synthetic_cohort


@pytest.fixture(scope="module")
def cohort():
    return build_cohort()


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
    ("rate", "frame rate 100 Hz, the lab's is 240 Hz"),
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
        rate = 100.0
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
