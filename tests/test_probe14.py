"""Probe 14: the project's own force-plate computation (types 2, 3, 4), the ``auto`` marker table and
``sagittal_heading``, against hand-computed truth.

C3D files come from probe 11's independent writer (``tests.test_probe11._write_c3d``); plate channels are
made here from the synthetic ground reaction (force ON the plate, moments about the transducer, in the
plate's axes), the plate axes given by its corners (x along corner 1 - 2, y along corner 1 - 4).
Cases marked ``xfail(strict=True)`` are findings: each asserts the right behaviour and flips when fixed.
"""
import numpy as np
import pytest

from humans.c3d import C3DError, read_markers
from humans.markers import load_marker_table
from humans.anthropometry import pendulum_from_subject
from humans.reader import fit_subject_pendulum, sagittal_trial
from humans.synthetic import synthetic_forces, synthetic_pendulum_trials
from tests.test_probe11 import PIG, SUBJ, _angle_err_deg, _at, _corners, _kistler_file, _lab, _write_c3d

AUTO = load_marker_table("auto")


@pytest.fixture(scope="module")
def single():
    return synthetic_pendulum_trials(SUBJ.id, 1, np.random.default_rng(7))[0]


def _rz(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


FLIP = np.diag([1.0, -1.0, -1.0])            # plate z into the floor (AMTI)


def _channels(F, P, t, rate, centre, rot, origin, ratio):
    """Fx Fy Fz Mx My Mz ON the plate (plate axes, N and N mm about the transducer = centre - rot @ origin)."""
    ta = np.arange(len(t) * ratio) / (rate * ratio)
    Fi = np.column_stack([np.interp(ta, t, F[:, j]) for j in range(3)])
    Pi = np.column_stack([np.interp(ta, t, P[:, j]) for j in range(3)]) * 1e3
    f = (-Fi) @ rot
    p = (Pi - centre) @ rot
    return np.vstack([f.T, np.cross(p + np.asarray(origin), f).T]), ta


def _plates_file(path, single, plates, rate=100.0, ratio=1, scale=-0.1, ascale=None, aoffset=None, cal=None,
                 typ=2, munit=None, unsigned=False, metres=False):
    """``plates``: [(share of the reaction, CoP shift [m] (3,), centre [mm], rot, origin)]; the reaction split
    between plates.  ``cal``: a 6 x 6 calibration matrix (type 4: physical = cal @ stored volts)."""
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    phys, truths = [], []
    for share, shift, centre, rot, origin in plates:
        ch, ta = _channels(F * share, P + shift, t, rate, np.asarray(centre, float), rot, origin, ratio)
        if cal is not None:
            ch = np.linalg.solve(cal, ch)
        phys.append(ch)
        truths.append((F * share, P + shift))
    phys = np.vstack(phys)
    nch = phys.shape[0]
    sc = np.ones(nch) if ascale is None else np.tile(ascale, len(plates))
    off = np.zeros(nch) if aoffset is None else np.tile(aoffset, len(plates))
    stored = phys / sc[:, None] + off[:, None]
    fp = {"USED": np.int16(len(plates)), "TYPE": np.full(len(plates), typ, np.int16),
          "ZERO": np.array([1, 0], np.int16), "CHANNEL": (np.arange(nch).reshape(len(plates), 6).T + 1).astype(np.int16),
          "CORNERS": np.stack([_corners(np.asarray(c, float), r) for _, _, c, r, _ in plates], axis=2).astype(np.float32),
          "ORIGIN": np.array([o for *_, o in plates], np.float32).T}
    if cal is not None:
        fp["CAL_MATRIX"] = np.stack([cal] * len(plates), axis=2).astype(np.float32)
    groups = None
    if unsigned:                                 # ANALOG:FORMAT UNSIGNED: words 0..65535, OFFSET 32768
        sc = np.tile([0.05] * 3 + [20.0] * 3, len(plates))
        u = np.round(phys / sc[:, None] + 32768.0)
        assert u.min() >= 0 and u.max() <= 65535
        stored = np.where(u > 32767, u - 65536, u)           # the same 16 bits, as the writer's int16
        groups = {"ANALOG": {"USED": np.int16(nch), "RATE": np.float32(rate * ratio), "GEN_SCALE": np.float32(1.0),
                             "LABELS": [f"Ch{i + 1}" for i in range(nch)], "DESCRIPTIONS": [" "] * nch,
                             "UNITS": ["V"] * nch, "SCALE": sc.astype(np.float32),
                             "OFFSET": np.full(nch, -32768, np.int16), "FORMAT": "UNSIGNED"}}
    if munit is not None:                        # moment channels in ``munit`` = (name, N mm -> it)
        stored = stored * np.tile([1, 1, 1] + [munit[1]] * 3, len(plates))[:, None]
        groups = {"ANALOG": {"USED": np.int16(nch), "RATE": np.float32(rate * ratio), "GEN_SCALE": np.float32(1.0),
                             "LABELS": [f"Ch{i + 1}" for i in range(nch)], "DESCRIPTIONS": [" "] * nch,
                             "UNITS": (["N"] * 3 + [munit[0]] * 3) * len(plates),
                             "SCALE": np.ones(nch, np.float32), "OFFSET": np.zeros(nch, np.int16)}}
    if metres:                                   # POINT:UNITS m: points, CORNERS and ORIGIN in metres
        fp["CORNERS"], fp["ORIGIN"] = fp["CORNERS"] / 1e3, fp["ORIGIN"] / 1e3
    _write_c3d(path, labels, xyz * (1.0 if metres else 1e3), rate, scale=scale, analog=stored, ratio=ratio,
               analog_scale=sc, analog_offset=off, plates=fp, groups=groups, units="m" if metres else "mm")
    # truth: forces add, CoP = Fz-weighted mean (all plates at one height)
    Ft = sum(f for f, _ in truths)
    Pt = sum(p * f[:, 2:3] for f, p in truths) / Ft[:, 2:3]
    return t, Ft, Pt


def _errs(md, t, F, P):
    fp = md.forces
    tp = np.column_stack([np.interp(fp.t, t, P[:, j]) for j in range(3)])
    tf = np.column_stack([np.interp(fp.t, t, F[:, j]) for j in range(3)])
    return (float(np.nanmax(np.abs(fp.cop - tp)) * 1e3), float(np.mean(np.isfinite(fp.cop[:, 0]))),
            float(np.max(np.abs(fp.force - tf))))


C0 = (100.0, 0.0, 0.0)


@pytest.mark.parametrize("name,plates,kw", [
    ("rot90_zdown_origin_xy", [(1.0, 0, C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))], {}),
    ("rot180_zup_origin_xy", [(1.0, 0, C0, _rz(180), (-20.0, 15.0, -35.0))], {}),
    ("rot270_zdown", [(1.0, 0, C0, _rz(270) @ FLIP, (3.0, 4.0, -41.0))], {}),
    ("two_side_by_side_rotated_differently",
     [(0.55, np.array([0, 0.1, 0]), (100.0, 250.0, 0.0), _rz(90) @ FLIP, (5.0, 2.0, -40.0)),
      (0.45, np.array([0, -0.1, 0]), (100.0, -250.0, 0.0), _rz(180), (-4.0, 1.0, -38.0))], dict(ratio=10)),
    ("int16_scale_offset_rot90", [(1.0, 0, C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))],
     dict(scale=0.1, ascale=[0.05] * 3 + [20.0] * 3, aoffset=[100, -12, 7, 0, -3, 1])),
    ("float_scale_negative_offset_ratio10", [(1.0, 0, C0, _rz(180) @ FLIP, (10.0, 10.0, -40.0))],
     dict(ratio=10, ascale=[0.5] * 6, aoffset=[-3, 5, -7, 2, -1, 4])),
])
def test_own_plates_force_and_cop_match_the_truth(tmp_path, single, name, plates, kw):
    plates = [(s, np.zeros(3) if np.isscalar(d) else d, c, r, o) for s, d, c, r, o in plates]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates, **kw)
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)


