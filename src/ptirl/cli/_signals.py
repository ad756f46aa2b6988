"""SIGTERM handled as Ctrl-C while a command runs, so that ``timeout``, a batch scheduler or
``kill`` stops a run the way Ctrl-C does: what was computed is kept, marked incomplete.

:func:`stop_signals` installs the handler for the duration of a command (and restores the
one before); :func:`stopped_by` names the signal that stopped it and :func:`exit_code` gives
the shell's code for it (130 for Ctrl-C, 143 for SIGTERM).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from types import FrameType

__all__ = ["exit_code", "stop_signals", "stopped_by"]

_received: list[int] = []


def _on_term(signum: int, frame: FrameType | None) -> None:
    del frame
    _received.append(signum)
    raise KeyboardInterrupt("SIGTERM")


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """While the block runs, SIGTERM raises ``KeyboardInterrupt`` (as Ctrl-C does)."""
    _received.clear()
    try:
        before = signal.signal(signal.SIGTERM, _on_term)
    except ValueError:  # not the main thread (ptirl.cli.main called from a thread)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


def stopped_by() -> str:
    """``"SIGTERM"`` when SIGTERM stopped the command, else ``"Ctrl-C"``."""
    return "SIGTERM" if _received else "Ctrl-C"


def exit_code() -> int:
    """The exit code of a stopped command: 128 + the signal's number, as shells use."""
    return 128 + (signal.SIGTERM if _received else signal.SIGINT)
