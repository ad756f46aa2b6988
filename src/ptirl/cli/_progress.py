"""The sweep's progress line on stderr (``ptirl sweep``).

Apart from :mod:`ptirl.cli._sweep` so that building the parser does not import the sweep
(and JAX): :class:`~ptirl.experiments.sweep.ProgressMeter` is the base class.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

from ptirl.experiments.sweep import ProgressMeter


class TextProgress(ProgressMeter):
    """A plain-text progress line per chunk on ``stream`` (stderr)."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stderr
        self.total = self.done = 0
        self.label = ""
        self.t0 = time.perf_counter()

    def _say(self, text: str) -> None:
        print(f"[ptirl sweep] {text}", file=self.stream, flush=True)

    def start(self, total: int, label: str) -> None:
        """A phase of ``total`` runs begins."""
        self.total, self.done, self.label, self.t0 = total, 0, label, time.perf_counter()
        self._say(f"{label}: {total} runs")

    def advance(self, n: int) -> None:
        """``n`` more runs finished."""
        self.done += n
        elapsed = time.perf_counter() - self.t0
        left = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        bar = "#" * round(20 * self.done / max(self.total, 1))
        self._say(
            f"{self.label}: [{bar:<20s}] {self.done}/{self.total} runs, "
            f"{elapsed:.0f} s elapsed, ~{left:.0f} s left"
        )

    def note(self, text: str) -> None:
        """A line about other work (data protocols)."""
        self._say(text)

    def close(self) -> None:
        """The phase ended."""
