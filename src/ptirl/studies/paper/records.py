"""What a reproduction measured: :class:`RunRecord` (one online run) and
:class:`Reproduction` (everything, and ``report.json``'s content)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ptirl.design import DesignResult
from ptirl.experiments.runner import RunResult
from ptirl.studies.paper.config import PROTOCOLS

__all__ = ["Reproduction", "RunRecord"]


@dataclass
class RunRecord:
    """One online run of the reproduction."""

    protocol: str
    method: str
    ic: str
    x0: np.ndarray
    result: RunResult
    row: dict[str, Any]


@dataclass
class Reproduction:
    """Everything :func:`ptirl.studies.paper.reproduce` measured (the package docstring)."""

    quick: bool
    headline: str
    protocols: tuple[str, ...]
    designs: dict[float, DesignResult]
    records: list[RunRecord]
    stacks: dict[str, dict[float, dict[str, Any]]]
    weights: dict[str, dict[float, dict[str, Any]]]
    claims: dict[str, list[dict[str, Any]]]
    design_numbers: list[dict[str, Any]]
    #: The certificates next to the nominal run, per protocol (those of
    #: :data:`~.config.CERTIFIED_PROTOCOLS` that ran) and deadline.
    certificates: dict[str, dict[float, dict[str, Any]]]
    variants: list[dict[str, Any]]
    settings: dict[str, Any]
    wall_time_s: float
    timings: dict[str, float] = field(default_factory=dict)
    #: Model-based references (:data:`REFERENCES`): rows, and the trajectories behind them.
    references: list[dict[str, Any]] = field(default_factory=list)
    reference_paths: dict[str, Any] = field(default_factory=dict)
    #: :attr:`Scenario.seed` of every scenario of the reproduction (``ptirl reproduce --seed``).
    seed: int = 0

    def rows(self, protocol: str | None = None) -> list[dict[str, Any]]:
        """The run table (all protocols, or one)."""
        return [r.row for r in self.records if protocol is None or r.protocol == protocol]

    def record(
        self, protocol: str, method: str, deadline: float, ic: str = "nominal"
    ) -> RunRecord | None:
        """The run of ``method`` at ``deadline`` from ``ic`` under ``protocol`` (or ``None``)."""
        for r in self.records:
            if (
                r.protocol == protocol
                and r.method == method
                and r.ic == ic
                and math.isclose(r.row["deadline"], deadline)
            ):
                return r
        return None

    def to_json(self) -> dict[str, Any]:
        """The content of ``report.json``."""
        return {
            "quick": self.quick,
            "wall_time_s": self.wall_time_s,
            "timings_s": self.timings,
            "headline_protocol": self.headline,
            "protocols": {p: PROTOCOLS[p].description for p in self.protocols},
            "settings": self.settings,
            "claims": self.claims[self.headline],
            "claims_by_protocol": self.claims,
            "design_numbers": self.design_numbers,
            "runs": self.rows(),
            "all_runs_respect_u_bound": all(r.row["u_bound_respected"] for r in self.records),
            "stacks": {p: {str(d): v for d, v in s.items()} for p, s in self.stacks.items()},
            "critic": {p: {str(d): v for d, v in s.items()} for p, s in self.weights.items()},
            "certificates": {
                str(d): v for d, v in self.certificates.get(self.headline, {}).items()
            },
            "certificates_by_protocol": {
                p: {str(d): v for d, v in c.items()} for p, c in self.certificates.items()
            },
            "variants": self.variants,
            "references": self.references,
        }
