"""C3D force plates and labels by the C3D spec, beyond probe 11's findings (fixc3d): ANALOG:FORMAT UNSIGNED,
moment channels in N mm in a file in metres, a type-1 plate through ezc3d in centimetres, a negative offset
on the ezc3d path, FORCE_PLATFORM:ZERO's baseline, two subjects' prefixed labels, unset PROCESSING values said.

Files are written by probe 11's independent C3D writer (tests/test_probe11.py ``_write_c3d``); plate channels
are made here from the synthetic ground reaction by hand (force ON the plate, moments about the centre)."""
import numpy as np
import pytest

from humans.c3d import C3DError, read_markers
from test_probe11 import SUBJ, Z_DOWN, Z_UP, _at, _corners, _cop_err_mm, _lab, _plate, _write_c3d
from humans.synthetic import synthetic_forces, synthetic_pendulum_trials


@pytest.fixture(scope="module")
def single():
    return synthetic_pendulum_trials(SUBJ.id, 1, np.random.default_rng(7))[0]


def _analog_group(nch, rate, scale, offset, units, fmt=None):
    g = {"USED": np.int16(nch), "RATE": np.float32(rate), "GEN_SCALE": np.float32(1.0),
         "LABELS": [f"Ch{i + 1}" for i in range(nch)], "DESCRIPTIONS": [" "] * nch, "UNITS": list(units),
         "SCALE": np.asarray(scale, np.float32), "OFFSET": np.asarray(offset, np.int16)}
    if fmt:
        g["FORMAT"] = fmt
    return g


def _fp(n_ch, corners, origin, typ=2, zero=(1, 0)):
    return {"USED": np.int16(1), "TYPE": np.array([typ], np.int16), "ZERO": np.array(zero, np.int16),
            "CHANNEL": (np.arange(n_ch).reshape(n_ch, 1) + 1).astype(np.int16),
            "CORNERS": corners[:, :, None].astype(np.float32), "ORIGIN": np.asarray(origin, np.float32).reshape(3, 1)}


def test_unsigned_analog_format_in_an_integer_file(tmp_path, single):
    """ANALOG:FORMAT UNSIGNED (offset binary): OFFSET 40000 is stored as the int16 -25536 and samples above
    32767 as negative words; the spec reads both as unsigned (ezc3d's |OFFSET| would give 25536)."""
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    centre = np.array([100.0, 0.0, 0.0])
    phys = _plate(F, P, t, rate, centre, Z_DOWN, (0.0, 0.0, 0.0), 1)            # N, N mm
    scale = np.array([0.05] * 3 + [20.0] * 3)
    raw_u = np.round(phys / scale[:, None]) + 40000                          # 0..65535, offset binary
    assert raw_u.min() >= 0 and raw_u.max() <= 65535 and raw_u.max() > 32767
    stored = ((raw_u + 32768) % 65536) - 32768                               # the same 16 bits, as int16
    off = np.full(6, 40000 - 65536)
    grp = {"ANALOG": _analog_group(6, rate, scale, off, ["N"] * 3 + ["Nmm"] * 3, fmt="UNSIGNED")}
    _write_c3d(tmp_path / "P1_01.c3d", labels, xyz * 1e3, rate, scale=0.1, analog=stored,
               plates=_fp(6, _corners(centre, Z_DOWN), (0, 0, 0)), groups=grp)
    md = read_markers(tmp_path / "P1_01.c3d")
    err, covered = _cop_err_mm(md, t, P)
    assert covered == 1.0 and err < 1.0, err
    fz = np.interp(md.forces.t, t, F[:, 2])
    assert np.max(np.abs(md.forces.force[:, 2] - fz)) < 0.05 * 2          # int16 quantisation: 0.05 N per unit


def test_moment_channels_in_newton_millimetres_in_a_file_in_metres(tmp_path, single):
    """POINT:UNITS m, the moment channels' ANALOG:UNITS Nmm (what a lab's amplifier gives): read as N m."""
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    centre = np.array([0.1, 0.0, 0.0])
    f, p = -F, P - centre
    analog = np.vstack([f.T, np.cross(p, f).T * 1e3])                      # N, N mm
    grp = {"ANALOG": _analog_group(6, rate, np.ones(6), np.zeros(6), ["N"] * 3 + ["N.mm"] * 3)}
    _write_c3d(tmp_path / "P1_01.c3d", labels, xyz, rate, units="m", scale=-0.001, analog=analog,
               plates=_fp(6, _corners(centre, Z_UP, 0.3, 0.2), (0, 0, 0)), groups=grp)
    err, covered = _cop_err_mm(read_markers(tmp_path / "P1_01.c3d"), t, P)
    assert covered == 1.0 and err < 1.0, err


