"""Research helper (not shipped): the seed tables of docs/results.md from ``ptirl reproduce``
outputs.

    for s in 0 1 2 3 4 5 6 7 8 9; do ptirl reproduce --seed $s --out runs/seed_$s; done
    python research/seed_tables.py runs/seed_*

    python research/seed_tables.py --protocol model-based runs/seed_*   # reproduce --model-based

prints two Markdown tables: the claims that pass per protocol and seed, and ‖x(2.2)‖ of the
claim's runs (nominal x0, T_p = 2.2 s) with claim 7's ratios and the pointwise promise
(‖x(t)‖ ≤ r_x for every t ≥ T_p: the run's entry into r_x for good is at or before 2.2 s)
under ``--protocol`` (default ``deadline-search``). A run that stopped is shown with its stop
(e.g. "left Ω at 0.16 s"). Then one line per protocol counts the seeds at which each claim
passes, and one line counts the seeds at which ``--protocol`` meets claims 3 and 7 and the
pointwise promise together (issue 21's line).
"""

import argparse
import json
import re
from pathlib import Path


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+", type=Path, help="output folders of ptirl reproduce")
    ap.add_argument(
        "--protocol",
        default="deadline-search",
        help="the protocol of claim 7's ratios and the pointwise column",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)

    reports = sorted(
        (json.loads((d / "report.json").read_text()) for d in args.dirs),
        key=lambda r: r["settings"]["seed"],
    )
    protocols = list(reports[0]["claims_by_protocol"])
    if args.protocol not in protocols:
        raise SystemExit(
            f"--protocol {args.protocol!r} is not in the reports ({', '.join(protocols)})"
        )

    def nominal(r, protocol, method):
        for row in r["runs"]:
            if (row["protocol"], row["method"], row["deadline"], row["ic"]) == (
                protocol,
                method,
                2.2,
                "nominal",
            ):
                return row
        return None

    def shown(row):
        if row is None:
            return "—"
        if row["status"] != "ok":
            m = re.search(r"at t = ([0-9.]+)", row["reason"] or "")
            return f"left Ω at {float(m.group(1)):.2f} s" if m else row["status"]
        return f"{row['state_norm_at_deadline']:.3g}"

    print("| seed | " + " | ".join(f"`{p}`" for p in protocols) + " |")
    print("|---|" + "---|" * len(protocols))
    for r in reports:
        cells = []
        for p in protocols:
            claims = r["claims_by_protocol"][p]
            ids = ", ".join(str(c["id"]) for c in claims if c["pass"])
            cells.append(f"{ids} (of {len(claims)})")
        print(f"| {r['settings']['seed']} | " + " | ".join(cells) + " |")
    print()
    chosen = args.protocol
    print(
        "| seed | "
        + " | ".join(f"PT-IRL `{p}`" for p in protocols)
        + f" | fixed-time IRL / ADP-IRL (`{chosen}`) | claim 7's ratios"
        + f" | `{chosen}`: entry into r_x for good (≤ 2.2 s: pointwise) |"
    )
    print("|---|" + "---|" * (len(protocols) + 3))
    for r in reports:
        cells = [shown(nominal(r, p, "pt-irl")) for p in protocols]
        base = [nominal(r, chosen, m) for m in ("fixed-time-irl", "adp-irl")]
        pt = nominal(r, chosen, "pt-irl")
        ratios = "—"
        if pt is not None and pt["status"] == "ok" and all(b and b["status"] == "ok" for b in base):
            rs = [b["state_norm_at_deadline"] / pt["state_norm_at_deadline"] for b in base]
            ratios = ", ".join(f"{x:.2f}" for x in rs)
            if min(rs) >= 5.0:
                ratios = f"**{ratios}**"
        entry = "—" if pt is None or pt.get("entry_time") is None else f"{pt['entry_time']:.3f} s"
        print(
            f"| {r['settings']['seed']} | "
            + " | ".join(cells)
            + f" | {' / '.join(shown(b) for b in base)} | {ratios} | {entry} |"
        )
    print()
    for p in protocols:
        counts = {}
        for r in reports:
            for c in r["claims_by_protocol"][p]:
                counts.setdefault(c["id"], 0)
                counts[c["id"]] += bool(c["pass"])
        together = sum(
            all(c["pass"] for c in r["claims_by_protocol"][p] if c["id"] in (3, 4, 5, 7))
            for r in reports
        )
        print(
            f"{p}: "
            + ", ".join(f"claim {k} at {v}" for k, v in sorted(counts.items()))
            + f" of {len(reports)} seeds; claims 3, 4, 5 and 7 together at {together}"
        )
    met = 0
    for r in reports:
        passed = {c["id"]: bool(c["pass"]) for c in r["claims_by_protocol"][chosen]}
        pt = nominal(r, chosen, "pt-irl")
        inside = pt is not None and pt.get("entry_time") is not None and pt["entry_time"] <= 2.2
        met += passed.get(3, False) and passed.get(7, False) and inside
    print(
        f"{chosen}: claims 3 and 7 and the pointwise promise together at {met} of "
        f"{len(reports)} seeds"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
