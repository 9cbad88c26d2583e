"""TRC Time and OpenSim .mot cases next to probe11's findings 5, 6, 13, 14 and 16: what a rounded Time
column must still refuse, the further .mot bugs found while fixing them (a plate tag inside the name, a
plate without its CoP columns, two plates under one name, a loaded plate without its CoP), and how a
.mot beside a TRC is put on the TRC's clock.  TRC and .mot files are written line by line here; expected
values are worked out by hand in the comments."""
from pathlib import Path

import numpy as np
import pytest

from humans.anthropometry import COHORT
from humans.bodymodel import marker_trajectories
from humans.c3d import C3DError, write_markers
from humans.cohort import process_folder, read_trial_file
from humans.markers import load_marker_table
from humans.synthetic import lab_markers, synthetic_pendulum_trials
from humans.trc import read_grf, read_trc, write_trc

SUBJ = COHORT[0]
PIG = load_marker_table("plugin_gait")


def _trc(path, times, rate_text="100.00", n_markers=2, sep="\t", frames=None, row_sep=None):
    """A small TRC: ``times`` as written (strings), markers at (k + 1, 2k, 3k) mm in row k."""
    k = len(times)
    frames = frames or [str(i + 1) for i in range(k)]
    labels = [f"M{j}" for j in range(n_markers)]
    rs = row_sep or sep
    lines = [sep.join(["PathFileType", "4", "(X/Y/Z)", Path(path).name]),
             sep.join(["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units"]),
             sep.join([rate_text, rate_text, str(k), str(n_markers), "mm"]),
             sep.join(["Frame#", "Time"] + [x for lab in labels for x in (lab, "", "")]),
             sep.join(["", ""] + [f"{a}{j + 1}" for j in range(n_markers) for a in "XYZ"]), ""]
    for i in range(k):
        lines.append(rs.join([frames[i], times[i]] + [f"{v:.3f}" for _ in labels for v in (i + 1, 2 * i, 3 * i)]))
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


# --- finding 5: a rounded Time column, and what must still be refused -------------------------------------
def test_a_rounded_time_column_still_refuses_a_skipped_or_repeated_frame(tmp_path):
    rate, k = 240.0, 200
    times = [f"{i / rate:.3f}" for i in range(k)]
    assert read_trc(_trc(tmp_path / "ok.trc", times, "240.00")).n_frames == k
    skipped = times[:100] + [f"{(i + 1) / rate:.3f}" for i in range(100, k)]        # Frame# renumbered
    with pytest.raises(C3DError, match=r"skip.trc:107: Time steps from 0.412 s to 0.421 s between frames 100 and "
                                       r"101"):                                    # 99/240 = 0.4125, 101/240
        read_trc(_trc(tmp_path / "skip.trc", skipped, "240.00"))
    repeated = times[:100] + [f"{(i - 1) / rate:.3f}" for i in range(100, k)]
    with pytest.raises(C3DError, match=r"rep.trc:107: Time steps from 0.412 s to 0.412 s"):
        read_trc(_trc(tmp_path / "rep.trc", repeated, "240.00"))


def test_a_time_column_that_drifts_from_data_rate_is_refused(tmp_path):
    # DataRate 120.00 (exact) but the times run at 119.88 Hz: frame 2 is at 1/119.88 = 0.008342 s, off
    # 1/119.88 - 1/120 = 8.3e-6 s from DataRate's 0.008333 s, beyond the 5e-7 s rounding of 6 decimals
    # (+ 1e-6 s float noise), far less than a frame: a drift, not a skipped frame
    times = [f"{i / 119.88:.6f}" for i in range(600)]
    with pytest.raises(C3DError, match=r"drift.trc:8: Time = 0.008342 s at frame 2, 1 frame\(s\) after Time 0 s: "
                                       r"DataRate = 120 Hz says 0.00833333 s .* the Time column runs at 119.88 Hz"):
        read_trc(_trc(tmp_path / "drift.trc", times, "120.00"))


def test_a_data_rate_written_rounded_is_taken_as_rounded(tmp_path):
    # NTSC-locked 60000/1001 = 59.94006 Hz written as 59.94: after 6000 frames the times drift 1e-4 s from
    # k / 59.94, within 6000 * 0.005 / 59.94^2 = 8.3e-3 s, the rounding of '59.94'
    times = [f"{i * 1001 / 60000:.6f}" for i in range(6000)]
    md = read_trc(_trc(tmp_path / "ntsc.trc", times, "59.94"))
    assert md.rate == 59.94 and md.n_frames == 6000


