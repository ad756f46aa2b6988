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


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _run_lines(summary: dict[str, Any], metrics: dict[str, Any], *, complete: bool) -> list[str]:
    """A run's key numbers: its deadline verdict, then the metrics, with null (and why) for
    what the run never reached."""
    deadline = _number(metrics.get("deadline"))
    until = _number(metrics.get("simulated_until"))
    if until is None:
        until = _number((summary.get("trajectory") or {}).get("simulated_until"))
    reached = deadline is not None and until is not None and deadline <= until + 1e-9
    lines = []
    verdict = metrics.get("deadline_verdict")
    if isinstance(verdict, dict) and "verdict" in verdict:
        from ptirl.experiments.metrics import describe_verdict

        try:
            lines.append(f"verdict     {describe_verdict(verdict)}")
        except (KeyError, TypeError, ValueError):
            lines.append(f"verdict     deadline {verdict.get('verdict')}")
    elif deadline is not None and not reached:
        lines.append(f"verdict     deadline T_p = {deadline:g} s: not reached")
    why = {
        "state_norm_at_deadline": "T_p not reached",
        "entry_time": "never entered r_x" if complete else "not known: the run stopped",
    }
    shown = [k for k in SHOWN_METRICS if k in metrics]
    if shown:
        lines.append("metrics")
    for k in shown:
        value = metrics[k]
        if k == "state_norm_at_deadline" and not reached:
            value = None  # a run stopped before T_p (older files held ‖x‖ at the stop)
        if k == "entry_time" and not complete:
            value = None
        text = _fmt(value) if value is not None else f"null ({why.get(k, 'not reached')})"
        lines.append(f"  {k:24s} {text}")
    return lines


def _sweep_lines(summary: dict[str, Any]) -> list[str]:
    """A sweep's key numbers: runs done, and compliance per method and deadline (over all
    radii), then the minimum deadlines found."""
    lines = [
        f"sweep       {summary.get('runs_done', '?')} of {summary.get('runs_planned', '?')} "
        "runs done" + (" (interrupted)" if summary.get("interrupted") else "")
    ]
    rows = [r for r in summary["statistics"] if isinstance(r, dict) and r.get("radius") is None]
    if rows:
        lines.append(
            f"  {'method':14s} {'u_bar x':>7s} {'T_p':>7s} {'runs':>5s} {'failed':>6s} "
            f"{'meets T_p':>9s} {'in at T_p':>9s} {'entry/T_p median':>16s}"
        )
    for r in rows:
        median = (r.get("entry_over_deadline") or {}).get("median")
        lines.append(
            f"  {r.get('method')!s:14s} {_fmt(r.get('u_bar_scale')):>7s} "
            f"{_fmt(r.get('deadline')):>7s} {_fmt(r.get('n_runs')):>5s} "
            f"{_fmt(r.get('n_failed')):>6s} {_fmt(r.get('fraction_meets_deadline')):>9s} "
            f"{_fmt(r.get('fraction_inside_at_deadline')):>9s} "
            f"{_fmt(median) if median is not None else 'null':>16s}"
        )
    for r in summary.get("min_deadline") or []:
        if isinstance(r, dict):
            found = r.get("deadline_min")
            lines.append(
                f"  minimum deadline ({r.get('method')}, radius {_fmt(r.get('radius'))}): "
                f"{_fmt(found) if found is not None else 'none found'} ({r.get('verdict')})"
            )
    return lines


def _warmstart_lines(record: dict[str, Any]) -> list[str]:
    """A warm start's key numbers: whether its App. B certificate holds and which checks
    failed."""
    summary = record.get("summary") or {}
    if not isinstance(summary, dict):
        return []
    holds = summary.get("certificate_holds")
    state = "holds" if holds is True else "does NOT hold" if holds is False else "unknown"
    lines = [f"certificate App. B {state} on ‖x‖ <= {_fmt(record.get('omega_radius'))}"]
    lines.extend(f"  failed: {f}" for f in summary.get("certificate_failures") or [])
    for key in ("heldout_state_relative_error", "weight_fit_relative_residual"):
        if key in summary:
            lines.append(f"  {key:32s} {_fmt(summary[key])}")
    return lines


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
        if isinstance(metrics, dict) and metrics:
            lines.extend(_run_lines(summary, metrics, complete=status == "complete"))
        for key, entry in (summary.get("assumptions") or {}).items():
            if isinstance(entry, dict):
                lines.append(f"assumption  {key}: {entry.get('status')} ({entry.get('message')})")
        if isinstance(summary.get("statistics"), list):
            lines.extend(_sweep_lines(summary))
    warmstart = _read_json(directory / "warmstart.json")
    if warmstart is not None:
        lines.extend(_warmstart_lines(warmstart))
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
