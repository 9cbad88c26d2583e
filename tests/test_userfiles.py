"""hoap3.userfiles: the one reader of a user's text file, and every reader of users' files going through it."""
import os
from pathlib import Path

import pytest

from hoap3.userfiles import decode_user_text, read_user_text


class Oops(Exception):
    pass


def test_good_text_with_and_without_a_byte_order_mark(tmp_path):
    (tmp_path / "a.txt").write_bytes("x = 1\nnäme = 'é'\n".encode())
    (tmp_path / "b.txt").write_bytes(b"\xef\xbb\xbfx = 1\n")
    assert read_user_text(tmp_path / "a.txt", "thing", Oops) == "x = 1\nnäme = 'é'\n"
    assert read_user_text(str(tmp_path / "b.txt"), "thing", Oops) == "x = 1\n"


@pytest.mark.parametrize("content, message", [
    # the offsets and lines counted by hand from the bytes
    (b"a\nb\n\xffc", "x.txt: not a UTF-8 text file (line 3, byte offset 4: b'\\xff' is not UTF-8); expected a thing"),
    (b"abc\n\xe9t\xe9\n", "x.txt: not a UTF-8 text file (line 2, byte offset 4: b'\\xe9' is not UTF-8); expected a thing"),
    (b"ab\n\ncd\x00ef", "x.txt: not a UTF-8 text file (binary: a NUL byte at line 3, byte offset 6); expected a thing"),
    ("x = 1\n".encode("utf-16"), "x.txt: not a UTF-8 text file (UTF-16 or UTF-32 text, by its byte-order mark; "
                                 "save it as UTF-8); expected a thing"),
    (b"\x00\x00\xfe\xff\x00\x00\x00x", "x.txt: not a UTF-8 text file (UTF-16 or UTF-32"),
    (b" \n\t\n", "x.txt: empty; expected a thing"),
])
def test_what_is_wrong_is_named_with_the_file(tmp_path, content, message):
    (tmp_path / "x.txt").write_bytes(content)
    with pytest.raises(Oops) as info:
        read_user_text(tmp_path / "x.txt", "thing", Oops, empty_ok=False)
    assert str(info.value).startswith(f"{tmp_path}/{message}"), str(info.value)


def test_missing_folder_device_large_and_unreadable(tmp_path, monkeypatch):
    with pytest.raises(Oops, match=rf"^{tmp_path}/no.txt: no such answer file \(try yes\)$"):
        read_user_text(tmp_path / "no.txt", "answer file", Oops, hint=" (try yes)")
    with pytest.raises(Oops, match=rf"^{tmp_path}: is a folder, not an answer file$"):
        read_user_text(tmp_path, "answer file", Oops)
    with pytest.raises(Oops, match=r"^/dev/null: not a regular file \(a device, FIFO or socket\); expected a thing$"):
        read_user_text("/dev/null", "thing", Oops)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)                                      # reading it would block: refused before opening
    with pytest.raises(Oops, match="fifo: not a regular file"):
        read_user_text(fifo, "thing", Oops)
    (tmp_path / "big").write_bytes(b"x" * 11)
    with pytest.raises(Oops, match=r"big: 11 bytes, too large for a thing \(at most 10 bytes\)$"):
        read_user_text(tmp_path / "big", "thing", Oops, max_bytes=10)
    assert read_user_text(tmp_path / "big", "thing", Oops, max_bytes=11) == "x" * 11
    (tmp_path / "empty").write_bytes(b"")
    assert read_user_text(tmp_path / "empty", "thing", Oops) == ""          # empty_ok by default
    locked = tmp_path / "locked"
    locked.write_text("x")
    real = Path.read_bytes

    def deny(self):
        if self == locked:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)
    monkeypatch.setattr(Path, "read_bytes", deny)
    with pytest.raises(Oops, match=rf"^{locked}: cannot be read \(Permission denied\)$"):
        read_user_text(locked, "thing", Oops)
    with pytest.raises(Oops, match=r"cannot be read \(Not a directory\)"):
        read_user_text(tmp_path / "big" / "x", "thing", Oops)


def test_decoding_a_head_tolerates_only_a_character_cut_at_its_end():
    head = "ab€".encode()[:-1]                 # the euro sign's 3 bytes cut after 2
    assert decode_user_text(head, cut=True) == ("ab", None)
    assert decode_user_text(head)[0] is None and "line 1, byte offset 2" in decode_user_text(head)[1]
    assert decode_user_text(b"a\xffb", cut=True) == (None, "not a UTF-8 text file (line 1, byte offset 1: "
                                                            "b'\\xff' is not UTF-8)")