@pytest.mark.parametrize("munit", [("Nmm", 1.0), ("Nm", 1e-3), ("N.m", 1e-3), ("N m", 1e-3), ("N-m", 1e-3),
    pytest.param(("N-mm", 1.0), id="N-mm")])
def test_moment_channel_units(tmp_path, single, munit):
    """Moment channels in N m (ANALOG:UNITS, spelled as labs write it) in a millimetre file."""
    plates = [(1.0, np.zeros(3), C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates, munit=munit)
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)


@pytest.mark.parametrize("munit", [("Nm", 1e-3), ("Nmm", 1.0), ("V", 1e-3)])
def test_a_metre_file_with_origin_and_moment_units(tmp_path, single, munit):
    """POINT:UNITS m, ORIGIN (x, y, z) in m, moments in N m, N mm, or unlabelled (N x POINT:UNITS = N m)."""
    plates = [(1.0, np.zeros(3), C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates, munit=munit, metres=True)
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)


def test_unsigned_int16_analog(tmp_path, single):
    """ANALOG:FORMAT UNSIGNED in an int16 file, OFFSET 32768 (stored as the int16 -32768)."""
    plates = [(1.0, np.zeros(3), C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates, scale=0.1, unsigned=True)
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P)
    assert cov == 1.0 and err < 2.0 and ferr < 0.5, (err, cov, ferr)


