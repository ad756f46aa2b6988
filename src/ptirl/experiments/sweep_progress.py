"""How a sweep reports progress: :class:`ProgressMeter` and the silent default."""

from __future__ import annotations

import abc

__all__ = ["NoProgress", "ProgressMeter"]


class ProgressMeter(abc.ABC):
    """Progress of a sweep, injected like diffrax's progress meters.

    ``start`` is called once per phase with the number of runs it will simulate,
    ``advance`` after every chunk with the runs finished in it, ``note`` with a line of
    text about slow non-simulation work (data protocols), ``close`` at the end of the phase.
    """

    @abc.abstractmethod
    def start(self, total: int, label: str) -> None:
        """A phase of ``total`` runs named ``label`` begins."""

    @abc.abstractmethod
    def advance(self, n: int) -> None:
        """``n`` more runs of the phase finished."""

    @abc.abstractmethod
    def note(self, text: str) -> None:
        """A line about work that is not simulation (data protocols)."""

    @abc.abstractmethod
    def close(self) -> None:
        """The phase ended (also after Ctrl-C)."""


class NoProgress(ProgressMeter):
    """Reports nothing (the default)."""

    def start(self, total: int, label: str) -> None:
        """Nothing."""

    def advance(self, n: int) -> None:
        """Nothing."""

    def note(self, text: str) -> None:
        """Nothing."""

    def close(self) -> None:
        """Nothing."""
