"""A file's marker labels matched to this tool's landmarks by name, for the ``auto`` marker table.

Labs name the same landmark in many ways: Plug-in Gait ``LASI`` / ``LKNE`` / ``LHEE``, OpenSim's example
sets ``R.ASIS`` / ``R.Knee.Lat`` / ``R.Toe.Tip`` / ``V.Sacral``, Qualisys' IOR/CAST sets ``L_IAS`` /
``L_FLE`` / ``L_FAL`` / ``L_FCC`` / ``L_FM1``, and ``r_knee_lat``, ``KneeLat_R``, ``Left ASIS`` and so on.
A label is read as side + landmark word: letters only, in lower case (separators ``. _ - :`` and spaces
dropped, a subject prefix ``Name:`` dropped), the side a leading ``l`` / ``r`` / ``left`` / ``right``, or a
trailing one set off as a word (after a separator or a change to upper case: ``knee_r``, ``HeelL``; the
last letter of ``LFEL`` or ``HEEL`` is no side); the landmark word one of :data:`WORDS` (this module's
list, from the marker-set conventions named above).  Single landmarks (C7, the sacrum) have no side.

What this cannot know, so the caller says it (:func:`match_labels` returns it): which labels were
taken for which landmark, and the labels two landmarks (or two spellings of one) both claim: a file
with ``LASI`` and ``L_ASIS`` (or ``LKNE`` and ``LKNEE``) is refused rather than guessed, naming them
(:meth:`humans.markers.MarkerTable.for_labels`).  A lab whose names this does not read
writes a marker table instead (docs/method.md, "Demonstrations").
"""
from __future__ import annotations

import re

__all__ = ["WORDS", "SINGLE", "normalise", "match_labels"]

#: landmark (this tool's name, without side) -> the words labs use for it, normalised (lower-case letters
#: and digits).  Plug-in Gait's ``TOE`` sits on the second metatarsal head (MT2), a toe tip is ``toetip``.
WORDS = {
    "ASIS": ("asis", "asi", "ias", "antsupiliacspine"),
    "PSIS": ("psis", "psi", "ips", "postsupiliacspine"),
    "GTRO": ("gtro", "gtr", "troc", "trochanter", "greatertrochanter", "ftc"),
    "HJC": ("hjc", "hipjc", "hipjointcentre", "hipjointcenter"),
    "LEPI": ("lepi", "kneelat", "latknee", "lateralknee", "kneelateral", "lfe", "fle", "lke", "lek",
             "latepicondyle", "lateralepicondyle", "femlatepicondyle"),
    "KNE": ("kne", "knee"),
    "LMAL": ("lmal", "lmall", "anklelat", "latankle", "lateralankle", "anklelateral", "lm", "fal",
             "latmalleolus", "lateralmalleolus", "malleoluslat"),
    "ANK": ("ank", "ankle"),
    "HEEL": ("hee", "heel", "cal", "calc", "calcaneus", "fcc"),
    "TOE": ("toetip", "toetop", "hallux"),
    "MT1": ("mt1", "1mt", "mh1", "met1", "fm1", "mtp1", "1meta", "p1mt", "meta1", "firstmet"),
    "MT2": ("toe", "mt2", "2mt", "mh2", "met2", "fm2", "mtp2", "2meta", "meta2"),
    "MT5": ("mt5", "5mt", "mh5", "met5", "fm5", "mtp5", "5meta", "p5mt", "meta5", "vmh", "fifthmet"),
    "ACRO": ("acro", "acromion", "acromium", "sae"),
    "SHO": ("sho", "shoulder", "shou"),
    "C7": ("c7", "cv7", "vc7"),
    "SACR": ("sacr", "sacrum", "sacral", "vsacral", "midpsis"),
}
#: landmarks without a side
SINGLE = ("C7", "SACR")
_SIDES = (("left", "L"), ("right", "R"), ("l", "L"), ("r", "R"))
_WORD_OF = {w: lm for lm, ws in WORDS.items() for w in ws}


def normalise(label: str) -> str:
    """``label`` in lower-case letters and digits, a subject prefix ``Name:`` dropped."""
    return re.sub(r"[^0-9a-z]", "", label.rsplit(":", 1)[-1].lower())


def _trailing_side(label: str, side: str) -> bool:
    """Whether ``label`` ends with the side word ``side`` set off as a word: after a separator (``knee_r``,
    ``Heel.L``, ``ASIS left``) or a change to upper case (``HeelL``, ``KneeLatR``, ``HeelLeft``); never the
    last letter of an all-caps or all-lower word (Plug-in Gait's ``LFEL`` is a femur axis point, ``HEEL``
    a heel, ``LMALL`` no right-left pair)."""
    raw = re.sub(r"[^0-9A-Za-z._\- ]", "", label.rsplit(":", 1)[-1]).rstrip(" ._-")
    if len(raw) <= len(side) or raw[-len(side):].lower() != side:
        return False
    before, first = raw[-len(side) - 1], raw[-len(side)]
    return before in "._- " or (before.islower() and first.isupper())


def _read(label: str) -> list[str]:
    """The landmarks (this tool's names, ``L_``/``R_`` for bilateral ones) ``label`` can be read as."""
    n = normalise(label)
    out = []
    if _WORD_OF.get(n) in SINGLE:
        out.append(_WORD_OF[n])
    for side, s in _SIDES:
        for word in (n[len(side):] if n.startswith(side) else None,
                     n[:-len(side)] if n.endswith(side) and _trailing_side(label, side) else None):
            lm = _WORD_OF.get(word) if word else None
            if lm and lm not in SINGLE and f"{s}_{lm}" not in out:
                out.append(f"{s}_{lm}")
    return out


def match_labels(labels) -> tuple[dict, list[str]]:
    """(landmark -> label, problems) for a file's ``labels``: each landmark the labels name once; a
    landmark two labels name, and a label read as two landmarks, are left out and listed in ``problems``
    (sentences naming the labels)."""
    claims: dict = {}
    problems = []
    for label in labels:
        reads = _read(label)
        if len(reads) > 1:
            problems.append(f"label {label!r} reads as {' or '.join(reads)}")
            continue
        for lm in reads:
            claims.setdefault(lm, []).append(label)
    # "toe": Plug-in Gait's second metatarsal head, unless the file names that otherwise too (L_MT2 and
    # L_TOE, this tool's own names): then the toe tip
    for side in ("L", "R"):
        ls = claims.get(f"{side}_MT2", [])
        toes = [x for x in ls if normalise(x) in {f"{w}toe" for w, s in _SIDES if s == side}
                | {f"toe{w}" for w, s in _SIDES if s == side}]
        if len(ls) > 1 and len(toes) == 1 and f"{side}_TOE" not in claims:
            ls.remove(toes[0])
            claims[f"{side}_TOE"] = toes
    out = {}
    for lm, ls in claims.items():
        if len(ls) > 1:
            problems.append(f"{lm} is named by {', '.join(repr(x) for x in ls)}")
        else:
            out[lm] = ls[0]
    return out, problems
