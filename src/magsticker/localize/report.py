"""Localization results on screen (a rich table), in human units."""

from __future__ import annotations


def _fmt(stat) -> str:
    if stat is None or stat.get("mean") is None:
        return "-"
    return f"{stat['mean']:.2f} +- {stat['sd']:.2f}"


def print_summary(result: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    e = result["error_mm"]
    t = Table(title=f"{result['method']} on {result['scene']}: {result['trials']} trials, "
                    f"{result['start']} start, seed {result['seed']}")
    cols = [a for a in ("u", "v", "n") if a in result["axes"]] + ["overall"]
    for c in cols:
        t.add_column(f"{c} error (mm)", justify="right")
    if "tilt_deg" in e:
        t.add_column("tilt (deg)", justify="right")
    t.add_column("p95 (mm)", justify="right")
    t.add_column("success", justify="right")
    t.add_column("motion (s)", justify="right")
    t.add_column("fit (ms, median)", justify="right")
    row = [_fmt(e.get(c)) for c in cols]
    if "tilt_deg" in e:
        row.append(_fmt(e["tilt_deg"]))
    p95 = e["overall"].get("p95")
    row += ["-" if p95 is None else f"{p95:.2f}", f"{100 * result['success_rate']:.1f} %",
            f"{result['motion']['time_s']:.1f}", f"{result['compute_ms']['median']:.1f}"]
    t.add_row(*row)
    con = Console()
    con.print(t)
    sc = result["status_counts"]
    con.print(f"status: {sc['ok']} ok, {sc['not_found']} not_found, {sc['failed']} failed")
    reasons = {d["reason"] for d in result["trials_detail"] if d["status"] != "ok"}
    for r in sorted(reasons)[:5]:
        con.print(f"  - {r}")
