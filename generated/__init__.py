"""The generated C code of every model in ``derive/models.toml``, and helpers to build and load it.

This folder is written by ``python -m derive`` (never by hand, except this file); ``python -m derive
--check`` fails when it differs from what the derivation produces now.  Libraries are compiled into a
per-user cache folder (mode 0700, :func:`cache_dir`) and checked before they are loaded.

A doctest (run by ``tests/test_codegen.py``): HOAP-3 sitting still, torques and ZMP from the C.

>>> import numpy as np, generated
>>> [p.name for p in generated.sources("fatip3")]     # the .c files to compile into firmware
['fatip3.c', 'fatip3_casadi.c']
>>> lib = generated.load("fatip3")                      # gcc -O2, strict warnings; loaded through ctypes
>>> p = [9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264]   # g, h, m_1..m_3, l_1..l_3 (SI)
>>> q, still = np.radians([10.0, 10.0, 10.0]), np.zeros(3)
>>> status, (tau, u) = lib.call("id", q, still, still, p)       # inverse dynamics: -> (tau, u)
>>> status == lib.OK, round(float(u[0]), 4)      # statically u_1 = -g M x_com (docs/conventions.md)
(True, -5.0963)
>>> status, (x_zmp, f) = lib.call("zmp", q, still, still, p)
>>> round(float(x_zmp[0]), 5), round(float(f[1]), 3)   # still: ZMP = x_com, F_z = g M
(0.10595, 48.102)
>>> lib.call("zmp", [np.nan, 0.0, 0.0], still, still, p)[0] == lib.ERR_NONFINITE
True
>>> status, (tau2, u2, x_zmp2, f2) = lib.call("id_zmp", q, still, still, p)   # both in one call
>>> status == lib.OK and np.array_equal(u2, u) and x_zmp2[0] == x_zmp[0] and np.array_equal(f2, f)
True
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import json
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["ROOT", "models", "manifest", "model_dir", "sources", "build_shared", "load", "CModel",
           "STRICT_CFLAGS", "BuildError", "cache_dir", "check_private_dir", "load_library"]

ROOT = Path(__file__).resolve().parent
#: The flags the tests build every generated file with.
STRICT_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror")


class BuildError(RuntimeError):
    """The C compiler failed; the message carries its command line and output."""


def models(root: Path = ROOT) -> list[str]:
    """Names of the generated models under ``root``."""
    return sorted(p.parent.name for p in Path(root).glob("*/*.json"))


def model_dir(name: str, root: Path = ROOT) -> Path:
    """The folder of model ``name`` (``root`` lets you use code generated elsewhere)."""
    d = Path(root) / name
    if not (d / f"{name}.json").is_file():
        raise FileNotFoundError(f"no generated model {name!r} in {root} (have: {', '.join(models(root)) or 'none'}); "
                                "add it to derive/models.toml and run `python -m derive`")
    return d


def manifest(name: str, root: Path = ROOT) -> dict:
    """Parameter layout, function signatures and the hash of what produced the model's code."""
    return json.loads((model_dir(name, root) / f"{name}.json").read_text())


def sources(name: str, root: Path = ROOT) -> list[Path]:
    """The C files to compile for model ``name`` (public API and CasADi code)."""
    d = model_dir(name, root)
    return [d / f"{name}.c", d / f"{name}_casadi.c"]


def cache_dir() -> Path:
    """The per-user build cache, created with mode 0700 and checked (:func:`check_private_dir`).

    ``$XDG_CACHE_HOME/standup/build`` (if set to an absolute path), else ``~/.cache/standup/build``;
    where the home folder cannot be written, ``<tempdir>/standup-build-<uid>``.  Never a shared,
    predictable folder that another local user could fill with a library of their own.
    """
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    candidates = [base / "standup" / "build", Path(tempfile.gettempdir()) / f"standup-build-{os.getuid()}"]
    errors = []
    for d in candidates:
        try:
            d.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError as exc:
            errors.append(f"{d}: {exc.strerror or exc}")
            continue
        st = os.lstat(d)
        if stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            os.chmod(d, 0o700)          # ours and writable by us only: tightening it is safe
        return check_private_dir(d, private=True)
    raise BuildError("no usable build cache folder: " + "; ".join(errors))


def check_private_dir(path: Path, private: bool) -> Path:
    """Refuse (:class:`BuildError`) a build folder that another user could write into: it must be a
    real folder (not a symlink) owned by this user with no write bit for group or others, and with
    ``private`` (the cache) mode 0700 exactly.  Returns ``path``."""
    st = os.lstat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise BuildError(f"build folder {path} is not a folder (a symlink or a file): refusing to build or load there")
    if st.st_uid != os.getuid():
        raise BuildError(f"build folder {path} belongs to uid {st.st_uid}, not to you (uid {os.getuid()}): "
                         "refusing to build or load a library there")
    mode = stat.S_IMODE(st.st_mode)
    if mode & (stat.S_IWGRP | stat.S_IWOTH) or (private and mode != 0o700):
        raise BuildError(f"build folder {path} has mode {mode:04o}; it must be {'0700' if private else 'writable by you only'}"
                         f" (chmod 700 {path}): refusing to build or load a library there")
    return path