def test_a_time_column_too_coarse_to_check_is_said(tmp_path):
    times = [f"{i / 240:.2f}" for i in range(100)]       # 0.01 s steps at 240 Hz (a frame: 0.0042 s)
    md = read_trc(_trc(tmp_path / "coarse.trc", times, "240.00"))
    assert any("too coarse at 240 Hz" in n for n in md.notes), md.notes


def test_an_empty_time_or_a_fractional_frame_is_refused(tmp_path):
    times = [f"{i / 100:.4f}" for i in range(20)]
    with pytest.raises(C3DError, match=r"t.trc:11: column 2 \(Time\) = '': every frame needs its time"):
        read_trc(_trc(tmp_path / "t.trc", times[:4] + [""] + times[5:]))
    frames = [str(i + 1) for i in range(20)]
    frames[4] = "5.5"
    with pytest.raises(C3DError, match=r"f.trc:11: column 1 \(Frame#\) = '5.5' is not a frame number"):
        read_trc(_trc(tmp_path / "f.trc", times, frames=frames))


def test_the_first_time_is_kept(tmp_path):
    times = [f"{0.25 + i / 100:.2f}" for i in range(20)]
    assert read_trc(_trc(tmp_path / "t.trc", times)).meta["first_time"] == 0.25


# --- finding 6: space-separated lines ---------------------------------------------------------------------
def test_space_separated_lines_are_named(tmp_path):
    times = [f"{i / 100:.2f}" for i in range(20)]
    with pytest.raises(C3DError, match=r"h.trc:2: no tab in this line \(header keys\): a TRC file is tab-separated"):
        read_trc(_trc(tmp_path / "h.trc", times, sep=" "))
    with pytest.raises(C3DError, match=r"r.trc:7: no tab in this line \(frame's fields\)"):
        read_trc(_trc(tmp_path / "r.trc", times, row_sep=" "))


# --- finding 13 and the further .mot bugs -----------------------------------------------------------------
def _mot(path, cols, rows):
    Path(path).write_text(f"{Path(path).name}\nversion=1\nnRows={len(rows)}\nnColumns={len(cols)}\nendheader\n"
                          + "\t".join(cols) + "\n" + "\n".join("\t".join(f"{v:g}" for v in r) for r in rows) + "\n")
    return Path(path)


def _two_plates(tag_r, tag_l):
    return ["time"] + [f"{tag}{a}{b}" for tag in (tag_r, tag_l) for a in "vp" for b in "xyz"]


def test_plate_tags_inside_the_name_as_opensim4_writes_them(tmp_path):
    cols = _two_plates("ground_force_r_", "ground_force_l_")
    # right: 300 N up at x = 0.1; left: 100 N up at x = 0.3 -> 400 N, CoP (0.1 * 300 + 0.3 * 100) / 400 = 0.15
    rows = [[0.0, 0, 300, 0, 0.1, 0, 0, 0, 100, 0, 0.3, 0, 0], [0.01, 0, 300, 0, 0.1, 0, 0, 0, 100, 0, 0.3, 0, 0]]
    g = read_grf(_mot(tmp_path / "g.mot", cols, rows))
    np.testing.assert_allclose(g.force[:, 1], 400.0)
    np.testing.assert_allclose(g.cop[:, 0], 0.15)


def test_a_plate_without_its_centre_of_pressure_is_refused_not_dropped(tmp_path):
    cols = _two_plates("ground_force_", "1_ground_force_")[:-3]        # no 1_ground_force_px/py/pz
    rows = [[0.0] + [1.0] * 9, [0.01] + [1.0] * 9]
    with pytest.raises(C3DError, match=r"g.mot:6: plate 1_ground_force_\*: has 1_ground_force_vx, "
                                       r"1_ground_force_vy, 1_ground_force_vz but not 1_ground_force_px"):
        read_grf(_mot(tmp_path / "g.mot", cols, rows))


def test_two_plates_under_one_name_are_refused(tmp_path):
    cols = _two_plates("ground_force_", "ground_force_")
    rows = [[0.0] + [1.0] * 12, [0.01] + [1.0] * 12]
    with pytest.raises(C3DError, match=r"g.mot:6: column ground_force_vx appears twice \(columns 2 and 8\)"):
        read_grf(_mot(tmp_path / "g.mot", cols, rows))


