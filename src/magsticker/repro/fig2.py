"""The paper's Figure 2 on the simulated force stand (``magsticker characterize``).

(B) fingertip Bz from 40 mm above the sticker to half its depth, T = 1, 2, 4 mm discs
(R 10 mm), 5 trials each, at 100 mm/min (the paper does not give this speed);
(C) for T = 2 mm the signal change against compression up to 1 mm at 25, 50, 75 and
100 mm/min, loading and unloading, 5 trials each; (D) the corresponding forces.

Bz is the chip's z reading minus the ambient field it reads with the sticker off the
plate (:meth:`ForceStand.baseline`), as the paper's reference sensor removes it.
Compression and signal change count from the crosshead's zero at the sticker's
surface (the operator's zero); the signal at contact is the approach curve's value there
(:func:`~magsticker.contact.force_calibration.contact_value`). Every figure printed or
written is computed here from runs made now.
"""

from __future__ import annotations

import numpy as np

from ..contact.force_calibration import contact_value
from ..sim.force_stand import PAPER_SPEEDS, START_GAP, ForceStand
from ..spec.scene import load_scene
from ..units import MM, MM_PER_MIN, UT

THICKNESSES = (1 * MM, 2 * MM, 4 * MM)
APPROACH_SPEED = 100 * MM_PER_MIN  #: Figure 2B runs, m/s
CD_START_GAP = 1 * MM  #: Figure 2C/D runs start just above the surface, m
BIN = 0.02 * MM  #: compression bins for loop areas and speed comparisons, m


def binned(x, y, edges) -> np.ndarray:
    """Mean of ``y`` in bins of ``x`` (NaN where empty)."""
    k = np.digitize(x, edges) - 1
    out = np.full(len(edges) - 1, np.nan)
    for i in range(len(out)):
        m = k == i
        if m.any():
            out[i] = y[m].mean()
    return out


def loop_area(compression, y, direction, depth: float) -> float:
    """Area between the loading and unloading curves of ``y`` against compression, in
    y's unit times m (loading above unloading counts positive); binned means."""
    edges = np.arange(0.0, depth + BIN / 2, BIN)
    c = 0.5 * (edges[1:] + edges[:-1])
    lo = binned(compression[direction > 0], y[direction > 0], edges)
    un = binned(compression[direction < 0], y[direction < 0], edges)
    ok = np.isfinite(lo) & np.isfinite(un)
    return float(np.trapezoid(lo[ok] - un[ok], c[ok])) if ok.sum() > 1 else float("nan")


def _approach(scene, trials, progress, state):
    out = {}
    for T in THICKNESSES:
        stand = ForceStand(scene, thickness=T)
        base = stand.baseline()
        runs = []
        for k in range(trials):
            r = stand.run(APPROACH_SPEED, start_gap=START_GAP, depth=T / 2, seed=k)
            down = r.direction > 0
            gap, bz = r.gap[down], r.bz[down] - base[2]
            s0 = contact_value(gap[gap >= 0], bz[gap >= 0], 0.0)
            keep = (gap < 2 * MM) | (np.arange(len(gap)) % 10 == 0)  # full detail near contact
            runs.append({"gap_mm": gap[keep] / MM, "bz_uT": bz[keep] / UT,
                         "at_40mm_uT": float(bz[:10].mean() / UT), "at_contact_uT": s0 / UT,
                         "at_full_uT": float(bz[-5:].mean() / UT)})
            state[0] += 1
            if progress:
                progress(state[0], state[1])
        out[f"{T / MM:g}"] = {
            "thickness_mm": T / MM, "depth_mm": T / 2 / MM, "trials": runs,
            **{k: float(np.mean([r[k] for r in runs])) for k in ("at_40mm_uT", "at_contact_uT", "at_full_uT")},
            "contact_change_uT": float(np.mean([r["at_full_uT"] - r["at_contact_uT"] for r in runs]))}
    return out


