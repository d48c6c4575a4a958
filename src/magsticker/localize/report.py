"""Localization results on screen (a rich table), in human units."""

from __future__ import annotations


def _fmt(stat) -> str:
    if stat is None or stat.get("mean") is None:
        return "-"
    return f"{stat['mean']:.2f} ± {stat['sd']:.2f}"


def print_summary(result: dict) -> None:
    """One row per figure, so the table reads at any terminal width."""
    from rich.console import Console
    from rich.table import Table

    e = result["error_mm"]
    t = Table(title=f"{result['method']} on {result['scene']}: {result['trials']} trials, "
                    f"{result['start']} start, seed {result['seed']}")
    t.add_column("figure")
    t.add_column("value", justify="right")
    for c in [a for a in ("u", "v", "n") if a in result["axes"]] + ["overall"]:
        t.add_row(f"error {c} (mm, mean ± sd)", _fmt(e.get(c)))
    p95 = e["overall"].get("p95")
    t.add_row("error overall, 95th percentile (mm)", "-" if p95 is None else f"{p95:.2f}")
    if "tilt_error_deg" in result:
        t.add_row("tilt error (deg, mean ± sd)", _fmt(result["tilt_error_deg"]))
    t.add_row("success (ok and under 2 mm)", f"{100 * result['success_rate']:.1f} %")
    t.add_row("arm motion per trial (s)", f"{result['motion']['time_s']:.1f}")
    t.add_row("fit time (ms, median)", f"{result['compute_ms']['median']:.1f}")
    con = Console()
    con.print(t)
    sc = result["status_counts"]
    con.print(f"status: {sc['ok']} ok, {sc['not_found']} not_found, {sc['failed']} failed")
    reasons = {d["reason"] for d in result["trials_detail"] if d["status"] != "ok"}
    for r in sorted(reasons)[:5]:
        con.print(f"  - {r}")
