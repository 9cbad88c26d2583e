"""Marker tables: which landmarks of a lab's marker set give the points the pendulum needs.

This tool names anatomical landmarks (bilateral ones with ``L_``/``R_``):

==========  ==========================================================================================
MT1, MT5    first / fifth metatarsal head          MT2   second metatarsal head (Plug-in Gait "TOE")
HEEL        heel / calcaneus                       TOE   toe tip
LMAL        lateral malleolus                      ANK   an ankle marker
LEPI        lateral femoral epicondyle             KNE   a knee marker
GTRO        greater trochanter                     HJC   a hip-joint centre (virtual marker)
ASIS, PSIS  anterior / posterior superior iliac spines (``SACR``, single: the sacrum, for mid-PSIS)
ACRO        acromion                               SHO   a shoulder marker
ELB, WRI    elbow, wrist (optional: not used)      C7    seventh cervical vertebra (single)
==========  ==========================================================================================

A table (TOML) has ``[labels]`` (landmark -> the label in the files), ``[points]`` (for each point the
pendulum needs, the alternatives in order of preference: the first whose markers are in the file is
used), optionally ``require_all_labels = true`` (every labelled marker must be in the file: the paper's
set) and ``[lab]`` (axes, the CSV frame rate, gap and filter settings).  Points and their alternatives:

* ``ankle``: ``LMAL`` or ``ANK``;  ``knee``: ``LEPI`` or ``KNE``;  ``shoulder``: ``ACRO`` or ``SHO``;
* ``hip``: ``GTRO``, ``HJC`` or ``ASIS+PSIS``: the hip-joint centre by the regression of Harrington
  et al. 2007 (J Biomech 40:595-602; see :mod:`humans.pelvis`);
* ``foot`` (the base of support and the facing direction): the foot landmarks to use; any two of
  ``HEEL``, ``MT1``, ``MT2``, ``MT5``, ``TOE`` that are in the file.

Presets: ``paper`` (``humans/markers.toml``, the 21 markers of the paper), ``plugin_gait``, ``opensim``
and ``auto`` (``humans/markers/*.toml``).  :func:`load_marker_table` takes a preset name or a path.
A table with ``auto_labels = true`` (the ``auto`` preset) has no ``[labels]``: each file's labels are
matched to the landmarks by name (:mod:`humans.autolabels`, :meth:`MarkerTable.for_labels`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hoap3.userfiles import read_user_text

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["MARKERS", "MarkerTable", "load_marker_table", "MARKERS_TOML", "PRESETS", "LANDMARKS", "POINTS",
           "FOOT_LANDMARKS", "MarkerTableError", "AXES", "strip_label_prefixes", "alternative_landmarks",
           "labels_matched_note"]

MARKERS_TOML = Path(__file__).resolve().parent / "markers.toml"
PRESETS = {"paper": MARKERS_TOML, "plugin_gait": MARKERS_TOML.parent / "markers" / "plugin_gait.toml",
           "opensim": MARKERS_TOML.parent / "markers" / "opensim.toml",
           "auto": MARKERS_TOML.parent / "markers" / "auto.toml"}
_BILATERAL = ("MT1", "MT5", "LMAL", "LEPI", "GTRO", "ASIS", "PSIS", "ACRO", "ELB", "WRI")
#: the paper's 21 markers, in this tool's names
MARKERS = tuple(f"{s}_{m}" for m in _BILATERAL for s in ("L", "R")) + ("C7",)
_MORE = ("MT2", "HEEL", "TOE", "ANK", "KNE", "HJC", "SHO")
#: every landmark a table may label
LANDMARKS = MARKERS + tuple(f"{s}_{m}" for m in _MORE for s in ("L", "R")) + ("SACR",)
FOOT_LANDMARKS = ("HEEL", "MT1", "MT2", "MT5", "TOE")
#: the points the pendulum needs and the alternatives each may come from
POINTS = {"ankle": ("LMAL", "ANK"), "knee": ("LEPI", "KNE"), "hip": ("GTRO", "HJC", "ASIS+PSIS"),
          "shoulder": ("ACRO", "SHO"), "foot": FOOT_LANDMARKS}
def alternative_landmarks(alt: str) -> tuple[str, ...]:
    """The landmarks an alternative of a point is made of (``ASIS+PSIS``: the sacrum may stand for PSIS)."""
    return ("ASIS", "PSIS", "SACR") if alt == "ASIS+PSIS" else tuple(alt.split("+"))


#: lab axes: a column of the file's coordinates, with a sign; "auto": found from the data
AXES = ("x", "y", "z", "-x", "-y", "-z", "auto")
_LAB_KEYS = {"vertical_axis": (str, "z"), "forward_axis": (str, None), "frame_rate_hz": (float, None),
             "max_gap_frames": (int, None), "cutoff_hz": (float, None)}


class MarkerTableError(ValueError):
    """A marker table that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class MarkerTable:
    labels: dict            # landmark -> label in the files
    forward_axis: str
    frame_rate_hz: float    # the rate of files that carry none (the CSV layout)
    max_gap_frames: int
    cutoff_hz: float
    source: str = ""
    vertical_axis: str = "z"
    points: dict = field(default_factory=lambda: {k: (v[0],) if k != "foot" else ("MT1", "MT5")
                                                  for k, v in POINTS.items()})
    require_all: bool = False
    path: str = ""
    max_gap_s: float | None = None   # if given, the longest gap filled in seconds (any frame rate); else frames
    auto_labels: bool = False        # labels matched by name per file (for_labels; empty until matched)

    def gap_limit(self, rate: float) -> int:
        """The longest gap [frames] filled at ``rate`` Hz."""
        return self.max_gap_frames if self.max_gap_s is None else int(round(self.max_gap_s * rate))

    def label(self, landmark: str) -> str | None:
        return self.labels.get(landmark)

    def for_labels(self, file_labels, path: str = "", error=ValueError) -> tuple["MarkerTable", list[str]]:
        """This table for a file with ``file_labels``: itself, or for an ``auto_labels`` table the labels
        matched by name (:func:`humans.autolabels.match_labels`) and a note saying what was taken.  Labels
        that name one landmark twice (``LKNE`` and ``LKNEE``) raise ``error`` naming them: refused, not
        guessed."""
        if not self.auto_labels or self.labels:          # a table of labels, or one matched already
            return self, []
        from dataclasses import replace
        from .autolabels import match_labels
        labels, problems = match_labels(file_labels)
        where = f"{path}: " if path else ""
        if problems:
            def said(problem: str) -> str:                # the point a landmark serves, for the reader
                core = problem.split(" ", 1)[0].split("_", 1)[-1]
                uses = [pt for pt, alts in POINTS.items() if any(core in alternative_landmarks(a) for a in alts)]
                return problem + (f" (the {' and '.join(uses)})" if uses else "")
            raise error(f"{where}the auto marker table cannot tell these labels apart: "
                        f"{'; '.join(said(x) for x in problems)}: write a marker table naming the ones to use "
                        "(docs/method.md \"Demonstrations\")")
        return replace(self, labels=labels), [labels_matched_note(path, labels)]

    def missing_hint(self) -> str:
        """What to say after "labels in the file: ..." when this table's markers are not in a file."""
        if self.auto_labels:
            return (" (the auto table matches common names by name and found no complete set: write a marker "
                    "table for this lab's names, docs/method.md \"Demonstrations\")")
        return (" (another lab's names: the marker table \"auto\" matches common ones by name, or write a table "
                "for them, docs/method.md \"Demonstrations\")")