def _type1_file(path, single, offset=0, fmt=None, scale=-0.1, zero=(1, 0)):
    """A type-1 plate (Fx Fy Fz on the plate, CoPx CoPy from the surface centre, Tz; plate axes) in cm."""
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    centre = np.array([10.0, 0.0, 0.0])                                     # cm
    f = (-F) @ Z_DOWN
    cp = (P * 100.0 - centre) @ Z_DOWN
    analog = np.vstack([f.T, cp[:, :2].T, np.zeros((1, len(t)))])
    off = np.zeros(6)
    off[2] = offset
    analog[2] += offset                                                     # stored = physical + OFFSET
    grp = {"ANALOG": _analog_group(6, rate, np.ones(6), off, ["N"] * 3 + ["cm"] * 2 + ["Ncm"], fmt=fmt)}
    _write_c3d(path, labels, xyz * 100.0, rate, units="cm", analog=analog, scale=scale,
               plates=_fp(6, _corners(centre, Z_DOWN, 30.0, 20.0), (0, 0, 0), typ=1, zero=zero), groups=grp)
    return t, F, P


def test_a_type_1_plate_through_ezc3d_in_centimetres(tmp_path, single):
    """ezc3d computes type 1; its CoP is in POINT:UNITS (cm here: it was taken as mm), its force is the force
    on the plate (read as the reaction)."""
    t, F, P = _type1_file(tmp_path / "P1_01.c3d", single)
    md = read_markers(tmp_path / "P1_01.c3d")
    err, covered = _cop_err_mm(md, t, P)
    assert covered == 1.0 and err < 1.0, err
    np.testing.assert_allclose(md.forces.force, np.column_stack([np.interp(md.forces.t, t, F[:, j]) for j in range(3)]),
                               atol=1e-3)


def test_a_negative_offset_on_a_plate_ezc3d_computes_leaves_the_plates_out(tmp_path, single):
    """ezc3d subtracts |OFFSET|: on its path (type 1 here) a negative offset of a plate channel leaves the
    plates out, said; the markers are read."""
    _type1_file(tmp_path / "P1_01.c3d", single, offset=-20)
    md = read_markers(tmp_path / "P1_01.c3d")
    assert md.forces is None and md.n_frames > 0
    assert any("P1_01.c3d: force plate 1 (type 1) uses analog channel 3 with ANALOG:OFFSET -20" in n
               for n in md.notes), md.notes


def test_unsigned_samples_on_a_plate_ezc3d_computes_leave_the_plates_out(tmp_path, single):
    """ezc3d 1.7.2 reads an UNSIGNED integer file's analog words as signed: on its path, plates left out."""
    _type1_file(tmp_path / "P1_01.c3d", single, fmt="UNSIGNED", scale=0.1)
    md = read_markers(tmp_path / "P1_01.c3d")
    assert md.forces is None and any("ANALOG:FORMAT is UNSIGNED in an integer file" in n for n in md.notes), md.notes


