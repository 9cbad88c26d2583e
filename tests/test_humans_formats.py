"""Real lab recordings (issue 13): TRC / C3D / CSV, lab axes, marker sets, repeated stand-ups, frame rates,
force plates, subject metadata, the likeness of a plan to the humans, and the CLI on a mixed folder.

Every file here is written by the project's own writers (``humans.synthetic``, ``humans.trc``) from the
SYNTHETIC body model, whose pendulum angles, events and ground reaction are the ground truth."""
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from humans.anthropometry import COHORT
from humans.bodymodel import marker_trajectories
from humans.c3d import C3DError, MarkerData, read_markers
from humans.cohort import process_folder, read_trial_file
from humans.markers import MarkerTableError, load_marker_table
from humans.pelvis import harrington_hjc
from humans.reader import sagittal_trial
from humans.synthetic import (lab_markers, synthetic_forces, synthetic_pendulum_trials, write_lab_session,
                              write_recording)
from humans.trc import read_grf, read_trc, write_grf, write_trc

ROOT = Path(__file__).resolve().parents[1]
SUBJ = COHORT[0]


@pytest.fixture(scope="module")
def single():
    """One seeded stand-up at 240 Hz: (pendulum trial, markers of every landmark, x forward / z up)."""
    tr = synthetic_pendulum_trials(SUBJ.id, 1, np.random.default_rng(7))[0]
    pts = marker_trajectories(SUBJ, tr.q, extra=True)
    return tr, pts


def _rms_deg(a, b, sel=slice(30, -30)):
    return float(np.degrees(np.sqrt(np.mean((a[sel] - b[sel]) ** 2))))


# --- TRC --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("units", ["mm", "m"])
def test_trc_round_trip_in_mm_and_m(tmp_path, single, units):
    tr, pts = single
    p = {k: v[:50].copy() for k, v in list(pts.items())[:4]}
    p[next(iter(p))][10:13] = np.nan                                     # missing samples: empty cells
    write_trc(tmp_path / "a.trc", p, 100.0, units=units)
    md = read_trc(tmp_path / "a.trc")
    assert md.rate == 100.0 and md.meta["units"] == units and list(md.points) == list(p)
    for k in p:
        np.testing.assert_allclose(md.points[k], p[k], atol=1e-5 if units == "m" else 1e-6, equal_nan=True)
    assert np.isnan(md.points[next(iter(p))][10:13]).all() and not md.notes


