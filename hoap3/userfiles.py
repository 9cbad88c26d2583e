"""Reading a user's text file: the one helper every reader of a user's text file goes through.

:func:`read_user_text` returns the text of a UTF-8 file (a byte-order mark allowed) or raises the
caller's error type with a message that names the file and what is wrong with it: missing, a folder,
not a regular file (a device, a FIFO: reading it would hang or never end), too large, unreadable
(permissions), not UTF-8 (with the line and byte offset of the first bad byte), UTF-16/32 text, binary
(a NUL byte), empty where the caller says emptiness matters.  :func:`decode_user_text` is the decoding
part alone, for a reader that has the bytes (e.g. the head of a file it sniffs).  Lowest floor that
reads users' files (``hoap3``, beside :mod:`hoap3.atomic`), so every package above can use it
(``derive`` keeps its own: it must not import ``hoap3``).
"""
from __future__ import annotations

import stat
from pathlib import Path

__all__ = ["read_user_text", "decode_user_text"]

_HEAD = 1 << 16          # bytes looked at before the rest of a file is read

_WIDE_BOMS = (b"\xff\xfe", b"\xfe\xff", b"\x00\x00\xfe\xff")      # UTF-16 LE / BE, UTF-32 BE (LE starts ff fe)


def _a(what: str) -> str:
    return ("an " if what[:1].lower() in "aeiou" else "a ") + what


def _line(raw: bytes, offset: int) -> int:
    return raw.count(b"\n", 0, offset) + 1


def decode_user_text(raw: bytes, cut: bool = False) -> tuple[str | None, str | None]:
    """``(text, None)`` for UTF-8 text without NUL bytes (a UTF-8 byte-order mark is dropped), else
    ``(None, why)`` with ``why`` starting "not a UTF-8 text file" and naming the line and byte offset.
    ``cut``: ``raw`` is the head of a longer file, so a character cut at its end is not an error."""
    if raw.startswith(_WIDE_BOMS):
        return None, "not a UTF-8 text file (UTF-16 or UTF-32 text, by its byte-order mark; save it as UTF-8)"
    nul = raw.find(b"\0")
    if nul >= 0:
        head = raw[:256]
        ev, od = head[0::2], head[1::2]

        def mostly_nul(b):
            return b.count(0) >= 0.9 * len(b)

        def mostly_not(b):
            return b.count(0) <= 0.1 * len(b)
        if len(head) >= 4 and ((mostly_nul(od) and mostly_not(ev)) or (mostly_nul(ev) and mostly_not(od))):
            return None, ("not a UTF-8 text file (it looks like UTF-16 text without a byte-order mark: every other "
                          "byte is NUL; save it as UTF-8)")
        return None, f"not a UTF-8 text file (binary: a NUL byte at line {_line(raw, nul)}, byte offset {nul})"
    try:
        return raw.decode("utf-8-sig"), None
    except UnicodeDecodeError as exc:
        if cut and exc.reason == "unexpected end of data":
            return raw[:exc.start].decode("utf-8-sig"), None
        return None, (f"not a UTF-8 text file (line {_line(raw, exc.start)}, byte offset {exc.start}: "
                      f"{raw[exc.start:exc.start + 1]!r} is not UTF-8)")


def read_user_text(path, what: str, error: type[Exception] = ValueError, *, empty_ok: bool = True,
                   max_bytes: int | None = None, hint: str = "") -> str:
    """The text of the user's file ``path``, or ``error`` with a message naming ``path`` and what is wrong.

    ``what``: the kind of file, as the messages name it ("configuration file", "marker table");
    ``empty_ok=False``: a file of only white space is refused; ``max_bytes``: a larger file is refused
    before it is read; ``hint`` is added to the message for a missing file (e.g. the presets one may name).
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise error(f"{path}: no such {what}{hint}") from None
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a folder, not {_a(what)}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: not a regular file (a device, FIFO or socket); expected {_a(what)}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise error(f"{path}: {st.st_size} bytes, too large for {_a(what)} (at most {max_bytes} bytes)")
    try:
        if st.st_size > _HEAD:
            # the head first: a binary or UTF-16 file (a 1 GB sparse one) is refused without reading it all
            with path.open("rb") as fh:
                _, why = decode_user_text(fh.read(_HEAD), cut=True)
            if why is not None:
                raise error(f"{path}: {why}; expected {_a(what)}")
        raw = path.read_bytes()
    except FileNotFoundError:                     # removed since the stat
        raise error(f"{path}: no such {what}{hint}") from None
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    text, why = decode_user_text(raw)
    if why is not None:
        raise error(f"{path}: {why}; expected {_a(what)}")
    if not empty_ok and not text.strip():
        raise error(f"{path}: empty; expected {_a(what)}")
    return text
