"""The paper's marker set, the label table of a lab, and what the pendulum needs from the markers."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

__all__ = ["MARKERS", "MarkerTable", "load_marker_table", "MARKERS_TOML"]

MARKERS_TOML = Path(__file__).resolve().parent / "markers.toml"
_BILATERAL = ("MT1", "MT5", "LMAL", "LEPI", "GTRO", "ASIS", "PSIS", "ACRO", "ELB", "WRI")
#: the 21 markers, in this tool's names
MARKERS = tuple(f"{s}_{m}" for m in _BILATERAL for s in ("L", "R")) + ("C7",)
_LAB_KEYS = {"forward_axis": str, "frame_rate_hz": float, "max_gap_frames": int, "cutoff_hz": float}


@dataclass(frozen=True)
class MarkerTable:
    labels: dict            # tool name -> label in the files
    forward_axis: str
    frame_rate_hz: float
    max_gap_frames: int
    cutoff_hz: float
    source: str = ""


def load_marker_table(path=MARKERS_TOML) -> MarkerTable:
    """Read a marker table (label mapping and lab settings); every one of the 21 markers must be mapped."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such marker table") from None
    labels = data.get("labels", {})
    missing = [m for m in MARKERS if m not in labels]
    if missing:
        raise ValueError(f"{path}: [labels] lacks {', '.join(missing)}")
    unknown = sorted(set(labels) - set(MARKERS))
    if unknown:
        raise ValueError(f"{path}: [labels] has unknown marker(s) {', '.join(unknown)}; known: {', '.join(MARKERS)}")
    lab = data.get("lab", {})
    for k, typ in _LAB_KEYS.items():
        if k not in lab:
            raise ValueError(f"{path}: [lab] {k} is missing")
        if typ is float and isinstance(lab[k], int) and not isinstance(lab[k], bool):
            lab[k] = float(lab[k])
        if not isinstance(lab[k], typ) or isinstance(lab[k], bool):
            raise ValueError(f"{path}: [lab] {k} = {lab[k]!r} must be {typ.__name__}")
    if lab["forward_axis"] not in ("x", "y", "-x", "-y"):
        raise ValueError(f"{path}: [lab] forward_axis = {lab['forward_axis']!r}: use x, y, -x or -y")
    return MarkerTable(dict(labels), lab["forward_axis"], lab["frame_rate_hz"], lab["max_gap_frames"], lab["cutoff_hz"],
                       data.get("source", ""))
