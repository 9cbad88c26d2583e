"""The ``auto`` marker table: a file's labels matched to the landmarks by name (humans/autolabels.py).

Expected mappings are written out by hand from the marker sets' own documentation (Plug-in Gait's
labels, OpenSim's example-data names, Qualisys' IOR/CAST names); the end-to-end cases compare the
``auto`` table's target with the one the lab's own (hand-written) table gives on the same files."""
import numpy as np
import pytest

from humans.autolabels import match_labels, normalise
from humans.cohort import process_folder, read_trial_file
from humans.markers import MarkerTableError, load_marker_table
from humans.reader import sagittal_trial
from humans.synthetic import synthetic_pendulum_trials, write_lab_session
from test_probe11 import SUBJ, _at, _lab, _write_c3d


def test_plug_in_gait_labels():
    labels = ["LASI", "RASI", "LPSI", "RPSI", "LKNE", "RKNE", "LANK", "RANK", "LHEE", "RHEE", "LTOE", "RTOE",
              "LSHO", "RSHO", "C7", "LTHI", "RTIB", "CLAV", "STRN", "LFHD", "LELB", "*12"]
    got, problems = match_labels(labels)
    assert got == {"L_ASIS": "LASI", "R_ASIS": "RASI", "L_PSIS": "LPSI", "R_PSIS": "RPSI", "L_KNE": "LKNE",
                   "R_KNE": "RKNE", "L_ANK": "LANK", "R_ANK": "RANK", "L_HEEL": "LHEE", "R_HEEL": "RHEE",
                   "L_MT2": "LTOE", "R_MT2": "RTOE", "L_SHO": "LSHO", "R_SHO": "RSHO", "C7": "C7"}
    assert problems == []


def test_opensim_example_qualisys_and_prefixed_labels():
    got, problems = match_labels(["R.ASIS", "L.ASIS", "V.Sacral", "R.Knee.Lat", "L.Knee.Lat", "R.Ankle.Lat",
                                  "L.Ankle.Lat", "R.Heel", "L.Heel", "R.Toe.Tip", "L.Toe.Tip", "R.Acromium",
                                  "L.Acromium", "R.Thigh.Upper", "R.Knee.Med"])
    assert got == {"R_ASIS": "R.ASIS", "L_ASIS": "L.ASIS", "SACR": "V.Sacral", "R_LEPI": "R.Knee.Lat",
                   "L_LEPI": "L.Knee.Lat", "R_LMAL": "R.Ankle.Lat", "L_LMAL": "L.Ankle.Lat", "R_HEEL": "R.Heel",
                   "L_HEEL": "L.Heel", "R_TOE": "R.Toe.Tip", "L_TOE": "L.Toe.Tip", "R_ACRO": "R.Acromium",
                   "L_ACRO": "L.Acromium"} and problems == []
    got, _ = match_labels(["L_IAS", "R_IPS", "L_FLE", "L_FAL", "L_FCC", "L_FM1", "L_FM5", "L_SAE", "CV7", "L_FTC"])
    assert got == {"L_ASIS": "L_IAS", "R_PSIS": "R_IPS", "L_LEPI": "L_FLE", "L_LMAL": "L_FAL", "L_HEEL": "L_FCC",
                   "L_MT1": "L_FM1", "L_MT5": "L_FM5", "L_ACRO": "L_SAE", "C7": "CV7", "L_GTRO": "L_FTC"}
    got, problems = match_labels(["Subject1:LASI", "knee_lat_r", "Left ASIS", "RightHeel", "l-ank"])
    assert got == {"R_LEPI": "knee_lat_r", "R_HEEL": "RightHeel", "L_ANK": "l-ank"}
    assert problems == ["L_ASIS is named by 'Subject1:LASI', 'Left ASIS'"]      # two names: left out, said
    assert normalise("Subject1:L.Knee Lat") == "lkneelat"


def test_two_names_of_one_landmark_are_refused_not_guessed():
    got, problems = match_labels(["LASI", "L_ASIS", "RASI"])
    assert got == {"R_ASIS": "RASI"}
    assert problems == ["L_ASIS is named by 'LASI', 'L_ASIS'"]