def _trc_text(pts, rate=100.0, units="mm", n=40):
    """A TRC written by hand (not by write_trc): header keys as OpenSim's exporters write them."""
    labs = list(pts)
    lines = ["PathFileType\t4\t(X/Y/Z)\thand.trc",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
             f"{rate}\t{rate}\t{n}\t{len(labs)}\t{units}\t{rate}\t1\t{n}",
             "Frame#\tTime\t" + "\t\t\t".join(labs) + "\t\t",
             "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(labs))), ""]
    for k in range(n):
        lines.append(f"{k + 1}\t{k / rate:.4f}\t" + "\t".join(f"{v * 1000:.3f}" for lab in labs for v in pts[lab][k]))
    return lines


def test_trc_header_variants_real_files_have(tmp_path, single):
    tr, pts = single
    p = {k: pts[k] for k in ("C7", "L_LMAL", "R_LMAL")}
    ref = read_trc(_write(tmp_path / "ref.trc", "\n".join(_trc_text(p)) + "\n"))
    variants = {
        "crlf": "\r\n".join(_trc_text(p)) + "\r\n",
        "blank_trailing_lines": "\n".join(_trc_text(p)) + "\n\n\n  \n",
        "trailing_empty_columns": "\n".join(ln + "\t\t\t" if i >= 5 and ln else ln for i, ln in enumerate(_trc_text(p))),
        "no_blank_line_after_header": "\n".join(_trc_text(p)[:5] + _trc_text(p)[6:]),
        "keys_reordered_and_dropped": "\n".join(["PathFileType\t4\t(X/Y/Z)\tx.trc", "Units\tNumMarkers\tDataRate",
                                                 "mm\t3\t100.00"] + _trc_text(p)[3:]),
        "bom": "\ufeff" + "\n".join(_trc_text(p)),
    }
    for name, text in variants.items():
        md = read_trc(_write(tmp_path / f"{name}.trc", text))
        assert md.rate == 100.0, name
        for k in p:
            np.testing.assert_array_equal(md.points[k], ref.points[k], err_msg=name)
    lines = _trc_text(p)
    lines[2] = lines[2].replace("\t40\t3\t", "\t999\t5\t")              # NumFrames / NumMarkers disagree
    md = read_trc(_write(tmp_path / "counts.trc", "\n".join(lines)))
    assert md.n_frames == 40 and any("NumFrames = 999 in the header, 40 rows: used the rows" in n for n in md.notes)
    assert any("NumMarkers = 5 in the header, 3 marker names" in n for n in md.notes)


def _write(path, text):
    path.write_bytes(text.encode("utf-8"))
    return path


@pytest.mark.parametrize("edit, msg", [
    (lambda L: L.__setitem__(1, L[1].replace("Units", "Unit")), r":2: header key Units is missing"),
    (lambda L: L.__setitem__(2, L[2].replace("\tmm\t", "\tinch\t")), r":3: Units = 'inch'; this tool reads mm, cm or m"),
    (lambda L: L.__setitem__(2, L[2].replace("100.0", "0", 1)), r":3: DataRate = '0': not a positive frame rate"),
    (lambda L: L.__setitem__(9, L[9].rsplit("\t", 2)[0]), r":10: 9 fields, the header has 11 .*truncated row"),
    (lambda L: L.__setitem__(9, L[9].replace("4\t", "7\t", 1)), r":10: frame 7 follows frame 3: Frame# must count up"),
    (lambda L: L.__setitem__(9, L[9].split("\t", 3)[0] + "\t" + L[9].split("\t", 3)[1] + "\tabc\t"
                             + L[9].split("\t", 3)[3]), r":10: column 3 \(C7 X\) = 'abc' is not a position in mm"),
    (lambda L: L.__setitem__(9, L[9].replace("\t0.0300\t", "\t0.0350\t")), r"Time steps from 0.02 s to 0.035 s"),
    (lambda L: L.__setitem__(3, L[3].replace("L_LMAL", "C7")), r":4: marker C7 appears twice"),
    (lambda L: L.__setitem__(0, "Frame#\tTime"), r":1: a TRC file starts with 'PathFileType'"),
])
def test_bad_trc_files_name_the_line_and_column(tmp_path, single, edit, msg):
    tr, pts = single
    lines = _trc_text({k: pts[k] for k in ("C7", "L_LMAL", "R_LMAL")})
    edit(lines)
    with pytest.raises(C3DError, match=msg) as info:
        read_trc(_write(tmp_path / "bad.trc", "\n".join(lines)))
    assert "bad.trc" in str(info.value)


# --- formats, conventions, marker sets ---------------------------------------------------------------------
@pytest.mark.parametrize("suffix, preset, up, facing, units, rate", [
    (".trc", "plugin_gait", "y", "x", "mm", 100.0),      # Plug-in Gait labels, OpenSim's y up, 100 Hz
    (".trc", "opensim", "y", "-x", "m", 100.0),          # hip-joint centres, calcaneus/toe, facing -x, metres
    (".c3d", "opensim", "z", "x", "mm", 50.0),
    (".c3d", "plugin_gait", "z", "-x", "mm", 1000.0),
    (".csv", "paper", "z", "x", "mm", 240.0),            # the paper's set, the documented CSV
])
def test_every_format_and_convention_gives_the_true_angles(tmp_path, single, suffix, preset, up, facing, units, rate):
    tr, pts = single
    table = load_marker_table(preset)
    step = 240.0 / rate
    if rate <= 240.0:
        idx = np.round(np.arange(0, tr.t.size - 1, step)).astype(int)
        q_true, t_true = tr.q[idx], tr.t[idx]
        lab = {k: v[idx] for k, v in pts.items()}
    else:                                               # 1000 Hz: the body model at the finer times
        t_true = np.arange(0, tr.t[-1], 1 / rate)
        q_true = np.column_stack([np.interp(t_true, tr.t, tr.q[:, j]) for j in range(3)])
        lab = marker_trajectories(SUBJ, q_true, extra=True)
    lab = lab_markers(lab, up=up, facing=facing, table=table)
    f = write_recording(tmp_path / f"t{suffix}", lab, rate, units=units)
    tab = replace(table, frame_rate_hz=rate)
    s = sagittal_trial(read_trial_file(f, tab), tab)
    assert s.rate == 240.0 and s.meta["vertical"] == up and s.meta["rate_in"] == rate
    q = np.column_stack([np.interp(t_true, s.t, s.angles()[:, j]) for j in range(3)])
    assert _rms_deg(q, q_true, slice(int(0.2 * rate), -int(0.2 * rate))) < 0.3
    assert (s.notes == []) == (preset != "paper" or facing == "x")        # auto axes: facing -x needs no note


def test_harrington_by_hand():
    """PW 0.25 m, PD 0.16 m, pelvis axes = lab axes (x forward, y left, z up): the centres by the published
    equations, worked out by hand."""
    l_asis, r_asis, psis = np.array([[0, 0.125, 1.0]]), np.array([[0, -0.125, 1.0]]), np.array([[-0.16, 0, 1.0]])
    h = harrington_hjc(l_asis, r_asis, psis, np.array([0, 0, 1.0]))
    # x = -0.24 * 160 - 9.9 = -48.3 mm; y (up) = -0.30 * 250 - 10.9 = -85.9 mm; z = 0.33 * 250 + 7.3 = 89.8 mm
    np.testing.assert_allclose(h["R"][0], [-0.0483, -0.0898, 1.0 - 0.0859], atol=1e-9)
    np.testing.assert_allclose(h["L"][0], [-0.0483, 0.0898, 1.0 - 0.0859], atol=1e-9)


def test_hip_from_asis_psis_and_from_hjc_is_the_true_hip(single):
    tr, pts = single
    truth = sagittal_trial(MarkerData(pts, 240.0, "paper"))
    for preset in ("plugin_gait", "opensim"):
        table = load_marker_table(preset)
        s = sagittal_trial(MarkerData(lab_markers(pts, table=table), 240.0, preset), table)
        assert np.abs(s.points["hip"] - truth.points["hip"]).max() < 1e-3, preset
        assert np.abs(s.points["knee"] - truth.points["knee"]).max() < 1e-9, preset
    assert s.meta["points"] == {"ankle": "LMAL", "knee": "LEPI", "hip": "HJC", "shoulder": "ACRO", "foot": "HEEL+TOE"}
    # the opensim set without its HJC markers falls back to its second alternative, ASIS+PSIS
    table = load_marker_table("opensim")
    lab = {k: v for k, v in lab_markers(pts, table=table).items() if "HJC" not in k}
    assert sagittal_trial(MarkerData(lab, 240.0, "nohjc"), table).meta["points"]["hip"] == "ASIS+PSIS"


def test_missing_points_and_bad_tables_are_named(tmp_path, single):
    tr, pts = single
    table = load_marker_table("plugin_gait")
    lab = {k: v for k, v in lab_markers(pts, table=table).items() if k not in ("LHEE", "RHEE")}
    with pytest.raises(C3DError, match=r"nofoot: no markers for the foot: tried any two of HEEL \(labels 'LHEE', "
                                       r"'RHEE'\); MT2 \(labels 'LTOE', 'RTOE'\); labels in the file: C7, LANK"):
        sagittal_trial(MarkerData(lab, 240.0, "nofoot"), table)
    lab = {k: v for k, v in lab_markers(pts, table=table).items() if k != "RASI"}
    with pytest.raises(C3DError, match="no markers for the hip: tried ASIS\\+PSIS"):
        sagittal_trial(MarkerData(lab, 240.0, "noasis"), table)
    base = (ROOT / "humans" / "markers" / "opensim.toml").read_text()
    for text, msg in ((base.replace('hip = ["HJC", "ASIS+PSIS"]', 'hip = ["ACRO"]'), "hip: ACRO is not one of GTRO, HJC"),
                      (base.replace('foot = ["HEEL", "TOE"]', 'foot = ["HEEL"]'), "foot needs at least two of"),
                      (base.replace('[points]', '[points]\nelbow = ["ELB"]'), "unknown point\\(s\\) elbow"),
                      (base.replace('L_HJC = "L_HJC"', 'L_HIP = "x"'), "unknown marker\\(s\\) L_HIP"),
                      (base.replace('vertical_axis = "auto"', 'vertical_axis = "up"'), "vertical_axis = 'up': use x"),
                      (base.replace('max_gap_s = 0.1', 'max_gap_s = "1"'), "max_gap_s = '1' must be a number")):
        with pytest.raises(MarkerTableError, match=msg):
            load_marker_table(_write(tmp_path / "t.toml", text))


def test_gaps_in_seconds_at_any_rate(single):
    tr, pts = single
    table = load_marker_table("opensim")                       # max_gap_s = 0.1: 24 frames at 240 Hz
    lab = lab_markers(pts, table=table)
    lab["L_knee_lat"][100:124] = np.nan
    sagittal_trial(MarkerData(lab, 240.0, "ok"), table)
    lab["L_knee_lat"][100:125] = np.nan
    with pytest.raises(C3DError, match=r"gap: marker L_LEPI is missing in frames 101..125 \(25 frames\); gaps of at "
                                       r"most 24 frames"):
        sagittal_trial(MarkerData(lab, 240.0, "gap"), table)
    assert table.gap_limit(1000.0) == 100 and load_marker_table().gap_limit(1000.0) == 10


def test_given_axes_that_the_data_contradict_are_refused_with_the_evidence(single):
    tr, pts = single
    paper = load_marker_table()
    yup = lab_markers({k: pts[k] for k in pts if k in paper.labels}, up="y")
    with pytest.raises(C3DError, match=r"yup: the marker table says vertical_axis = z, but the markers of this trial "
                                       r"are spread most along y \(.*x: 0.\d\d m, y: 1.\d\d m, z: 0.\d\d m"):
        sagittal_trial(MarkerData(yup, 240.0, "yup"), paper)
    assert sagittal_trial(MarkerData(yup, 240.0, "ok"), replace(paper, vertical_axis="y", forward_axis="x")).meta[
        "vertical"] == "y"
    with pytest.raises(C3DError, match=r"side: the marker table says forward_axis = y, but heel to toe points along x "
                                       r"\(foot vector x: \+\d+ mm"):
        sagittal_trial(MarkerData({k: pts[k] for k in paper.labels}, 240.0, "side"), replace(paper, forward_axis="y"))


# --- repeated stand-ups, force plates, subjects --------------------------------------------------------------
@pytest.fixture(scope="module")
def sts5(tmp_path_factory):
    """The five-times sit-to-stand test: TRC, y up, 100 Hz, Plug-in Gait labels, GRF in a .mot."""
    d = tmp_path_factory.mktemp("sts5")
    truth = write_lab_session(d)
    return d, truth, process_folder(d)


def test_five_rises_are_found_and_the_sit_downs_skipped(sts5, tmp_path):
    d, truth, res = sts5
    (name, rec), = truth.items()
    seg = res.segmentation[name]
    assert len(seg.rises) == 5 and seg.sit_downs == 5
    assert any(f"{name}: 5 rise(s) used as trials, 5 sit-down(s) skipped" in n for n in res.notes)
    err = np.array([[r.onset - a, r.seat_off - b, r.end - c] for r, (a, b, c) in zip(seg.rises, rec.rises)])
    assert np.abs(err).max() < 0.05                         # onset, seat-off and end within 50 ms of the truth
    assert sorted(res.trials) == [f"{name}#{k}" for k in range(1, 6)] and len(res.subjects[0].trials) == 5
    from humans.plots import plot_segmentation
    assert plot_segmentation(tmp_path / "seg.png", seg).stat().st_size > 10_000


def test_force_plates_cop_against_the_pendulum_zmp(sts5, tmp_path):
    d, truth, res = sts5
    assert sorted(res.force_plates) == sorted(res.trials)
    for c in res.force_plates.values():          # the synthetic plates carry the pendulum's own ZMP
        assert c.rmse < 0.08 and c.rmse_after_seat_off < 0.05
    single = write_lab_session(tmp_path / "one", reps=1, fmt="c3d", up="z")      # a C3D force plate
    one = process_folder(tmp_path / "one")
    (c,) = one.force_plates.values()
    assert c.rmse < 0.02
    from humans.plots import plot_cop_vs_zmp
    assert plot_cop_vs_zmp(tmp_path / "cop.png", res.force_plates.values()).stat().st_size > 10_000
    del single


def test_c3d_force_plate_read_back_by_ezc3d_and_mot_plates_combined(tmp_path, single):
    """ezc3d (an independent implementation of the C3D type-2 plate) returns the CoP that was written, and
    so does the reader's own computation (humans.c3d._own_plates), also for a plate with ORIGIN not 0; the
    force read is the reaction written (the file holds the force on the plate); a .mot with two plates
    sharing the load gives the same CoP and the summed force."""
    import ezc3d
    from humans.c3d import _ezc3d_plates, _own_plates
    tr, pts = single
    force, cop = synthetic_forces(SUBJ, tr.t, tr.q)
    for up in ("z", "y"):
        lab = lab_markers(pts, up=up)
        f, c = (lab_markers({"v": v}, up=up)["v"] for v in (force, cop))
        write_recording(tmp_path / f"fp_{up}.c3d", lab, 240.0, forces=(f, c))
        md = read_markers(tmp_path / f"fp_{up}.c3d")
        np.testing.assert_allclose(md.forces.cop, c, atol=1e-6)
        np.testing.assert_allclose(md.forces.force, f, rtol=1e-5, atol=1e-3)
        (ez_f, ez_c), = _ezc3d_plates(ezc3d.c3d(str(tmp_path / f"fp_{up}.c3d"), extract_forceplat_data=True))
        np.testing.assert_allclose(ez_c, c, atol=1e-6)
        (my_f, my_c), = _own_plates(ezc3d.c3d(str(tmp_path / f"fp_{up}.c3d")), "mm")
        np.testing.assert_allclose(my_c, ez_c, atol=1e-9)
        np.testing.assert_allclose(my_f, ez_f, atol=1e-6)
    c3 = ezc3d.c3d(str(tmp_path / "fp_z.c3d"))
    c3["parameters"]["FORCE_PLATFORM"]["ORIGIN"]["value"] = np.array([[0.0], [0.0], [-40.0]])
    c3.write(str(tmp_path / "origin.c3d"))
    (my_f, my_c), = _own_plates(ezc3d.c3d(str(tmp_path / "origin.c3d")), "mm")
    (ez_f, ez_c), = _ezc3d_plates(ezc3d.c3d(str(tmp_path / "origin.c3d"), extract_forceplat_data=True))
    np.testing.assert_allclose(my_c, ez_c, atol=1e-9)
    shifted = read_markers(tmp_path / "origin.c3d").forces.cop           # ezc3d: the 40 mm lever of F_x
    ok = np.abs(force[:, 2]) > 100
    np.testing.assert_allclose(shifted[ok, 0], cop[ok, 0] - 0.040 * force[ok, 0] / force[ok, 2], atol=1e-6)
    write_grf(tmp_path / "g.mot", tr.t, force, cop, plates=2)
    g = read_grf(tmp_path / "g.mot")
    np.testing.assert_allclose(g.force, force, atol=2e-5)
    np.testing.assert_allclose(g.cop, cop, atol=2e-6)
    text = (tmp_path / "g.mot").read_text().replace("endheader", "end")
    with pytest.raises(C3DError, match="no 'endheader' line"):
        read_grf(_write(tmp_path / "bad.mot", text))
    lines = (tmp_path / "g.mot").read_text().split("\n")
    lines[9] = lines[9].replace("\t", "\tx", 1)
    with pytest.raises(C3DError, match=r"bad.mot:10: column 2 \(ground_force_vx\) = 'x.*' is not a number"):
        read_grf(_write(tmp_path / "bad.mot", "\n".join(lines)))


def test_subjects_from_c3d_metadata_and_units_checked(tmp_path, single):
    tr, pts = single
    from humans.c3d import write_markers
    write_markers(tmp_path / "S7_01.c3d", pts, 240.0, meta={"mass_kg": SUBJ.mass * 1000, "height_m": SUBJ.height})
    res = process_folder(tmp_path)                                     # no subjects.csv: from the file
    assert res.pendulums["S7"].subject.mass == pytest.approx(SUBJ.mass) and res.subjects[0].subject == "S7"
    write_markers(tmp_path / "S7_01.c3d", pts, 240.0, meta={"mass_kg": 7.0, "height_m": SUBJ.height})
    with pytest.raises(C3DError, match="S7_01.c3d: the file's mass = 7 is not a human body mass in any unit"):
        process_folder(tmp_path)
    (tmp_path / "S7_01.c3d").unlink()
    write_markers(tmp_path / "S7_01.c3d", pts, 240.0, meta={"mass_kg": 90.0, "height_m": 179.0})
    (tmp_path / "subjects.csv").write_text(f"id,mass_kg,height_m\nS7,{SUBJ.mass},{SUBJ.height}\n")
    res = process_folder(tmp_path)
    assert any("the file's mass 90 differs from the subject table's 68.3" in n for n in res.notes)
    assert not any("height" in n for n in res.notes)                  # 179 cm = the table's 1.79 m


# --- likeness ---------------------------------------------------------------------------------------------
def test_likeness_of_a_human_like_plan_and_of_a_trunk_behind_plan(sts5):
    from humans.likeness import human_kinematics, likeness, plan_kinematics
    d, truth, res = sts5
    hum = human_kinematics(res)
    assert len(hum) == 5
    tr = synthetic_pendulum_trials("X", 1, np.random.default_rng(3))[0]
    good = likeness(plan_kinematics(tr.t, tr.q), hum)
    back = tr.q.copy()
    back[:, 2] = tr.q[-1, 2] - np.radians(30) * np.sin(np.pi * np.clip((tr.t - 0.3) / 2.0, 0, 1))
    bad = likeness(plan_kinematics(tr.t, back), hum)
    # the truth: the humans lean ~44 deg forward at lift-off (synthetic._style), the second plan leans back
    assert 35 < good.human_trunk_at_seat_off_deg[0] < 55 and 35 < good.trunk_at_seat_off_deg < 55
    assert bad.trunk_at_seat_off_deg < 10 and bad.rmse_deg["trunk"] > 3 * good.rmse_deg["trunk"]
    assert 0.25 <= good.human_seat_off_fraction[0] <= 0.45 and 0.2 < good.seat_off_fraction < 0.5
    assert set(good.as_dict()) >= {"rmse_deg", "trunk_lean_at_seat_off_deg", "seat_off_fraction"}
    with pytest.raises(ValueError, match="a plan is t"):
        plan_kinematics(tr.t, tr.q[:, :2])
    from humans.likeness import seat_off_from_seat_force
    force = np.column_stack([np.zeros_like(tr.t), np.where(tr.t < 1.0, 30.0, 0.0)])
    assert seat_off_from_seat_force(tr.t, force) == pytest.approx(tr.t[tr.t >= 1.0][0])
    assert seat_off_from_seat_force(tr.t, force + 1) is None


# --- CLI ----------------------------------------------------------------------------------------------------
def test_cli_demonstrations_on_a_mixed_folder(tmp_path, capsys, monkeypatch):
    lab = tmp_path / "lab"
    write_lab_session(lab, subjects=COHORT[:1], table_file=False)                       # P1: TRC + .mot
    write_lab_session(lab, subjects=COHORT[1:2], fmt="c3d", up="z", facing="-x", reps=1, table_file=False,
                      subject_table=False, seed=5)                                      # P2: C3D, single rise
    (lab / "subjects.csv").write_text("id,mass_kg,height_m\nP1,68.3,1.79\nP2,60.9,1.68\n")
    from standup.cli import main
    monkeypatch.chdir(tmp_path)
    assert main(["demonstrations", "--trials", str(lab), "--markers", "plugin_gait", "--runs", str(tmp_path / "runs")]) == 0
    out = next((tmp_path / "runs").iterdir())
    for f in ("fig3_cop_vs_zmp.png", "segmentation_P1_sts5.png", "target_profile.csv"):
        assert (out / f).is_file(), f
    assert "5 rise(s) used as trials, 5 sit-down(s) skipped" in capsys.readouterr().out
    # the report shows the segmentation and the force-plate check, with the RMSE
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text()
    assert "<img src='segmentation_P1_sts5.png'" in html and "<img src='fig3_cop_vs_zmp.png'" in html
    assert "Force plates in 6 trials: RMSE of the measured centre of pressure" in html
    # exit code 2 and no traceback, in a process of its own as a user runs it
    p = subprocess.run([sys.executable, "-m", "standup.cli", "demonstrations", "--trials", str(lab), "--markers",
                        str(tmp_path / "none.toml"), "--runs", str(tmp_path / "runs")], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert p.returncode == 2 and "none.toml: no such marker table" in p.stderr and "Traceback" not in p.stderr


def test_tutorial_6_runs_and_reads_its_lab_session(tmp_path, monkeypatch, capsys):
    import runpy
    script = ROOT / "docs" / "tutorials" / "06_bring_your_own_recordings.py"
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setattr(sys, "argv", [str(script), str(tmp_path)])
    ns = runpy.run_path(str(script), run_name="__main__")
    res = ns["res"]
    assert len(res.subjects) == 3 and len(res.trials) == 11            # 5 + 5 rises in TRC, 1 in C3D
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["cop_vs_zmp.png", "segmentation_P1_sts5.png",
                                                               "segmentation_P2_sts5.png"]
    assert "P3_sts1.c3d: onset/seat-off/end" in capsys.readouterr().out


def test_onset_and_end_of_every_single_trial_against_the_truth(tmp_path):
    """P1's 20 trials of the built-in cohort: the rule once put three of the 160 onsets at t = 0 (a filter
    transient at the file's start counted as movement); now each is within 25 ms of the generator's.  The end
    comes before the generator's (the clamped spline creeps into standing slower than 5 deg/s), < 0.12 s."""
    from humans.synthetic import write_synthetic_cohort
    truth = write_synthetic_cohort(tmp_path, n_trials=20, subjects=COHORT[:1], force_plates=False)
    res = process_folder(tmp_path)
    for name, tr in truth.items():
        _, _, onset, end = res.trials[name]
        assert abs(onset - tr.meta["onset_t"]) < 0.025 and 0 < tr.meta["end_t"] - end < 0.12, name


def test_a_cutoff_above_nyquist_and_a_recording_of_an_unlisted_subject_are_not_silent(tmp_path):
    """The probe's silent cases: a marker table's cut-off at or above the recording's Nyquist frequency
    (it was clipped to 0.99 x Nyquist, moving the target profile by up to 0.47) is refused with the
    file and both frequencies; a recording whose subject the table does not list is noted, not lost."""
    lab = tmp_path / "lab"
    write_lab_session(lab, subjects=COHORT[:2], reps=1, forces=False)
    from humans.cohort import process_folder
    table = (lab / "markers.toml").read_text()
    (lab / "markers.toml").write_text(table.replace("cutoff_hz = 6.0", "cutoff_hz = 80.0"))
    assert "cutoff_hz = 80.0" in (lab / "markers.toml").read_text()
    with pytest.raises(C3DError, match=r"cutoff_hz = 80 Hz is not below the Nyquist frequency of this 100 Hz "
                                       r"recording \(50 Hz\)"):
        process_folder(lab)
    (lab / "markers.toml").write_text(table)
    rows = (lab / "subjects.csv").read_text().splitlines()
    (lab / "subjects.csv").write_text("\n".join(rows[:1] + rows[2:]) + "\n")     # drop the first subject
    res = process_folder(lab)
    dropped = rows[1].split(",")[0]
    assert len(res.subjects) == 1
    assert any(f"not used: no subject {dropped!r} in the subject table" in n for n in res.notes), res.notes


def test_a_marker_label_the_file_lacks_is_said_when_the_other_side_is_used(tmp_path):
    """The probe's silent case: a table label not in the file (L_KNE = "LKNEE" for a file with LKNE) made
    the knee come from the right marker alone, moving the target by 0.031, with no note; now noted."""
    lab = tmp_path / "lab"
    write_lab_session(lab, subjects=COHORT[:1], reps=1, forces=False)
    table = lab / "markers.toml"
    table.write_text(table.read_text().replace('L_KNE = "LKNE"', 'L_KNE = "LKNEE"'))
    res = process_folder(lab)
    assert any("the knee from one side only (R_KNE): L_KNE (label 'LKNEE') not in the file" in n
               for n in res.notes), res.notes


def test_a_force_plate_file_that_does_not_cover_a_rise_is_said(tmp_path):
    """The probe's silent case: a .mot cut short dropped a trial's CoP-vs-ZMP check without a word;
    now the trial's check is left out with a note naming the plate's and the rise's time spans."""
    lab = tmp_path / "lab"
    write_lab_session(lab, subjects=COHORT[:1], reps=2)
    mot = next(lab.glob("*.mot"))
    lines = mot.read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader") + 2   # + the column names
    keep = head + (len(lines) - head) // 3
    text = "\n".join(lines[:keep]) + "\n"
    mot.write_text(text.replace(f"nRows={len(lines) - head}", f"nRows={keep - head}"))
    res = process_folder(lab)
    notes = [n for n in res.notes if "no force-plate check" in n]
    assert notes and "do not cover the rise" in notes[0], res.notes
    assert len(res.force_plates) < 2


def test_a_mot_header_that_disagrees_with_its_rows_is_noted(tmp_path, single):
    tr, _ = single
    force, cop = synthetic_forces(SUBJ, tr.t, tr.q)
    write_grf(tmp_path / "g.mot", tr.t, force, cop)
    assert read_grf(tmp_path / "g.mot").notes == []
    text = (tmp_path / "g.mot").read_text()
    k = len(tr.t)
    assert f"nRows={k}" in text
    g = read_grf(_write(tmp_path / "h.mot", text.replace(f"nRows={k}", f"nRows={k + 5}")))
    assert g.notes == [f"{tmp_path / 'h.mot'}: nRows = {k + 5} in the header, {k} rows: used the rows"]
    np.testing.assert_allclose(g.force, force, atol=2e-5)