def test_an_unsupported_plate_type_leaves_the_plates_out(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    analog = np.zeros((8, len(t)))
    _write_c3d(tmp_path / "P1_01.c3d", labels, xyz * 1e3, 100.0, analog=analog,
               plates=_fp(8, _corners(np.zeros(3), Z_UP), (0, 0, 0), typ=7))
    md = read_markers(tmp_path / "P1_01.c3d")
    assert md.forces is None and any("force plate type 7 is not read" in n for n in md.notes), md.notes


def test_degenerate_plate_corners_and_duplicate_labels_are_named(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    _write_c3d(tmp_path / "P1_01.c3d", labels, xyz * 1e3, 100.0, analog=np.ones((6, len(t))),
               plates=_fp(6, np.zeros((3, 4)), (0, 0, 0)))
    with pytest.raises(C3DError, match=r"P1_01\.c3d: force plate 1's FORCE_PLATFORM:CORNERS do not span a plane"):
        read_markers(tmp_path / "P1_01.c3d")
    dup = list(labels)
    dup[3] = dup[5]
    _write_c3d(tmp_path / "P1_02.c3d", dup, xyz * 1e3, 100.0)
    with pytest.raises(C3DError, match=rf"P1_02\.c3d: POINT:LABELS has '{dup[5]}' twice \(points 4 and 6\)"):
        read_markers(tmp_path / "P1_02.c3d")


def test_prefixed_labels_of_two_subjects_and_of_a_prop(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    both = [f"Subject1:{lab}" for lab in labels] + ["Subject2:LKNE"]
    groups = {"SUBJECTS": {"USED": np.int16(2), "NAMES": ["Subject1", "Subject2"], "USES_PREFIXES": np.int16(1),
                           "LABEL_PREFIXES": ["Subject1:", "Subject2:"]}}
    f = _write_c3d(tmp_path / "P1_01.c3d", both, np.concatenate([xyz, xyz[:1]]) * 1e3, 100.0, groups=groups)
    with pytest.raises(C3DError, match=r"P1_01\.c3d: the labels 'Subject1:LKNE' and 'Subject2:LKNE' are both 'LKNE'"):
        read_markers(f)
    groups["SUBJECTS"]["LABEL_PREFIXES"] = ["Subject1:", "Chair:"]
    f = _write_c3d(tmp_path / "P1_02.c3d", [f"Subject1:{lab}" for lab in labels] + ["Chair:Seat"],
                   np.concatenate([xyz, xyz[:1]]) * 1e3, 100.0, groups=groups)
    md = read_markers(f)
    assert set(md.points) == set(labels) | {"Seat"}
    assert any("subject prefix" in n for n in md.notes)


def test_unset_processing_values_are_said(tmp_path, single):
    t, q = _at(single, 100.0)
    labels, xyz = _lab(q)
    f = _write_c3d(tmp_path / "P1_01.c3d", labels, xyz * 1e3, 100.0,
                   groups={"PROCESSING": {"Bodymass": np.float32(0.0), "Height": np.float32(1790.0)}})
    md = read_markers(f)
    assert "mass" not in md.meta and md.meta["height"] == pytest.approx(1790.0)
    assert any("PROCESSING:Bodymass = 0: unset" in n for n in md.notes), md.notes


def test_a_header_at_its_last_frame_limit(tmp_path):
    """65535 frames (65.5 s at 1000 Hz): the header's 16-bit last frame is full and ezc3d reads every frame
    the bytes hold, the last block's zero padding too (one frame of zeros here).  Without TRIAL fields the
    padding is dropped, said; with TRIAL:ACTUAL_START_FIELD / END_FIELD the count is theirs, a file holding
    fewer frames refused."""
    k = 65535
    xyz = np.random.default_rng(0).normal(size=(1, k, 3)) + 5.0
    md = read_markers(_write_c3d(tmp_path / "long.c3d", ["A"], xyz, 1000.0))
    assert md.n_frames == k and any("completeness is not checked" in n for n in md.notes), md.notes
    np.testing.assert_allclose(md.points["A"][-1], xyz[0, -1] * 1e-3, rtol=1e-6)
    trial = {"TRIAL": {"ACTUAL_START_FIELD": np.array([1, 0], np.int16),
                       "ACTUAL_END_FIELD": np.array([k - 65536, 0], np.int16)}}      # 65535 as an int16 word
    f = _write_c3d(tmp_path / "trial.c3d", ["A"], xyz, 1000.0, groups=trial)
    md = read_markers(f)
    assert md.n_frames == k and not md.notes, md.notes
    trial["TRIAL"]["ACTUAL_END_FIELD"] = np.array([70000 - 65536, 1], np.int16)     # 70000 frames announced
    f = _write_c3d(tmp_path / "short.c3d", ["A"], xyz, 1000.0, groups=trial)
    with pytest.raises(C3DError, match=r"short\.c3d: truncated: TRIAL:ACTUAL_START_FIELD/END_FIELD announce 70000 "
                                       r"frames, the file holds 65536"):
        read_markers(f)


@pytest.mark.parametrize("kw", [dict(aoffset=[0, 0, -20, 0, 0, 0]),
                                dict(ascale=[0.05] * 3 + [-20.0] * 3, aoffset=[100, -12, 7, 0, -3, 1], scale=0.1),
                                dict(ascale=[0.5] * 6, aoffset=[-3] * 6, gen=2.0)])
def test_the_stored_samples_and_ezc3d_s_corrected_values_agree(tmp_path, single, kw):
    """The plates' analog channels are computed from the file's stored samples; the fallback (non-Intel files)
    from ezc3d's values with its |OFFSET| undone: both give the same physical channels, and the truth."""
    import ezc3d
    from humans.c3d import _analog
    from test_probe11 import _plate_file
    t, F, P = _plate_file(tmp_path / "P1_01.c3d", single, **kw)
    c = ezc3d.c3d(str(tmp_path / "P1_01.c3d"))
    mine, fallback = _analog(c, tmp_path / "P1_01.c3d"), _analog(c)
    np.testing.assert_allclose(mine, fallback, atol=1e-6 * max(1.0, np.abs(mine).max()))
    err, covered = _cop_err_mm(read_markers(tmp_path / "P1_01.c3d"), t, P)
    assert covered == 1.0 and err < 1.0, err


# --- FORCE_PLATFORM:ZERO: the baseline of an unloaded plate -------------------------------------------------
#: a constant amplifier offset on every plate channel: Fx Fy Fz [N] ON the plate, Mx My Mz [N mm], plate axes
#: (|(5, -3, 12)| = 13.3 N: below PLATE_LOADED_N, 20 N, an offset not a load)
_OFFSET = np.array([5.0, -3.0, 12.0, 2000.0, -1500.0, 300.0])
#: that offset as the reaction on the person in the lab: Z_DOWN maps the plate's (5, -3, 12) to (5, 3, -12) ON
#: the plate, the reaction is minus that
_OFFSET_REACTION = np.array([-5.0, -3.0, 12.0])


def _zero_file(path, single, zero, unloaded=10, first_frame=1, offset=_OFFSET):
    """An AMTI plate (z down, the transducer 40 mm below the surface) under the synthetic reaction, nobody on it
    in the first ``unloaded`` frames (the channels there read the offset alone), every channel + ``_OFFSET``,
    FORCE_PLATFORM:ZERO = ``zero``.  Returns (t, the reaction F, its CoP P): the truth."""
    rate = 100.0
    t, q = _at(single, rate)
    labels, xyz = _lab(q)
    F, P = synthetic_forces(SUBJ, t, q)
    F[:unloaded] = 0.0
    centre, origin = np.array([100.0, 0.0, 0.0]), (0.5, -0.3, -40.0)
    analog = _plate(F, P, t, rate, centre, Z_DOWN, origin, 1) + offset[:, None]
    _write_c3d(path, labels, xyz * 1e3, rate, analog=analog, first_frame=first_frame,
               plates=_fp(6, _corners(centre, Z_DOWN), origin, zero=zero))
    return t, F, P


@pytest.mark.parametrize("zero", [(1, 10), (0, 10), (3, 8)])      # 0, 10: the spec's 1..10 (no frame 0)
def test_force_platform_zero_removes_the_baseline_of_the_unloaded_frames(tmp_path, single, zero):
    t, F, P = _zero_file(tmp_path / "P1_01.c3d", single, zero)
    md = read_markers(tmp_path / "P1_01.c3d")
    np.testing.assert_allclose(md.forces.force, F, atol=1e-3)        # 0 N in frames 1..10, the truth after
    truth = P[10:] * 1e3
    assert np.max(np.abs(md.forces.cop[10:] * 1e3 - truth)) < 1e-3 and np.isnan(md.forces.cop[:10]).all()
    assert not any("ZERO" in n for n in md.notes), md.notes         # an offset, removed: nothing to say


def test_a_baseline_as_large_as_a_load_is_not_subtracted_and_said(tmp_path, single):
    """The same empty frames 1..10 with an offset of (5, -3, 40) N (|.| = sqrt(25 + 9 + 1600) = 40.4 N, above
    PLATE_LOADED_N): the data cannot tell it from a participant's load, which subtracting would take out of
    every frame: the channels are kept as they are (the force is the truth + the offset's reaction) and the
    baseline's size is said."""
    big = np.array([5.0, -3.0, 40.0, 2000.0, -1500.0, 300.0])
    t, F, P = _zero_file(tmp_path / "P1_01.c3d", single, (1, 10), offset=big)
    md = read_markers(tmp_path / "P1_01.c3d")
    np.testing.assert_allclose(md.forces.force - F, np.tile([-5.0, -3.0, 40.0], (len(t), 1)), atol=1e-3)
    assert [n for n in md.notes if "ZERO" in n] == [
        f"{tmp_path / 'P1_01.c3d'}: force plate 1: its baseline over FORCE_PLATFORM:ZERO frames 1..10 is a force of "
        "40 N (>= 20 N): a load, not the offset of an empty plate (a participant on it then?): not subtracted; for "
        "a baseline, set ZERO to frames when the plate was empty"], md.notes


def test_without_zero_the_offset_stays_in_the_force_and_the_cop(tmp_path, single):
    """The same file with ZERO = 0, 0 (no baseline): the force is the truth + the offset's reaction, the CoP
    millimetres off: what ZERO's frames are for."""
    t, F, P = _zero_file(tmp_path / "P1_01.c3d", single, (0, 0))
    md = read_markers(tmp_path / "P1_01.c3d")
    np.testing.assert_allclose(md.forces.force - F, np.tile(_OFFSET_REACTION, (len(t), 1)), atol=1e-3)
    assert np.max(np.abs(md.forces.cop[10:] - P[10:])) * 1e3 > 2.0
    assert not any("ZERO" in n for n in md.notes), md.notes


def test_ezc3d_does_not_apply_zero(tmp_path, single):
    """ezc3d 1.7.2's force-platform filter subtracts no ZERO baseline (so this project's is not a second
    one): its force on the unloaded plate is the offset, ON the plate in the lab, (5, 3, -12) N."""
    import ezc3d
    _zero_file(tmp_path / "P1_01.c3d", single, (1, 10))
    c = ezc3d.c3d(str(tmp_path / "P1_01.c3d"), extract_forceplat_data=True)
    np.testing.assert_allclose(c["data"]["platform"][0]["force"][:, :10].T, np.tile(-_OFFSET_REACTION, (10, 1)),
                               atol=1e-3)


@pytest.mark.parametrize("zero, first, said", [
    ((10, 1), 1, "FORCE_PLATFORM:ZERO = 10, 1 is a reversed range of frames: ignored"),
    ((5,), 1, "FORCE_PLATFORM:ZERO = 5 is not two frame numbers (first, last): ignored"),
    ((1, 5000), 1, "FORCE_PLATFORM:ZERO = 1, 5000 names frames outside the recording (frames 1..{k}): ignored"),
    ((-3, 5), 1, "FORCE_PLATFORM:ZERO = -3, 5 names frames outside the recording (frames 1..{k}): ignored"),
    ((300, 310), 300, "FORCE_PLATFORM:ZERO = 300, 310 names frames outside the recording (frames 1..{k}, counted "
                      "from the file's first frame, 300 in its header): ignored"),
])
def test_a_zero_range_that_cannot_be_used_is_ignored_and_said(tmp_path, single, zero, first, said):
    t, F, P = _zero_file(tmp_path / "P1_01.c3d", single, zero, first_frame=first)
    md = read_markers(tmp_path / "P1_01.c3d")
    said = said.format(k=len(t))
    assert any(n.startswith(f"{tmp_path / 'P1_01.c3d'}: {said}") and "no baseline subtracted" in n
               for n in md.notes), md.notes
    np.testing.assert_allclose(md.forces.force - F, np.tile(_OFFSET_REACTION, (len(t), 1)), atol=1e-3)


def test_a_zero_range_while_the_plate_is_loaded_is_not_subtracted_and_said(tmp_path, single):
    """ZERO over frames 50..60, the participant on the plate: subtracting that baseline would take the load out
    of every frame; the channels are kept (the force is the truth + the offset's reaction) and the baseline is
    said with its size, |mean F over those frames + the offset's|."""
    t, F, P = _zero_file(tmp_path / "P1_01.c3d", single, (50, 60))
    md = read_markers(tmp_path / "P1_01.c3d")
    np.testing.assert_allclose(md.forces.force - F, np.tile(_OFFSET_REACTION, (len(t), 1)), atol=1e-3)
    size = np.linalg.norm(F[49:60].mean(axis=0) + _OFFSET_REACTION)
    assert size > 500
    assert any(f"force plate 1: its baseline over FORCE_PLATFORM:ZERO frames 50..60 is a force of {size:.0f} N" in n
               for n in md.notes), md.notes


def test_zero_on_a_plate_ezc3d_computes_is_said_not_applied(tmp_path, single):
    t, F, P = _type1_file(tmp_path / "P1_01.c3d", single, zero=(1, 10))
    md = read_markers(tmp_path / "P1_01.c3d")
    assert any("FORCE_PLATFORM:ZERO = 1, 10 is not applied: ezc3d computes this plate type" in n
               for n in md.notes), md.notes
    np.testing.assert_allclose(md.forces.force, F, atol=1e-3)         # (this file has no offset to remove)