def labels_matched_note(where: str, labels: dict) -> str:
    """The note saying which labels the ``auto`` table took for which landmark (``labels``: landmark ->
    label, as :meth:`MarkerTable.for_labels` matched them) in ``where`` (a file, or "a and 2 more
    file(s)"): written here only, for one file and for the cohort's files that share a mapping."""
    return ((f"{where}: " if where else "") + "labels matched by name: "
            + (", ".join(f"{k} = {v!r}" for k, v in sorted(labels.items())) or "none"))


def _check_points(path, pts) -> dict:
    out = {}
    if not isinstance(pts, dict):
        raise MarkerTableError(f"{path}: [points] must be a table")
    unknown = sorted(set(pts) - set(POINTS))
    if unknown:
        raise MarkerTableError(f"{path}: [points] has unknown point(s) {', '.join(unknown)}; known: {', '.join(POINTS)}")
    for name, allowed in POINTS.items():
        alts = pts.get(name)
        if alts is None:
            raise MarkerTableError(f"{path}: [points] {name} is missing (alternatives: {', '.join(allowed)})")
        if isinstance(alts, str):
            alts = [alts]
        if not (isinstance(alts, list) and alts and all(isinstance(a, str) for a in alts)):
            raise MarkerTableError(f"{path}: [points] {name} = {alts!r} must be a list of alternatives")
        bad = [a for a in alts if a not in allowed]
        if bad:
            raise MarkerTableError(f"{path}: [points] {name}: {', '.join(bad)} is not one of {', '.join(allowed)}")
        if name == "foot" and len(alts) < 2:
            raise MarkerTableError(f"{path}: [points] foot needs at least two of {', '.join(FOOT_LANDMARKS)}")
        out[name] = tuple(alts)
    return out


