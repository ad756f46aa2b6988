"""Small scenarios shared by tests."""

from __future__ import annotations

from typing import Any


def linear_scenario_dict() -> dict[str, Any]:
    """A fast linear-plant scenario (2 states, 1 input), as a scenario dict."""
    return {
        "name": "linear-small",
        "plant": {
            "model": "linear",
            "params": {"A": [[0.0, 1.0], [-1.0, -0.5]], "B": [[0.0], [1.0]], "E": [[0.0], [0.5]]},
        },
        "signals": {"attack": "zero", "disturbance": "zero"},
        "game": {
            "Qx": [1.0, 1.0],
            "R": [1.0],
            "T": [1.0],
            "S": [1.0],
            "u_bar": [50.0],
            "lambda_x": 0.0,
        },
        "design": {"deadline": 1.0, "stack_size": 20},
        "learner": {
            "warm_start": {"kind": "none", "radius": 1.0},
            "policy_iterations": 0,
            "bank": {"windows": 60},
            "probe_amplitude": 0.5,
        },
        "simulation": {"x0": [0.5, -0.5], "horizon": 1.0},
    }