def _check_library(lib: Path) -> None:
    st = os.lstat(lib)
    if not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise BuildError(f"{lib} is not a regular file owned by you and writable by you only "
                         f"(uid {st.st_uid}, mode {stat.S_IMODE(st.st_mode):04o}): refusing to load it")


def load_library(path: str | Path) -> ctypes.CDLL:
    """``ctypes.CDLL`` of a library built by :func:`build_shared`, after checking that it and its
    folder belong to this user and nobody else can write them.  Every compiled library of the project
    is loaded through here."""
    path = Path(path)
    check_private_dir(path.parent, private=False)
    _check_library(path)
    return ctypes.CDLL(str(path))


def _source_key(cc: str, flags: list[str], srcs: list[Path]) -> str:
    """sha256 of the compiler, the flags, every source and every header of the folders it includes."""
    dirs = {Path(f[2:]) for f in flags if f.startswith("-I")} | {s.parent for s in srcs}
    headers = sorted(h for d in dirs for h in Path(d).glob("*.h"))
    h = hashlib.sha256("\0".join([cc, *flags]).encode())
    for f in [*srcs, *headers]:
        h.update(b"\0" + str(f.name).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:24]


def build_shared(name: str, out_dir: str | Path | None = None, cflags=("-O2",), cc: str = "gcc",
                 extra_sources=(), root: Path = ROOT) -> Path:
    """Compile the model (plus ``extra_sources``) into a shared library and return its path.

    The library goes into ``out_dir`` or the per-user cache (:func:`cache_dir`); its file name carries
    a hash of the compiler, the flags, the sources and the headers beside them, so a rebuild happens
    only when one of them changed.  Load it with :func:`load_library`.
    """
    srcs = [*sources(name, root), *map(Path, extra_sources)]
    flags = [*STRICT_CFLAGS, *cflags, "-fPIC", "-shared", f"-I{model_dir(name, root)}"]
    key = _source_key(cc, flags, srcs)
    if out_dir is None:
        out_dir = cache_dir()
    else:
        out_dir = Path(out_dir)
        out_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
        check_private_dir(out_dir, private=False)
    lib = out_dir / f"lib{name}-{key}.so"
    if os.path.lexists(lib):
        _check_library(lib)
        return lib
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found on PATH")
    fd, tmp = tempfile.mkstemp(prefix=f".{lib.stem}.", suffix=".tmp.so", dir=out_dir)   # concurrent builds never share a file
    os.close(fd)
    cmd = [cc, *flags, *map(str, srcs), "-o", tmp, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
        os.chmod(tmp, 0o755)
        os.replace(tmp, lib)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
    return lib


class CModel:
    """ctypes access to one compiled model's public C API, with numpy in and out."""

    def __init__(self, name: str, lib_path: str | Path, root: Path = ROOT):
        self.name = name
        self.manifest = manifest(name, root)
        self.lib = load_library(lib_path)
        self.nq = self.manifest["spec"]["n_links"]
        for code, value in self.manifest.get("status_codes", {}).items():   # OK, ERR_ARG, ... as in <name>.h
            setattr(self, code, value)
        self.np = len(self.manifest["params"])
        dptr = ctypes.POINTER(ctypes.c_double)
        self._fns = {}
        for key, info in self.manifest["functions"].items():
            fn = getattr(self.lib, info["c_name"])
            fn.restype = ctypes.c_int
            fn.argtypes = [dptr] * (len(info["inputs"]) + len(info["outputs"]))
            self._fns[key] = (fn, info)
        self.lib[f"{name}_check_params"].argtypes = [dptr]
        self.lib[f"{name}_check_params"].restype = ctypes.c_int

    def call(self, key: str, *inputs) -> tuple[int, list[np.ndarray]]:
        """Call a generated function by its key (id, fd, zmp, com, terms, lin, id_zmp); returns (status,
        outputs)."""
        fn, info = self._fns[key]
        args = []
        if len(inputs) != len(info["inputs"]):
            raise ValueError(f"{info['c_name']} takes {len(info['inputs'])} inputs "
                             f"({', '.join(i for i, _ in info['inputs'])}), got {len(inputs)}")
        for (iname, size), value in zip(info["inputs"], inputs):
            arr = np.ascontiguousarray(value, dtype=float).reshape(-1)
            if arr.size != size:
                raise ValueError(f"{info['c_name']}: input {iname} needs {size} values, got {arr.size}")
            args.append(arr)
        outs = [np.zeros(size) for _, size in info["outputs"]]
        dptr = ctypes.POINTER(ctypes.c_double)
        status = fn(*[a.ctypes.data_as(dptr) for a in args + outs])
        return status, outs

    def check_params(self, p) -> int:
        arr = np.ascontiguousarray(p, dtype=float)
        return self.lib[f"{self.name}_check_params"](arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))


def load(name: str, cflags=("-O2",), out_dir=None, root: Path = ROOT) -> CModel:
    """Compile (if needed) and load the generated C of model ``name``."""
    return CModel(name, build_shared(name, out_dir=out_dir, cflags=cflags, root=root), root)