def load_marker_table(path=MARKERS_TOML) -> MarkerTable:
    """Read a marker table (a preset name from :data:`PRESETS` or a TOML file)."""
    if isinstance(path, str) and path in PRESETS:
        path = PRESETS[path]
    path = Path(path)
    text = read_user_text(path, "marker table", MarkerTableError, hint=f" (presets: {', '.join(PRESETS)})")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MarkerTableError(f"{path}: not a TOML marker table ({exc})") from None
    auto = data.get("auto_labels", False)
    if not isinstance(auto, bool):
        raise MarkerTableError(f"{path}: auto_labels = {auto!r} must be true or false")
    labels = data.get("labels", {})
    if auto and labels:
        raise MarkerTableError(f"{path}: auto_labels = true matches each file's labels by name: leave out [labels]")
    if auto and "points" not in data:
        raise MarkerTableError(f"{path}: auto_labels = true needs [points] (the alternatives per point)")
    if not auto and (not isinstance(labels, dict) or not labels):
        raise MarkerTableError(f"{path}: [labels] is missing or empty")
    if auto and data.get("require_all_labels", False) is True:
        raise MarkerTableError(f"{path}: auto_labels = true and require_all_labels = true: a table matched by name "
                               "cannot require labels")
    unknown = sorted(set(labels) - set(LANDMARKS))
    if unknown:
        raise MarkerTableError(f"{path}: [labels] has unknown marker(s) {', '.join(unknown)}; known: "
                               f"{', '.join(LANDMARKS)}")
    bad = [k for k, v in labels.items() if not (isinstance(v, str) and v.strip())]
    if bad:
        raise MarkerTableError(f"{path}: [labels] {bad[0]} must be a non-empty label string")
    require_all = data.get("require_all_labels", False)
    if not isinstance(require_all, bool):
        raise MarkerTableError(f"{path}: require_all_labels = {require_all!r} must be true or false")
    if "points" in data:
        points = _check_points(path, data["points"])
    else:                                   # the paper's layout: every one of the 21 markers, all required
        missing = [m for m in MARKERS if m not in labels]
        if missing:
            raise MarkerTableError(f"{path}: [labels] lacks {', '.join(missing)} (or give [points])")
        points, require_all = MarkerTable.__dataclass_fields__["points"].default_factory(), True
    lab = dict(data.get("lab", {}))
    for k, (typ, default) in _LAB_KEYS.items():
        if k not in lab:
            if default is None:
                raise MarkerTableError(f"{path}: [lab] {k} is missing")
            lab[k] = default
        if typ is float and isinstance(lab[k], int) and not isinstance(lab[k], bool):
            lab[k] = float(lab[k])
        if not isinstance(lab[k], typ) or isinstance(lab[k], bool):
            raise MarkerTableError(f"{path}: [lab] {k} = {lab[k]!r} must be {typ.__name__}")
    for k in ("vertical_axis", "forward_axis"):
        if lab[k] not in AXES:
            raise MarkerTableError(f"{path}: [lab] {k} = {lab[k]!r}: use {', '.join(AXES)}")
    if lab["vertical_axis"] != "auto" and lab["vertical_axis"][-1] == lab["forward_axis"][-1]:
        raise MarkerTableError(f"{path}: [lab] vertical_axis and forward_axis are both along {lab['forward_axis'][-1]}")
    if not (lab["frame_rate_hz"] > 0 and lab["cutoff_hz"] > 0 and lab["max_gap_frames"] >= 0):
        raise MarkerTableError(f"{path}: [lab] frame_rate_hz and cutoff_hz must be > 0, max_gap_frames >= 0")
    gap_s = lab.get("max_gap_s")
    if gap_s is not None and (isinstance(gap_s, bool) or not isinstance(gap_s, (int, float)) or not (0 <= gap_s <= 1)):
        raise MarkerTableError(f"{path}: [lab] max_gap_s = {gap_s!r} must be a number of seconds in 0..1")
    return MarkerTable(dict(labels), lab["forward_axis"], lab["frame_rate_hz"], lab["max_gap_frames"], lab["cutoff_hz"],
                       data.get("source", ""), lab["vertical_axis"], points, require_all, str(path),
                       None if gap_s is None else float(gap_s), auto)


def strip_label_prefixes(labels, path, error, prefixes=None, notes=None) -> list:
    """The file's marker labels without the subject prefix Vicon Nexus puts before them ("Subject1:LASI" ->
    "LASI").  ``prefixes``: the file's own list (C3D ``SUBJECTS:LABEL_PREFIXES`` when ``USES_PREFIXES``);
    without one, a single "<name>:" shared by every prefixed label (unlabelled trajectories such as "*0"
    have none) is taken as the prefix.  Labels that two prefixes turn into one (two subjects in a file)
    raise ``error`` naming the file; what was stripped is added to ``notes``."""
    labels = list(labels)
    given = sorted({p.strip() for p in (prefixes or []) if isinstance(p, str) and p.strip()}, key=len, reverse=True)
    if not given:
        heads = {lab.split(":", 1)[0] for lab in labels if ":" in lab}
        if len(heads) != 1 or not next(iter(heads)):
            return labels
        given = [next(iter(heads)) + ":"]
    out, used = [], set()
    for lab in labels:
        p = next((p for p in given if lab.startswith(p) and len(lab) > len(p)), "")
        out.append(lab[len(p):])
        if p:
            used.add(p)
    if not used:
        return labels
    seen = {}
    for lab, new in zip(labels, out):
        if new in seen and seen[new] != lab:          # the very same label twice: the reader's own check
            raise error(f"{path}: the labels {seen[new]!r} and {lab!r} are both {new!r} without their subject prefixes "
                        f"({', '.join(sorted(used))}): this tool reads one subject per file")
        seen[new] = lab
    if notes is not None:
        notes.append(f"{path}: marker labels read without their subject prefix "
                     f"{', '.join(repr(p) for p in sorted(used))}")
    return out