def _compression(scene, trials, progress, state):
    stand = ForceStand(scene, thickness=2 * MM)
    depth = 1 * MM
    out = {}
    for v in PAPER_SPEEDS:
        runs = []
        for k in range(trials):
            r = stand.run(v, start_gap=CD_START_GAP, depth=depth, seed=100 + k)
            ap = (r.direction > 0) & (r.gap >= 0)
            s0 = contact_value(r.gap[ap], r.bz[ap], 0.0)
            on = r.gap <= 0
            comp, sig = -r.gap[on], r.bz[on] - s0
            f, d = r.force[on], r.direction[on]
            at1 = comp > depth - 0.02 * MM
            runs.append({"compression_mm": comp / MM, "signal_uT": sig / UT, "force_N": f, "direction": d,
                         "force_at_1mm_N": float(f[at1].max()),
                         "signal_at_1mm_uT": float(sig[at1].mean() / UT),
                         "force_loop_mJ": loop_area(comp, f, d, depth) * 1e3,
                         "signal_loop_uT_mm": loop_area(comp, sig, d, depth) / UT / MM})
            state[0] += 1
            if progress:
                progress(state[0], state[1])
        out[f"{v / MM_PER_MIN:g}"] = {
            "speed_mm_min": v / MM_PER_MIN, "trials": runs,
            **{k: float(np.mean([r[k] for r in runs]))
               for k in ("force_at_1mm_N", "signal_at_1mm_uT", "force_loop_mJ", "signal_loop_uT_mm")}}
    return out


def run(scene="paper-disc", trials: int = 5, progress=None) -> dict:
    """Figure 2 B, C, D on the simulated stand; the data as a JSON-able dict."""
    sc = load_scene(scene) if isinstance(scene, str) else scene
    state = [0, trials * (len(THICKNESSES) + len(PAPER_SPEEDS))]
    return {"scene": sc.name, "sticker": sc.sticker().name, "trials": trials,
            "sensor": ForceStand(sc).settings.describe(),
            "approach_speed_mm_min": APPROACH_SPEED / MM_PER_MIN,
            "approach": _approach(sc, trials, progress, state),
            "compression": _compression(sc, trials, progress, state)}


def summary(data: dict) -> str:
    """The short summary the command prints."""
    lines = [f"Figure 2 on the simulated force stand: scene {data['scene']}, sticker "
             f"{data['sticker']}, {data['trials']} trials, {data['sensor']}",
             "(B) Bz (ambient removed), mean over trials:",
             "  T mm   at 40 mm uT   at contact uT   at half depth uT   contact change uT"]
    for a in data["approach"].values():
        lines.append(f"  {a['thickness_mm']:4g}   {a['at_40mm_uT']:11.1f}   {a['at_contact_uT']:13.1f}   "
                     f"{a['at_full_uT']:16.1f}   {a['contact_change_uT']:+17.1f}")
    lines += ["(C, D) T = 2 mm, compression to 1 mm:",
              "  speed mm/min   force at 1 mm N   signal at 1 mm uT   force loop mJ   signal loop uT mm"]
    for c in data["compression"].values():
        lines.append(f"  {c['speed_mm_min']:12g}   {c['force_at_1mm_N']:15.2f}   {c['signal_at_1mm_uT']:17.2f}   "
                     f"{c['force_loop_mJ']:13.3f}   {c['signal_loop_uT_mm']:17.3f}")
    return "\n".join(lines)