def test_a_time_column_that_goes_back_names_its_line(tmp_path):
    rows = [[t, 0, 500, 0, 0.1, 0, 0] for t in (0.0, 0.01, 0.02, 0.01)]
    with pytest.raises(C3DError, match=r"g.mot:10: time = 0.01 after 0.02: the time column must increase"):
        read_grf(_mot(tmp_path / "g.mot", _two_plates("ground_force_", "X")[:7], rows))


def test_a_loaded_plate_without_its_cop_leaves_the_cop_unknown(tmp_path):
    # row 2: plate 1 carries 300 N but its CoP is NaN: the combined CoP is unknown, not
    # (0 * 300 + 0.3 * 100) / 400 = 0.075 (nan_to_num: plate 1 at the origin)
    rows = [[0.0, 0, 300, 0, 0.1, 0, 0, 0, 100, 0, 0.3, 0, 0],
            [0.01, 0, 300, 0, float("nan"), 0, 0, 0, 100, 0, 0.3, 0, 0]]
    g = read_grf(_mot(tmp_path / "g.mot", _two_plates("ground_force_", "1_ground_force_"), rows))
    assert g.cop[0, 0] == pytest.approx(0.15) and np.isnan(g.cop[1]).all()


def test_a_mot_with_its_cop_in_millimetres_is_said(tmp_path):
    # the CoP walks 100..300 mm during the rise, written in mm: read as metres its 1..99 % spread is
    # (298 - 102) = 196 m (np.percentile interpolates: 100 + 2 * 1 = 102, 100 + 2 * 99 = 298)
    rows = [[i / 100, 0, 700, 0, 100 + 2 * i, 0, 50] for i in range(101)]
    g = read_grf(_mot(tmp_path / "g.mot", _two_plates("ground_force_", "X")[:7], rows))
    assert any("spans 196 m" in n and "millimetres?" in n for n in g.notes), g.notes
    rows = [[i / 100, 0, 700, 0, (100 + 2 * i) / 1000, 0, 0.05] for i in range(101)]
    g = read_grf(_mot(tmp_path / "m.mot", _two_plates("ground_force_", "X")[:7], rows))
    assert g.notes == [] and g.cop[-1, 0] == 0.3


# --- finding 14: the .mot on the TRC's clock --------------------------------------------------------------
def _trial(rate=100.0, seed=7):
    tr = synthetic_pendulum_trials(SUBJ.id, 1, np.random.default_rng(seed))[0]
    t = np.arange(0, tr.t[-1], 1 / rate)
    q = np.column_stack([np.interp(t, tr.t, tr.q[:, j]) for j in range(3)])
    return t, q


def _trc_from(path, t, q, t0, rate=100.0):
    write_trc(path, lab_markers(marker_trajectories(SUBJ, q, extra=True), up="y", table=PIG), rate)
    text = Path(path).read_text().splitlines()
    for i in range(6, len(text)):                      # the capture's clock: t0 + k / rate
        cells = text[i].split("\t")
        cells[1] = f"{t0 + (i - 6) / rate:.6f}"
        text[i] = "\t".join(cells)
    Path(path).write_text("\n".join(text) + "\n")


def _grf_rows(t):
    return [[x, 0, 700, 0, 0.05, 0, 0] for x in t]


def test_a_mot_on_the_trcs_clock_is_shifted_with_it(tmp_path):
    t, q = _trial()
    _trc_from(tmp_path / "P1_01.trc", t, q, 0.2)
    _mot(tmp_path / "P1_01.mot", _two_plates("ground_force_", "X")[:7], _grf_rows(0.2 + t))
    md = read_trial_file(tmp_path / "P1_01.trc", PIG)
    assert md.meta["first_time"] == pytest.approx(0.2)
    np.testing.assert_allclose(md.forces.t, t, atol=1e-9)      # 0.2 + k/100 - 0.2
    assert not any("P1_01.mot" in n for n in md.notes), md.notes


@pytest.mark.parametrize("start, said", [(0.0, "covers only part of P1_01.trc's frames (0.2..")
                                         , (100.0, "does not overlap P1_01.trc's frames (0.2..")])
def test_a_mot_that_cannot_be_matched_in_time_is_said(tmp_path, start, said):
    t, q = _trial()
    _trc_from(tmp_path / "P1_01.trc", t, q, 0.2)
    _mot(tmp_path / "P1_01.mot", _two_plates("ground_force_", "X")[:7], _grf_rows(start + t))  # re-zeroed; elsewhere
    md = read_trial_file(tmp_path / "P1_01.trc", PIG)
    assert any(said in n and "P1_01.mot" in n for n in md.notes), md.notes