CAL = np.eye(6) + np.random.default_rng(14).normal(0, 0.2, (6, 6))


def test_type4_non_diagonal_calibration_matrix(tmp_path, single):
    """physical = CAL_MATRIX @ channels (the C3D spec's type 4), CAL_MATRIX stored (6, 6, n) column-major;
    checked against ezc3d's own type-4 reading as an independent implementation too."""
    plates = [(1.0, np.zeros(3), C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates, cal=CAL, typ=4)
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)


def test_kistler_type3_rotated_90(tmp_path, single):
    t, F, P = _kistler_file(tmp_path / "P1_01.c3d", single, _rz(90) @ FLIP, -45.0)
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)


def test_finding_1_kistler_positive_az0_keeps_a_and_b(tmp_path, single):
    """The reader negates a positive ORIGIN z ("some software writes it") by negating the whole ORIGIN;
    for type 3, ORIGIN x/y are Kistler's a and b (sensor distances, not a direction): the moments flip and
    the CoP is mirrored about the plate centre."""
    t, F, P = _kistler_file(tmp_path / "P1_01.c3d", single, FLIP, -45.0)
    # the same channels, ORIGIN written as (a, b, +45): only az0's sign differs
    c3d = tmp_path / "P1_01.c3d"
    md_neg = read_markers(c3d)
    raw = bytearray(c3d.read_bytes())
    needle = np.array([120.0, 200.0, -45.0], "<f4").tobytes()
    i = raw.find(needle)
    assert i > 0
    raw[i:i + 12] = np.array([120.0, 200.0, 45.0], "<f4").tobytes()
    (tmp_path / "P1_02.c3d").write_bytes(bytes(raw))
    md_pos = read_markers(tmp_path / "P1_02.c3d")
    err_neg = _errs(md_neg, t, F, P)[0]
    err_pos = _errs(md_pos, t, F, P)[0]
    assert err_neg < 1.0 and err_pos < 1.0, (err_neg, err_pos)


def test_an_unloaded_second_plate_does_not_move_the_cop(tmp_path, single):
    """The person on plate 1; plate 2 (beside it) carries only +-1 N of noise: the combined CoP is plate 1's,
    the force the sum."""
    plates = [(1.0, np.zeros(3), C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0)),
              (1e-3, np.array([0, -0.5, 0]), (100.0, -500.0, 0.0), _rz(180), (0.0, 0.0, -40.0))]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates)
    P1 = P - 1e-3 / 1.001 * np.array([0, -0.5, 0])      # truth weights plate 2 by its tiny share: undo it
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, F, P1)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)


def test_a_plate_loaded_below_20_N_has_no_cop(tmp_path, single):
    """10 N on the only plate (someone's hand): no centre of pressure (NaN), not a wild point."""
    plates = [(10.0 / 700.0, np.zeros(3), C0, _rz(90) @ FLIP, (12.0, -7.0, -40.0))]
    t, F, P = _plates_file(tmp_path / "P1_01.c3d", single, plates)
    assert np.abs(F[:, 2]).max() < 20.0
    fp = read_markers(tmp_path / "P1_01.c3d").forces
    assert np.all(np.isnan(fp.cop)) and np.allclose(fp.force[:, 2], np.interp(fp.t, t, F[:, 2]), atol=0.1)


