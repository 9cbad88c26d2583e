"""Atomic file writes: the one helper every writer of a user's file goes through.

The content goes into a private temporary folder next to the target (same file system), then
``os.replace`` puts it in place: a reader sees the old file or the new one, never half of one; a write
that fails (full disk, an exception in the writer, Ctrl-C) leaves the old file intact and removes
everything it wrote.  Lowest floor that writes users' files (``hoap3``), so every package above can use it.
"""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Union

__all__ = ["write_atomic", "save_figure"]


def write_atomic(path, content: Union[str, bytes, Callable[[Path], object]], encoding: str = "utf-8") -> Path:
    """Write ``content`` to ``path`` atomically and return ``path``.

    ``content``: text, bytes, or a callable ``writer(tmp_path)`` that writes the file at ``tmp_path``
    (which has ``path``'s name, so ``savefig`` and ``np.savez`` see the right extension).
    """
    path = Path(path)
    if path.is_dir():                 # say so with the user's path, not the temporary one
        raise IsADirectoryError(errno.EISDIR, "is a folder; a file was to be written there", str(path))
    folder = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        tmp = folder / path.name
        if isinstance(content, bytes):
            with open(tmp, "wb") as fh:
                fh.write(content)
                fh.flush()
                os.fsync(fh.fileno())
        elif isinstance(content, str):
            with open(tmp, "w", encoding=encoding, newline="") as fh:
                fh.write(content)
                fh.flush()
                os.fsync(fh.fileno())
        else:
            content(tmp)
            if not tmp.is_file():
                raise OSError(f"{path}: the writer wrote nothing")
        os.replace(tmp, path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return path


def save_figure(fig, path, **savefig_kw) -> Path:
    """``fig.savefig(path, **savefig_kw)`` through :func:`write_atomic`, then close the figure."""
    import matplotlib.pyplot as plt
    try:
        return write_atomic(path, lambda tmp: fig.savefig(tmp, **savefig_kw))
    finally:
        plt.close(fig)
