"""Tutorial 6: bring your own lab's recordings.

    python docs/tutorials/06_bring_your_own_recordings.py [OUTPUT_DIR] [YOUR_TRIALS_DIR]

What a lab hands over, and what this tool reads without editing code:

* **Files**: OpenSim TRC (``Units`` mm/cm/m and ``DataRate`` from the header; empty cells are missing
  samples), C3D (``POINT:UNITS``, ``POINT:RATE``; force plates from ``FORCE_PLATFORM``, any type ezc3d
  reads) or the documented CSV (``frame,<label>_x,<label>_y,<label>_z,...`` in mm at ``[lab]
  frame_rate_hz``), mixed in one folder, named ``<subject id>_<anything>.trc/.c3d/.csv``.  Frame rates
  50..1000 Hz (resampled onto a 240 Hz analysis grid after a zero-lag low-pass at ``cutoff_hz``).
* **Force plates beside a TRC**: an OpenSim GRF file ``<stem>.mot`` / ``<stem>.sto`` (also
  ``<stem>_grf.mot``) with ``ground_force_vx/vy/vz`` and ``ground_force_px/py/pz`` per plate
  (``1_ground_force_...`` for the second), in the markers' lab frame, N and m.
* **Subjects**: ``subjects.csv`` (``id,mass_kg,height_m``); without it, a C3D's ``SUBJECTS:MASS`` /
  ``HEIGHT`` (or Vicon's ``PROCESSING:Bodymass`` / ``Height``), units told by their size (g, cm, mm).
* **Marker set**: a table saying which of your labels give the ankle, knee, hip, shoulder and foot.
  Presets: ``paper`` (the paper's 21 markers), ``plugin_gait`` (LASI/RASI/LPSI/RPSI -> hip by Harrington
  et al. 2007, LKNE, LANK, LHEE, LTOE, LSHO, C7), ``opensim`` (hip-joint centres, lateral knee/ankle,
  calcaneus, toe, acromion), ``auto`` (the labels matched by name: Plug-in Gait's, OpenSim's example
  names such as ``R.ASIS`` / ``R.Knee.Lat`` / ``V.Sacral``, Qualisys' ``L_IAS`` / ``L_FLE`` / ``L_FAL``, this
  tool's own, with any separators and the side before or after; each trial's notes list what was taken,
  and two labels naming one landmark are refused, not guessed).  Your own: copy a preset (``humans/markers/*.toml``), change the labels,
  keep the ``[points]`` you have.  Put it in the trials folder as ``markers.toml`` or pass
  ``--markers FILE``; without either, ``auto`` is used.
* **Lab axes**: ``vertical_axis`` / ``forward_axis`` in the table, or ``"auto"``: vertical is the axis
  along which the markers spread most, forward is heel to toe.  A given axis the data contradict is
  refused, with the spreads or the foot vector as evidence.  y-up (OpenSim) and z-up (Vicon, Qualisys)
  both work; a participant facing -x works.
* **Repeated stand-ups**: the five-times sit-to-stand test in one file gives five trials (onset,
  seat-off, end of each rise); the sit-downs are skipped and counted in the log; the run folder gets a
  ``segmentation_<file>.png`` per such file.

Then, from the command line::

    standup demonstrations --trials YOUR_TRIALS_DIR [--markers plugin_gait | --markers my_lab.toml]

This script writes a SYNTHETIC lab session (so it runs anywhere), or reads YOUR_TRIALS_DIR when given,
and shows each step.
"""
import sys
import tempfile
from pathlib import Path

from humans.anthropometry import COHORT
from humans.cohort import process_folder
from humans.markers import PRESETS
from humans.plots import plot_cop_vs_zmp, plot_segmentation
from humans.synthetic import write_lab_session

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tutorial6-"))
out.mkdir(parents=True, exist_ok=True)

if len(sys.argv) > 2:
    trials = Path(sys.argv[2])
else:
    # 1. A lab's session, as a smoke test: P1 and P2 recorded in TRC (y up, 100 Hz, Plug-in Gait labels,
    #    five stand-ups each, GRF .mot beside it); P3 in C3D (z up, facing -x, one stand-up, a force plate).
    trials = out / "lab"
    write_lab_session(trials, subjects=COHORT[:2], preset="plugin_gait", fmt="trc", up="y", rate_hz=100.0)
    write_lab_session(trials, subjects=COHORT[2:3], preset="plugin_gait", fmt="c3d", up="z", facing="-x",
                      reps=1, subject_table=False, seed=3)
    (trials / "subjects.csv").write_text("id,mass_kg,height_m\n" + "".join(
        f"{s.id},{s.mass},{s.height}\n" for s in COHORT[:3]))

# 2. Your marker table: here the Plug-in Gait preset the session was written with (trials/markers.toml).
#    For your own labels, start from a preset and edit its [labels]:
print(f"presets: {', '.join(f'{k} ({v.name})' for k, v in PRESETS.items())}")

# 3. Read, segment, fit, profile: what `standup demonstrations --trials DIR` runs.
res = process_folder(trials)
for note in res.notes:
    print("note:", note)
print(f"{len(res.subjects)} subjects, {len(res.trials)} trials (rises) -> target reward profile "
      f"({res.target.label})")
for name, seg in res.segmentation.items():
    rises = ", ".join(f"{r.onset:.2f}/{r.seat_off:.2f}/{r.end:.2f}" for r in seg.rises)
    print(f"  {name}: onset/seat-off/end [s] {rises}; {seg.sit_downs} sit-down(s) skipped")
    if len(seg.rises) > 1:
        plot_segmentation(out / f"segmentation_{Path(name).stem}.png", seg, name)

# 4. Force plates: the measured centre of pressure against the pendulum's ZMP (the human pendulum's check).
if res.force_plates:
    for c in res.force_plates.values():
        print(f"  {c.trial}: CoP vs ZMP RMSE {c.rmse * 1e3:.0f} mm ({c.rmse_after_seat_off * 1e3:.0f} mm after "
              "seat-off)")
    plot_cop_vs_zmp(out / "cop_vs_zmp.png", res.force_plates.values())
print(f"figures in {out}")