def test_the_auto_table_file_checks(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text('auto_labels = true\n[labels]\nL_ASIS = "LASI"\n[points]\nankle=["ANK"]\n')
    with pytest.raises(MarkerTableError, match="auto_labels = true matches each file's labels by name: leave out"):
        load_marker_table(p)
    p.write_text('auto_labels = "yes"\n')
    with pytest.raises(MarkerTableError, match="auto_labels = 'yes' must be true or false"):
        load_marker_table(p)
    p.write_text('auto_labels = true\nrequire_all_labels = true\n[points]\nankle=["ANK"]\n')
    with pytest.raises(MarkerTableError, match="auto_labels = true and require_all_labels = true"):
        load_marker_table(p)
    p.write_text('auto_labels = true\n')
    with pytest.raises(MarkerTableError, match=r"auto_labels = true needs \[points\]"):
        load_marker_table(p)
    assert load_marker_table("auto").auto_labels


_OPENSIM_EXAMPLE = """source = "OpenSim example-data names (hand-written for this test)"
[labels]
L_ASIS = "L.ASIS"
R_ASIS = "R.ASIS"
SACR = "V.Sacral"
L_LEPI = "L.Knee.Lat"
R_LEPI = "R.Knee.Lat"
L_LMAL = "L.Ankle.Lat"
R_LMAL = "R.Ankle.Lat"
L_HEEL = "L.Heel"
R_HEEL = "R.Heel"
L_TOE = "L.Toe.Tip"
R_TOE = "R.Toe.Tip"
L_ACRO = "L.Acromium"
R_ACRO = "R.Acromium"
C7 = "C7"
[points]
ankle = ["LMAL"]
knee = ["LEPI"]
hip = ["ASIS+PSIS"]
shoulder = ["ACRO"]
foot = ["HEEL", "TOE"]
[lab]
vertical_axis = "auto"
forward_axis = "auto"
frame_rate_hz = 100.0
max_gap_frames = 10
cutoff_hz = 6.0
"""


@pytest.mark.parametrize("preset, fmt", [("plugin_gait", "c3d"), ("opensim_example", "trc"), ("paper", "c3d")])
def test_auto_gives_the_labs_own_tables_target(tmp_path, preset, fmt):
    """A lab session under a marker set's labels: the auto table's target equals the lab table's."""
    if preset == "opensim_example":
        preset = tmp_path / "opensim_example.toml"
        preset.write_text(_OPENSIM_EXAMPLE)
    lab = tmp_path / "lab"
    write_lab_session(lab, preset=str(preset), fmt=fmt, reps=2, table_file=False, forces=False,
                      up="z" if preset == "paper" else "y")        # (the paper's table says z up)
    own = process_folder(lab, table=str(preset))
    auto = process_folder(lab, table="auto")
    assert sorted(auto.trials) == sorted(own.trials)
    np.testing.assert_allclose(auto.target.mean, own.target.mean, rtol=1e-9, atol=1e-12)
    assert any("labels matched by name" in n for n in auto.notes)


def test_toe_is_the_second_metatarsal_unless_the_file_names_that_too():
    """Plug-in Gait's LTOE sits on the second metatarsal head; in a file that also has L_MT2 (this tool's
    own names) L_TOE is the toe tip."""
    assert match_labels(["LTOE", "RTOE"])[0] == {"L_MT2": "LTOE", "R_MT2": "RTOE"}
    got, problems = match_labels(["L_MT2", "L_TOE", "R_MT2", "R_TOE"])
    assert got == {"L_MT2": "L_MT2", "L_TOE": "L_TOE", "R_MT2": "R_MT2", "R_TOE": "R_TOE"} and problems == []


@pytest.mark.parametrize("folder", ["lab", "lab: labels matched by name: x"])
def test_the_match_is_said_once_per_distinct_mapping_from_the_trials_metadata(tmp_path, folder):
    """Three C3D files under Plug-in Gait's labels, the third with ``L_KNE`` for ``LKNE``: two distinct matches,
    each said once (the first with "and 1 more file(s)"), in the order of their first files; each trial's
    match is in its metadata.  A folder whose name holds the note's own words changes nothing (the notes
    were grouped by splitting their text at those words: the two files' notes were then said apart)."""
    lab = tmp_path / folder
    lab.mkdir()
    files = []
    for i, tr in enumerate(synthetic_pendulum_trials(SUBJ.id, 3, np.random.default_rng(7))):
        t, q = _at(tr, 100.0)
        labels, xyz = _lab(q)
        if i == 2:
            labels = ["L_KNE" if x == "LKNE" else x for x in labels]
        files.append((_write_c3d(lab / f"P1_0{i + 1}.c3d", labels, xyz * 1e3, 100.0), labels))
    (lab / "subjects.csv").write_text(f"id,mass_kg,height_m\nP1,{SUBJ.mass},{SUBJ.height}\n")

    def text(labels):                                 # the mapping as the note writes it: sorted, repr'd
        return ", ".join(f"{k} = {v!r}" for k, v in sorted(match_labels(labels)[0].items()))
    (f1, pig), _, (f3, own) = files
    assert text(pig) != text(own) and "L_KNE = 'L_KNE'" in text(own)
    res = process_folder(lab, table="auto")
    said = [n for n in res.notes if "labels matched by name" in n]
    assert said == [f"{f1} and 1 more file(s): labels matched by name: {text(pig)}",
                    f"{f3}: labels matched by name: {text(own)}"], said
    auto = load_marker_table("auto")
    assert sagittal_trial(read_trial_file(f3, auto), auto).meta["labels_matched"] == match_labels(own)[0]