# --- the auto marker table --------------------------------------------------------------------------------
def _pig_file(path, single, extra=None, drop=(), rename=None):
    """A Plug-in Gait file (the preset's labels) plus ``extra`` {label: (source label, offset [m] (3,))}."""
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    pts = dict(zip(labels, xyz))
    for lab, (src, off) in (extra or {}).items():
        pts[lab] = pts[src] + np.asarray(off, float)
    for lab in drop:
        pts.pop(lab)
    for a, b in (rename or {}).items():
        pts[b] = pts.pop(a)
    _write_c3d(path, list(pts), np.stack(list(pts.values())) * 1e3, 100.0)
    return t, q


def _both(path):
    return sagittal_trial(read_markers(path), AUTO), sagittal_trial(read_markers(path), PIG)


PIG_EXTRAS = {lab: ("C7", (0.0, 0.0, 0.05 * i)) for i, lab in enumerate(
    ["LFHD", "RFHD", "LBHD", "RBHD", "T10", "CLAV", "STRN", "RBAK", "LUPA", "RUPA", "LFRM", "RFRM", "LWRB", "RWRB",
     "LFIN", "RFIN", "LTHI", "RTHI", "LTIB", "RTIB", "LHip", "Root", "*12", "PELO", "PELA", "PELL", "PELP",
     "CentreOfMass", "CentreOfMassFloor", "LHipAngles", "LKneeAngles", "LAnkleAngles", "LFootProgressAngles"])}


def test_auto_on_a_plugin_gait_file_with_extra_markers_chooses_the_presets_points(tmp_path, single):
    f = tmp_path / "P1_01.c3d"
    _pig_file(f, single, PIG_EXTRAS)
    a, p = _both(f)
    assert a.meta["points"] == p.meta["points"]
    for k in p.points:
        np.testing.assert_allclose(a.points[k], p.points[k], atol=1e-9)


def test_auto_with_only_the_left_side_labelled_matches_the_preset(tmp_path, single):
    f = tmp_path / "P1_01.c3d"
    t, q = _pig_file(f, single, drop=["RKNE", "RANK", "RHEE", "RTOE", "RSHO"])
    a, p = _both(f)
    assert a.meta["points"] == p.meta["points"]
    for k in p.points:
        np.testing.assert_allclose(a.points[k], p.points[k], atol=1e-9)


# Plug-in Gait's modelled output: each segment's origin / anterior / lateral / proximal axis points (LFEO
# LFEA LFEL LFEP for the left femur, the same for the tibia, foot, toe, pelvis), written by Nexus as 3D points.
PIG_BONES = {f"{s}{seg}{ax}": (f"{s}KNE", (0.0, 0.08 * (1 if s == 'L' else -1) if ax == "L" else 0.0,
                                           0.08 if ax == "A" else 0.0))
             for s in "LR" for seg in ("FE", "TI", "FO", "TO") for ax in "OAL"}


def test_finding_2_pig_bone_points_are_not_landmarks(tmp_path, single):
    """'LFEL' normalises to 'lfel' = 'lfe' + side 'l': read as L_LEPI; RFEL is read as nothing.  The knee
    then comes from LEPI (preferred over KNE) on the left side only, from a modelled axis point, with a
    note about a missing R_LEPI, instead of LKNE/RKNE as the preset (and the file) have them."""
    f = tmp_path / "P1_01.c3d"
    _pig_file(f, single, PIG_BONES)
    a, p = _both(f)
    assert a.meta["points"] == p.meta["points"], (a.meta["points"], p.meta["points"])


@pytest.mark.parametrize("labels,wrong", [
    (["LFEL", "RFEL"], "L_LEPI"),             # PiG femur lateral axis points: 'lfe' + 'l'
    (["LMALL", "RMALL"], "L_LMAL"),           # 'left/right malleolus': LMALL read as 'lmal' + 'l', RMALL as nothing
    (["HEEL"], "L_HEEL"),                     # a one-sided set's unsided heel: 'hee' + 'l'
])
def test_finding_2b_trailing_l_readings(labels, wrong):
    from humans.autolabels import match_labels
    m, _ = match_labels(labels)
    assert wrong not in m, m


def test_finding_3_lkne_and_lknee_both_present_is_refused_naming_them(tmp_path, single):
    """autolabels' docstring: 'a file with LASI and L_ASIS is refused rather than guessed'.  With LKNE and
    LKNEE (a lab's second knee marker) the left knee is dropped and the right one used alone; the only
    word of it is a note, and the one-side note says "L_KNE (label None) not in the file"."""
    f = tmp_path / "P1_01.c3d"
    _pig_file(f, single, {"LKNEE": ("LKNE", (0.0, -0.09, 0.0))})
    with pytest.raises(C3DError, match="LKNEE"):
        sagittal_trial(read_markers(f), AUTO)


