"""``ptirl show DIR``: summarise a results directory, verify its hashes, redraw its figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

#: Metrics printed by ``ptirl show`` when a run has them.
SHOWN_METRICS = (
    "state_norm_at_deadline",
    "entry_time",
    "max_abs_u",
    "final_state_norm",
    "sigma_min",
    "cond",
    "simulated_until",
    "stopped_during",
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl show DIR``."""
    p = subparsers.add_parser(
        "show",
        help="summarise a results directory and verify its files against the manifest",
        description="Print what a results directory holds (command, scenario and its hash, "
        "seed, status, key metrics) and verify the SHA-256 of every file its manifest.json "
        "lists. Exits with code 2, naming the files, if any is missing or changed. With "
        "--figures, redraws the run figures from the stored trajectory.",
    )
    p.add_argument("directory", metavar="DIR", help="a results directory (ptirl run/design --out)")
    p.add_argument(
        "--figures",
        action="store_true",
        help="redraw the figures from the stored trajectory (into DIR/redrawn unless "
        "--figures-dir is given)",
    )
    p.add_argument(
        "--figures-dir",
        metavar="OUT",
        default=None,
        help="where --figures writes the PNG files [default: DIR/redrawn]",
    )
    p.set_defaults(handler=_run_show)
    return p


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _run_show(args: argparse.Namespace) -> int:
    from ptirl.results import verify_results

    directory = Path(args.directory)
    check = verify_results(directory)
    m = check.manifest
    lines = [f"results     {directory}"]
    deps = m.get("dependencies") or {}
    py = (m.get("python") or {}).get("version", "?")
    lines.append(
        f"command     {m.get('command', '?')}  (ptirl {m.get('ptirl_version', '?')}, "
        f"python {py}, numpy {deps.get('numpy', '?')}, jax {deps.get('jax', '?')})"
    )
    scenario = m.get("scenario")
    if isinstance(scenario, dict):
        digest = str(m.get("scenario_sha256", "?"))
        lines.append(f"scenario    {scenario.get('name', '?')}  sha256 {digest[:16]}…")
    if m.get("seed") is not None:
        lines.append(f"seed        {m['seed']}")
    wall = m.get("wall_time_s")
    lines.append(
        f"time        {m.get('started', '?')} -> {m.get('finished', '?')}"
        + (f"  ({wall:.3g} s)" if isinstance(wall, int | float) else "")
    )
    status = m.get("status", "?")
    reason = m.get("reason")
    lines.append(f"status      {status}" + (f": {reason}" if reason else ""))
    summary = _read_json(directory / "summary.json")
    if summary is not None:
        metrics = summary.get("metrics") or {}
        shown = [k for k in SHOWN_METRICS if k in metrics]
        if shown:
            lines.append("metrics")
            lines.extend(f"  {k:24s} {_fmt(metrics[k])}" for k in shown)
        for key, entry in (summary.get("assumptions") or {}).items():
            if isinstance(entry, dict):
                lines.append(f"assumption  {key}: {entry.get('status')} ({entry.get('message')})")
    design = _read_json(directory / "design.json")
    if design is not None:
        lines.append("design")
        for key in ("T_p", "T_W", "T_X", "lambda_x", "alpha_c", "alpha_binding"):
            if key in design:
                lines.append(f"  {key:24s} {_fmt(design[key])}")
    lines.append(
        f"files       {len(check.verified)} of {len(m['files'])} verified (SHA-256)"
        + (f"; not in the manifest: {', '.join(check.unlisted)}" if check.unlisted else "")
    )
    print("\n".join(lines))
    if not check.ok:
        raise ValueError(f"{directory} does not match its manifest: {check.problems()}")
    if args.figures:
        written = _redraw(directory, m, summary, args.figures_dir)
        print(f"figures     {', '.join(written)} in {written and Path(written[0]).parent}")
    return 0


def _redraw(
    directory: Path, manifest: dict[str, Any], summary: dict[str, Any] | None, dest: str | None
) -> list[str]:
    from pydantic import ValidationError

    from ptirl.cli._run import draw_run_figures
    from ptirl.experiments.scenario import Scenario
    from ptirl.results import read_trajectory
    from ptirl.simulate import Trajectory

    if not isinstance(manifest.get("scenario"), dict) or summary is None:
        raise ValueError(f"{directory} is not a run directory: there are no run figures to draw")
    try:
        scenario = Scenario.model_validate(manifest["scenario"])
    except ValidationError:
        raise ValueError(
            f"the scenario stored in {directory} does not validate with this ptirl version"
        ) from None
    arrays = read_trajectory(directory)
    try:
        traj = Trajectory(**arrays)
    except TypeError as exc:
        raise ValueError(f"the trajectory in {directory} has unexpected arrays: {exc}") from None
    if len(traj.t) < 2:
        raise ValueError(
            f"the trajectory in {directory} has {len(traj.t)} samples; nothing to draw"
        )
    out = Path(dest) if dest else directory / "redrawn"
    try:
        out.mkdir(parents=True, exist_ok=True)
        names = draw_run_figures(out, traj, scenario, summary)
    except OSError as exc:
        raise ValueError(f"cannot write figures to {out}: {exc.strerror or exc}") from None
    return [str(out / name) for name in names]