def _panel_b(ax, data: dict) -> None:
    """Approach curves; an inset zooms into the contact (change since contact, uT)."""
    n = data["trials"]
    for j, a in enumerate(data["approach"].values()):
        for i, r in enumerate(a["trials"]):
            ax.plot(r["gap_mm"], r["bz_uT"], color=f"C{j}", lw=0.8,
                    label=f"T = {a['thickness_mm']:g} mm" if i == 0 else None)
    ax.set(xlabel="pad above sticker surface, mm (negative: compression)", ylabel="Bz, uT",
           title=f"B: approach and contact ({n} trial{'s' if n != 1 else ''} each)")
    ax.invert_xaxis()
    ax.legend(loc="upper left", fontsize=8)
    ins = ax.inset_axes([0.36, 0.42, 0.36, 0.4])
    for j, a in enumerate(data["approach"].values()):
        for r in a["trials"]:
            g = np.asarray(r["gap_mm"])
            m = g < 0.5
            ins.plot(g[m], np.asarray(r["bz_uT"])[m] - r["at_contact_uT"], color=f"C{j}", lw=0.6)
    ins.invert_xaxis()
    ins.axvline(0.0, color="0.6", lw=0.5, ls=":")
    ins.set_xlabel("above surface, mm", fontsize=7)
    ins.set_ylabel("change since contact, uT", fontsize=7)
    ins.tick_params(labelsize=7)
    ins.set_title("contact", fontsize=8)


def _speed_means(c: dict, sign: int, key: str, edges) -> np.ndarray:
    """Trial mean of ``key`` in compression bins for one direction (1 loading, -1 unloading)."""
    rows = []
    for r in c["trials"]:
        m = np.asarray(r["direction"]) == sign
        rows.append(binned(np.asarray(r["compression_mm"])[m], np.asarray(r[key])[m], edges))
    return np.nanmean(rows, axis=0)


def _panels_cd(ax_c, ax_d, data: dict) -> None:
    """Signal and force against compression per speed; the force curves coincide, so they
    are drawn widest first and an inset shows each speed's force minus the slowest's."""
    edges = np.arange(0.0, 1.0 * MM + BIN / 2, BIN) / MM
    mid = 0.5 * (edges[1:] + edges[:-1])
    speeds = list(data["compression"].values())
    widths = np.linspace(3.5, 1.0, len(speeds))
    ins = ax_d.inset_axes([0.22, 0.55, 0.4, 0.36])
    slowest = {sign: _speed_means(speeds[0], sign, "force_N", edges) for sign in (1, -1)}
    for j, c in enumerate(speeds):
        for sign, ls in ((1, "-"), (-1, "--")):
            lab = f"{c['speed_mm_min']:g} mm/min" if sign == 1 else None
            ax_c.plot(mid, _speed_means(c, sign, "signal_uT", edges), ls, color=f"C{j}", lw=1, label=lab)
            force = _speed_means(c, sign, "force_N", edges)
            ax_d.plot(mid, force, ls, color=f"C{j}", lw=widths[j], label=lab)
            ins.plot(mid, force - slowest[sign], ls, color=f"C{j}", lw=0.8)
    ax_c.set(xlabel="compression, mm", ylabel="signal change, uT",
             title="C: T = 2 mm signal, trial mean in 0.02 mm bins\n(solid loading, dashed unloading)")
    ax_d.set(xlabel="compression, mm", ylabel="force, N",
             title="D: T = 2 mm force\n(inset: difference from the slowest speed)")
    ins.set_xlabel("compression, mm", fontsize=7)
    ins.set_ylabel(f"minus {speeds[0]['speed_mm_min']:g}\nmm/min, N", fontsize=7)
    ins.tick_params(labelsize=7)
    ax_c.legend(fontsize=8)
    ax_d.legend(fontsize=8, loc="lower right")


def figure(data: dict):
    """Figure 2 B, C, D as a matplotlib Figure with three panels (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    _panel_b(ax[0], data)
    _panels_cd(ax[1], ax[2], data)
    fig.tight_layout()
    return fig


def plot(data: dict, path) -> None:
    """Figure 2 B, C, D as one PNG."""
    import matplotlib.pyplot as plt

    fig = figure(data)
    fig.savefig(path, dpi=120)
    plt.close(fig)