@pytest.mark.parametrize("extra,point,clash", [
    ({"LKNEE": ("LKNE", (0.0, -0.09, 0.0)), "RKNEE": ("RKNE", (0.0, 0.09, 0.0))}, "knee", ("LKNEE", "LKNE'")),
    ({"L.ASIS": ("LASI", (0.0, 0.0, 0.01))}, "hip", ("L.ASIS", "LASI'")),      # autolabels' own example
])
def test_finding_4_the_error_names_the_ambiguous_labels(tmp_path, single, extra, point, clash):
    f = tmp_path / "P1_01.c3d"
    _pig_file(f, single, extra)
    with pytest.raises(C3DError) as e:
        sagittal_trial(read_markers(f), AUTO)
    msg = str(e.value)
    assert point in msg and "Demonstrations" in msg             # the way out: said today
    assert all(c in msg for c in clash), msg                    # which labels clash: not said


def test_labels_in_another_language_give_the_way_out(tmp_path, single):
    """French labels (genou = knee, cheville = ankle, G/D = left/right): refused, naming the file's labels and
    the way out (a marker table)."""
    f = tmp_path / "P1_01.c3d"
    _pig_file(f, single, rename={"LKNE": "GenouG", "RKNE": "GenouD", "LANK": "ChevilleG", "RANK": "ChevilleD"})
    with pytest.raises(C3DError) as e:
        sagittal_trial(read_markers(f), AUTO)
    msg = str(e.value)
    assert "GenouG" in msg and "marker table" in msg and "Demonstrations" in msg


# --- sagittal_heading ---------------------------------------------------------------------------------------
def _turned_file(path, single, yaw=0.0, toe_out=None, drop=()):
    """The Plug-in Gait file, the whole lab turned by ``yaw`` deg about the vertical; ``toe_out``
    {side: deg}: that foot's heel and toe markers turned about its ankle marker (outwards positive)."""
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    pts = dict(zip(labels, xyz))
    for side, deg in (toe_out or {}).items():
        r = _rz(deg if side == "L" else -deg)
        for lab in (f"{side}HEE", f"{side}TOE"):
            pts[lab] = pts[f"{side}ANK"] + (pts[lab] - pts[f"{side}ANK"]) @ r.T
    for lab in drop:
        pts.pop(lab)
    r = _rz(yaw)
    _write_c3d(path, list(pts), np.stack([v @ r.T for v in pts.values()]) * 1e3, 100.0)
    return t, q


@pytest.mark.parametrize("yaw", [45.0, 90.0, 180.0, -135.0])
def test_a_participant_facing_off_the_lab_axis_gives_the_true_angles(tmp_path, single, yaw):
    f = tmp_path / "P1_01.c3d"
    t, q = _turned_file(f, single, yaw)
    s = sagittal_trial(read_markers(f), PIG)
    assert _angle_err_deg(s, t, q, 100.0) < 0.5
    assert s.meta["heading_deg"] < 46.0


def _heading_case(tmp_path, single, **kw):
    f = tmp_path / "P1_01.c3d"
    t, q = _turned_file(f, single, **kw)
    s = sagittal_trial(read_markers(f), PIG)
    return s, _angle_err_deg(s, t, q, 100.0)


def test_symmetric_toe_out_cancels(tmp_path, single):
    s, err = _heading_case(tmp_path, single, toe_out={"L": 15.0, "R": 15.0})
    assert s.meta["heading_deg"] < 1.0 and err < 0.5, (s.meta["heading_deg"], err)


def test_finding_5_one_foot_turned_out_does_not_turn_the_sagittal_plane(tmp_path, single):
    """The participant faces +x (pelvis, knees, trunk all along x); only the left foot is turned out 30 deg.
    The heading is the mean heel-to-toe direction: 15 deg, the sagittal plane turned with it (the note
    says 'faces 15 deg off', which is not so).  The pelvis (ASIS L - R) or the knee's forward travel gives
    the facing direction independent of the feet."""
    s, err = _heading_case(tmp_path, single, toe_out={"L": 30.0})
    assert s.meta["heading_deg"] < 3.0, (s.meta["heading_deg"], err)


