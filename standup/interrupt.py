"""Ctrl-C and SIGTERM: recorded, turned into ``KeyboardInterrupt``, and re-raised at the next check.

CasADi and ctypes calls made from a Python loop can swallow the ``KeyboardInterrupt`` the handler
raises inside them (the solver returns, the loop goes on).  The signal is therefore also recorded, and
:func:`check` (called at every step of a run, before a run folder is renamed and when a command
returns) raises it again, so an interrupt always ends the command with exit 130 and no run folder.
"""
from __future__ import annotations

import contextlib
import signal

__all__ = ["install", "restore", "interrupted", "check", "deferred", "SIGNALS"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []


def _handler(signum, frame):
    _received.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def install() -> dict:
    """Handle SIGINT and SIGTERM this way (the command line does it once, at start); returns the
    previous handlers (for :func:`restore`)."""
    _received.clear()
    return {s: signal.signal(s, _handler) for s in SIGNALS}


def restore(previous: dict) -> None:
    for s, h in previous.items():
        signal.signal(s, h)


def interrupted() -> bool:
    """Whether a SIGINT or SIGTERM arrived since :func:`install`."""
    return bool(_received)


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a signal arrived, even if the code it hit swallowed the first one."""
    if _received:
        raise KeyboardInterrupt(signal.Signals(_received[0]).name)


@contextlib.contextmanager
def deferred():
    """Hold SIGINT / SIGTERM back (they are delivered on exit) while a folder is renamed or removed."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