@pytest.mark.parametrize("trc0, mot0, said", [
    (0.01, 0.0, "starting 0.01 s (1 TRC frame(s) at 100 Hz) before it"),     # Time = Frame#/DataRate; .mot from 0
    (0.0, 0.02, "starting 0.02 s (2 TRC frame(s) at 100 Hz) after it"),
    (0.2, 0.0, "starting 0.2 s (20 TRC frame(s) at 100 Hz) before it"),        # a trimmed TRC, its .mot re-zeroed
])
def test_a_mot_as_long_as_the_trc_but_frames_apart_is_said_not_shifted(tmp_path, trc0, mot0, said):
    """The .mot has as many rows as the TRC at the same rate, its first at ``mot0``, the TRC's first frame at
    ``trc0``: the same samples on two clocks a frame or more apart, or two windows of one clock; the data
    cannot tell, so the note names both files and the offset, and the .mot stays on the shared clock (its
    time less the TRC's first time: mot0 - trc0 + k / 100)."""
    t, q = _trial()
    _trc_from(tmp_path / "P1_01.trc", t, q, trc0)
    _mot(tmp_path / "P1_01.mot", _two_plates("ground_force_", "X")[:7], _grf_rows(mot0 + t))
    md = read_trial_file(tmp_path / "P1_01.trc", PIG)
    notes = [n for n in md.notes if "P1_01.mot" in n]
    assert len(notes) == 1 and notes[0].startswith(f"{tmp_path / 'P1_01.mot'}: its time ("), notes
    assert said in notes[0] and "P1_01.trc's frames" in notes[0] and "not shifted" in notes[0], notes
    np.testing.assert_allclose(md.forces.t, mot0 - trc0 + t, atol=1e-9)


def test_a_mot_sampled_faster_over_the_same_frames_is_not_said(tmp_path):
    """A 1000 Hz .mot over the TRC's 100 Hz frames, ten samples a frame from the first frame's time (0.01 s:
    Frame#/DataRate): it ends 0.009 s after the last frame and starts with it: the same clock, nothing said."""
    t, q = _trial()
    _trc_from(tmp_path / "P1_01.trc", t, q, 0.01)
    _mot(tmp_path / "P1_01.mot", _two_plates("ground_force_", "X")[:7],
         _grf_rows(0.01 + np.arange(10 * len(t)) / 1000.0))
    md = read_trial_file(tmp_path / "P1_01.trc", PIG)
    assert not any("P1_01.mot" in n for n in md.notes), md.notes
    assert md.forces.t[0] == pytest.approx(0.0, abs=1e-9)


# --- finding 16: a C3D and its export ---------------------------------------------------------------------
def test_a_c3d_and_its_trc_export_the_c3d_is_used_and_said(tmp_path):
    lab = tmp_path / "lab"
    lab.mkdir()
    for i, seed in enumerate((7, 8)):
        t, q = _trial(seed=seed)
        write_markers(lab / f"P1_0{i}.c3d", lab_markers(marker_trajectories(SUBJ, q, extra=True), table=PIG), 100.0)
    t, q = _trial(seed=7)
    write_trc(lab / "P1_00.trc", lab_markers(marker_trajectories(SUBJ, q, extra=True), up="y", table=PIG), 100.0)
    (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")
    res = process_folder(lab, table="plugin_gait")
    assert sorted(res.trials) == ["P1_00.c3d", "P1_01.c3d"]
    assert any("P1_00.c3d: one trial with P1_00.trc" in n and "P1_00.c3d used" in n for n in res.notes), res.notes
    assert not any("no subject" in n for n in res.notes), res.notes


def test_a_trc_gap_written_as_zeros_is_a_gap(tmp_path):
    """A TRC (Cortex and other exporters) may write a missing sample as 0, 0, 0 as a C3D may: read as a
    gap (NaN), as the C3D reader does; a single zero coordinate is a position."""
    from humans.trc import read_trc
    lines = ["PathFileType\t4\t(X/Y/Z)\tz.trc", "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits",
             "100\t100\t3\t1\tmm", "Frame#\tTime\tA\t\t", "\t\tX1\tY1\tZ1", "",
             "1\t0.00\t10\t20\t30", "2\t0.01\t0\t0\t0", "3\t0.02\t0\t5\t0"]
    (tmp_path / "z.trc").write_text("\n".join(lines) + "\n")
    a = read_trc(tmp_path / "z.trc").points["A"]
    np.testing.assert_array_equal(a, [[0.010, 0.020, 0.030], [np.nan] * 3, [0.0, 0.005, 0.0]])