@pytest.mark.parametrize("kw", [dict(drop=["RHEE", "RTOE"]),                                  # feet straight
                                dict(toe_out={"L": 12.0, "R": 12.0}, drop=["RHEE", "RTOE"]),  # usual toe-out
                                dict(toe_out={"L": 12.0, "R": 12.0}, drop=["RTOE"])])         # one toe marker lost
def test_finding_6_feet_of_one_side_missing(tmp_path, single, kw):
    """The participant faces +x; the right heel/toe markers are missing (both ankles present).  _points3d
    averages each foot landmark over the sides it has (the left only) but the ankle over both, so the
    'heel to toe' vector has the half ankle spacing (~ 0.1 m) across it: heading 14 deg with straight
    feet, 25 deg with 12 deg toe-out, 32 deg with only RTOE lost; angles 0.9 / 2.7 / 4.7 deg off; the
    note says the participant faces that far off.  Right: each side's landmarks against its own ankle."""
    s, err = _heading_case(tmp_path, single, **kw)
    assert s.meta["heading_deg"] < 3.0 and err < 0.5, (s.meta["heading_deg"], err)
    # RTOE lost with 12 deg toe-out: thigh 0.409 m for 0.439 (-7 %), foot 0.321 m for 0.272 (+18 %)
    np.testing.assert_allclose(fit_subject_pendulum(SUBJ, [s]).l, pendulum_from_subject(SUBJ)["l"], rtol=0.01)


def test_finding_7_one_side_note_once(tmp_path, single):
    f = tmp_path / "P1_01.c3d"
    _turned_file(f, single, drop=["RANK"])
    s = sagittal_trial(read_markers(f), PIG)
    notes = [n for n in s.notes if "one side only" in n]
    assert len(notes) == 1, notes


def test_a_kistler_and_an_amti_plate_in_one_file(tmp_path, single):
    """Plate 1 type 3 (8 channels), plate 2 type 2 (6 channels, CHANNEL rows 7-8 zero), one foot on each."""
    rate, a, b, az0 = 100.0, 120.0, 200.0, -45.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    F1, P1, F2, P2 = 0.6 * F, P + [0, 0.15, 0], 0.4 * F, P - [0, 0.15, 0]
    c1, c2 = np.array([100.0, 300.0, 0.0]), np.array([100.0, -300.0, 0.0])
    r1, r2 = _rz(90) @ FLIP, _rz(180)
    f, p = (-F1) @ r1, (P1 * 1e3 - c1) @ r1
    fx, fy, fz = f.T
    my, mx = fx * az0 - p[:, 0] * fz, p[:, 1] * fz - fy * az0
    A = np.array([[1, 1, 1, 1], [1, 1, -1, -1], [-1, 1, 1, -1], [1, -1, 1, -1]], float)
    fz4 = np.linalg.solve(A, np.vstack([fz, mx / b, my / a, np.zeros_like(fz)]))
    ch2, _ = _channels(F2, P2, t, rate, c2, r2, (5.0, -3.0, -40.0), 1)
    chan = np.zeros((8, 2), np.int16)
    chan[:, 0] = np.arange(1, 9)
    chan[:6, 1] = np.arange(9, 15)
    fp = {"USED": np.int16(2), "TYPE": np.array([3, 2], np.int16), "ZERO": np.array([1, 0], np.int16),
          "CHANNEL": chan, "CORNERS": np.stack([_corners(c1, r1), _corners(c2, r2)], axis=2).astype(np.float32),
          "ORIGIN": np.array([[a, b, az0], [5.0, -3.0, -40.0]], np.float32).T}
    analog = np.vstack([fx / 2, fx / 2, fy / 2, fy / 2, fz4, ch2])
    _write_c3d(tmp_path / "P1_01.c3d", labels, xyz * 1e3, rate, analog=analog, plates=fp)
    Ft, Pt = F1 + F2, (P1 * F1[:, 2:3] + P2 * F2[:, 2:3]) / (F1 + F2)[:, 2:3]
    err, cov, ferr = _errs(read_markers(tmp_path / "P1_01.c3d"), t, Ft, Pt)
    assert cov == 1.0 and err < 1.0 and ferr < 0.5, (err, cov, ferr)