def _callers():
    from hoap3.files import HoapFileError, read_sequence, read_zmp_file
    from hoap3.robot import load_robot
    from humans.markers import MarkerTableError, load_marker_table
    from humans.reader import C3DError, SubjectTableError, read_markers_csv, read_subject_table
    from humans.trc import read_trc
    from standup.config import ConfigError, load_config
    from standup.pipeline import InputError
    from standup.runfiles import load_results
    return [(read_sequence, HoapFileError, "sequence file"), (read_zmp_file, HoapFileError, "ZMP file"),
            (load_robot, ValueError, "robot file"), (load_marker_table, MarkerTableError, "marker table"),
            (lambda p: read_markers_csv(p, 100.0), C3DError, "marker CSV file"),
            (read_subject_table, SubjectTableError, "subject table"), (read_trc, C3DError, "TRC"),
            (load_config, ConfigError, "configuration file"),
            (lambda p: load_results(p.parent), InputError, "results file")]


def test_every_reader_of_a_users_file_names_what_is_wrong_in_its_own_error_type(tmp_path):
    for i, (reader, error, what) in enumerate(_callers()):
        folder = tmp_path / str(i)
        folder.mkdir()
        bad = folder / "results.json"
        bad.write_bytes(b"ok\n\x00")
        with pytest.raises(error, match=rf"{bad}: not a UTF-8 text file \(binary: a NUL byte at line 2, byte offset 3\)"):
            reader(bad)
        bad.unlink()
        bad.mkdir()
        with pytest.raises(error, match=rf"{bad}: is a folder, not an? .*{what}"):
            reader(bad)


def test_utf16_without_a_byte_order_mark_is_named(tmp_path):
    (tmp_path / "x.txt").write_bytes("time,fx\n0.0,1.5\n".encode("utf-16-le"))
    with pytest.raises(Oops, match="looks like UTF-16 text without a byte-order mark"):
        read_user_text(tmp_path / "x.txt", "thing", Oops)


def test_a_huge_binary_file_is_refused_from_its_head(tmp_path):
    """A 1 GiB sparse file (NUL bytes) is refused by looking at its first 64 KiB, not read whole."""
    import resource
    big = tmp_path / "big.trc"
    with big.open("wb") as fh:
        fh.truncate(1 << 30)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(Oops, match=r"big.trc: not a UTF-8 text file \(binary: a NUL byte at line 1, byte offset 0\)"):
        read_user_text(big, "thing", Oops)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000      # kB: far below 1 GiB


def test_a_latin1_folder_name_from_the_command_line_is_refused_by_name(tmp_path, capsys):
    from standup.cli import main
    name = os.fsdecode(b"trials\xe9")            # how Python holds a Latin-1 name: a surrogate
    (tmp_path / name).mkdir()
    rc = main(["demonstrations", "--trials", str(tmp_path / name), "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert rc == 2 and "--trials" in err and "not valid UTF-8" in err and "trialsé" in err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


@pytest.mark.parametrize("kind", ["folder", "fifo", "dangling link"])
def test_a_force_plate_file_that_is_not_a_file_is_refused_not_skipped(tmp_path, kind):
    """<trial>.mot beside a recording that is a folder, a FIFO or a broken link: named, not silently
    left out (the force-plate check then vanished from the results without a word)."""
    from humans.cohort import process_folder
    from humans.synthetic import write_lab_session
    write_lab_session(tmp_path, reps=1)
    mot = next(tmp_path.glob("*.mot"))
    mot.unlink()
    {"folder": mot.mkdir, "fifo": lambda: os.mkfifo(mot), "dangling link": lambda: mot.symlink_to(tmp_path / "gone")}[kind]()
    with pytest.raises(Exception, match=f"{mot.name}: (is a folder|not a regular file|no such)"):
        process_folder(tmp_path)


@pytest.mark.parametrize("kind, says", [("fifo", "not a regular file"), ("loop", "a broken or looping symbolic link"),
                                        ("dangling", "a broken or looping symbolic link"), ("missing", "no such C3D file")])
def test_a_c3d_path_that_is_not_a_file_says_what_it_is(tmp_path, kind, says):
    from humans.c3d import C3DError, read_markers
    p = tmp_path / "t.c3d"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "loop":
        p.symlink_to(p)
    elif kind == "dangling":
        p.symlink_to(tmp_path / "gone.c3d")
    with pytest.raises(C3DError, match=f"t.c3d: {says}"):
        read_markers(p)
