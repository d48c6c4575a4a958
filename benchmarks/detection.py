"""Detection benchmark: how close to the true first contact each detector declares it.

``python -m benchmarks.detection [--trials N] [--rigs R --rig-seed S] [--jobs J | --ray ADDRESS]
--out DIR [--png FILE] ...`` (see ``--help``)

Per rig (a grasp world's truth seed: sticker, chip, ambient; seeds S to S + R - 1, report
on S >= 1000), object, sensor setting and closing speed, N noisy approaches simulated with
numpy (:class:`ApproachSim`) from that truth, in batches on the shared executor, scored with three rules on the
same approaches: ours (the kink test on a continuous closing), the authors' code (Bz 13 uT
above its running minimum) and the paper's 2 mm steps. Error = gripper width when contact
is declared minus the true contact width, mm (> 0: declared before contact, a false
detection). The truth is read only here, to score. What the simulation keeps from the
world, and measured figures: docs/notes/design-contact.md. Writes DIR/detection.json (the
summary, with every rule's figures on the median, 90th-percentile and worst rig, and every
row) and DIR/detection.rows.jsonl (one row per approach, as units land).
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path

import numpy as np

from magsticker.contact.detectors import KinkDetector, StepGradientDetector
from magsticker.contact.kink import LONG_PLAN, KinkPlan, first_kink, hinge_statistics
from magsticker.contact.rules import Channel
from magsticker.errors import ConfigError
from magsticker.executor import run_units
from magsticker.sim.grasp_world import OBJECTS, PLACEMENT_HALF_WIDTH, GraspWorld, ObjectLoad, truth_mechanics
from magsticker.units import MM, UT

from .runs import (
    RowLog,
    add_run_args,
    bad_args,
    by_rig,
    cost_line,
    fmt_rigs,
    occupied,
    over_rigs,
    refuse,
    run_info,
    write_result,
)
from .runs import jobs as asked_jobs
from .runs import rigs as asked_rigs

TARGET = 0.3 * MM  #: declared within this of the true first contact
CONTACT_SPREAD = 1.0 * MM  #: true contact width within expected +- this
STRENGTH_SPREAD = 0.1  #: sticker field scaled by a factor uniform in 1 +- this
START_MARGIN = 3.0 * MM  #: continuous closing starts this far above the expected contact
OVERTRAVEL = 1.0 * MM  #: and ends this far past the true contact
STEP_START = 12.0 * MM  #: the step rule starts this far above the expected contact
FALSE_ALARM = 1e-4  #: per-approach false-alarm probability our threshold is set for
#: the closing starts at least this much of approach before the earliest possible first
#: contact beyond the detector's window, so the window is full of approach there
WINDOW_CLEARANCE = 0.5 * MM
DEFAULT_PLAN = KinkPlan()  #: ours' window, lags and polynomial unless told
PLANS = {"default": DEFAULT_PLAN, "long": LONG_PLAN}  #: ours' window, lags and polynomial by name
#: (label, DIG_FILT, OSR, rate Hz): the paper's setting; the same filter at the chip's full rate
SETTINGS = {"paper": ("DF4 OSR0 100 Hz (paper)", 4, 0, 100.0),
            "fast": ("DF4 OSR0 240 Hz", 4, 0, 240.0)}


class ApproachSim:
    """Vectorized noisy approaches on one object, built from one grasp world (its truth).

    Args:
        name: object name.
        seed: truth seed (sticker, fingertip, ambient).
        digital_filter, oversampling, rate_hz: the chip's settings.
    """

    def __init__(self, name: str, seed: int = 1, digital_filter: int = 4, oversampling: int = 0,
                 rate_hz: float = 100.0):
        w = GraspWorld(name, seed=seed, digital_filter=digital_filter, oversampling=oversampling,
                       rate_hz=rate_hz)
        self.name, self.object = name, w.object
        self.width = w.object.width
        rot = w.arm.pose().rotation
        cp = w.sensor_truth.chip_in_pad
        rc = rot @ cp.rotation
        table = w.field_table
        if table is None:
            raise ConfigError(f"the detection bench needs a sticker on the {name}")
        self.q, self.b = table.q, table.b @ rc  # sticker field, chip frame, vs pad position
        chip = w.center + w.normal * self.width / 2 + rot @ cp.position
        self.ambient = (w.ambient.field_base(chip[None], np.zeros(1)) @ rc)[0] + w.ambient.hand_field
        self.gain = w.sensor_truth.gain_matrix
        self.settings = w.scene.sensor.settings
        si = w.scene.sensor.imperfection
        self.latency, self.jitter = si.latency, si.latency_jitter
        self.stop_latency = w.gripper.stop_latency
        self.max_force = w.gripper.max_force
        self.f_slide = w.load.f_slide
        self.noise_z = float(np.hypot(self.settings.noise_sd[2], self.settings.lsb[2] / np.sqrt(12.0)))
        self._mech = lambda: truth_mechanics(w.sticker_truth)
        self._tables = {}

    def compression_table(self, speed: float):
        """(squeeze m, sticker compression m, force N) on a first loading at ``speed`` m/s of width."""
        if speed not in self._tables:
            load = ObjectLoad(self.object, self._mech())
            sq = np.linspace(0.0, 5 * MM, 1001)
            dt = (sq[1] - sq[0]) / speed
            delta, force = [0.0], [0.0]
            for k, x in enumerate(sq[1:], 1):
                load.settle(self.width - x, k * dt, dt)
                delta.append(load.delta)
                force.append(load.force)
            self._tables[speed] = (sq, np.array(delta), np.array(force))
        return self._tables[speed]

    def blocked_squeeze(self, speed: float) -> float:
        """Squeeze, m, at which the hand's move force cap blocks the fingers."""
        sq, _, f = self.compression_table(speed)
        over = np.flatnonzero(f > self.max_force)
        return float(sq[over[0]]) if len(over) else np.inf

    @staticmethod
    def first_contact(pinch_width: float, offset: float, lead_start: float | None = None) -> float:
        """Opening, m, at the true first contact: either finger's on a symmetric closing (the
        nearer side's gap, twice, on top of the object's width); the sensing finger's when
        it leads from ``lead_start`` (its own gap is half the opening past the object, less
        the offset toward it)."""
        if lead_start is None:
            return pinch_width + 2 * abs(offset)
        return lead_start - ((lead_start - pinch_width) / 2 - offset)

    def pad_position(self, width, pinch_width, offset, speed, lead_start: float | None = None):
        """Pad position above the sticker face (> 0) or -compression (N,) m at ``width``
        (N,) m on a first closing: the world's ObjectLoad on a monotone closing, from its
        tables (the object ``offset`` m off centre, pushed by the first finger). With
        ``lead_start`` (m), the closing is led by the sensing finger from that opening on
        (the bare finger stands still: minimum_contact_grasp's ``lead``)."""
        sq, dl, f = self.compression_table(speed)
        width = np.asarray(width, float)
        c_slide = float(np.interp(self.f_slide, f, sq)) if self.f_slide < f[-1] else sq[-1]
        if lead_start is not None:  # the sensing finger closes its gap, pushes across the bare one, pinch
            gap_b = (lead_start - pinch_width) / 2 + offset
            x = self.first_contact(pinch_width, offset, lead_start) - width  # closing past the touch
            c = np.maximum(np.minimum(x, c_slide), x - gap_b)
            return np.where(x <= 0, -x, -np.interp(c, sq, dl))
        if offset > 0:  # the sensing finger first: compress to the sliding force, push, pinch
            x = self.first_contact(pinch_width, offset) - width
            c = np.maximum(np.minimum(x / 2, c_slide), x - 2 * offset)
            return np.where(x <= 0, -x / 2, -np.interp(c, sq, dl))
        a = -offset  # the bare finger first (or both at once): it pushes, the gap closes at full rate
        return np.where(width >= pinch_width + 2 * a, (width - pinch_width) / 2 + a,
                        np.where(width >= pinch_width, width - pinch_width,
                                 -np.interp(pinch_width - width, sq, dl)))

    def field(self, width, pinch_width, strength, speed, offset: float = 0.0, lead_start: float | None = None):
        """True chip-frame field (N, 3) T at finger opening ``width`` (N,) m; ``pinch_width``
        is the object's width with its sticker."""
        q = self.pad_position(width, pinch_width, offset, speed, lead_start)
        b = np.stack([np.interp(q, self.q, self.b[:, k]) for k in range(3)], axis=1)
        return strength * b + self.ambient

    def sense(self, true, rng):
        """What the chip reports: gain and cross-axis, noise, quantization (T)."""
        s = self.settings
        x = true @ self.gain.T + rng.normal(0.0, 1.0, true.shape) * s.noise_sd
        return np.round(x / s.lsb) * s.lsb

    def draw(self, rng, offset_spread: float = 0.0):
        """(pinch width m, offset m, strength factor) of one approach; the true first
        contact is at ``pinch width + 2 |offset|``."""
        wc = self.width + rng.uniform(-CONTACT_SPREAD, CONTACT_SPREAD)
        g = 1.0 + rng.uniform(-STRENGTH_SPREAD, STRENGTH_SPREAD)
        e = rng.uniform(-offset_spread, offset_spread) if offset_spread > 0 else 0.0
        return wc, e, g

    def continuous(self, rng, pinch_width, strength, speed, offset: float = 0.0, margin: float = START_MARGIN,
                   lead: bool = False):
        """One continuous closing from expected + ``margin`` to OVERTRAVEL past the pinch
        (``lead``: led by the sensing finger from there on).

        Returns (readback widths m, Bz T, arrival times s, width-at-time function)."""
        rate = self.settings.rate_hz
        contact_width = pinch_width
        start, end = self.width + margin, contact_width - OVERTRAVEL
        t_end = (start - end) / speed

        def width_at(t):
            return np.clip(start - speed * np.maximum(t, 0.0), end, start)

        t_meas = rng.uniform(0, 1 / rate) - 0.05 + np.arange(int((t_end + 0.05) * rate)) / rate
        arrive = t_meas + self.settings.conversion_time + self.latency + \
            np.abs(rng.normal(0.0, self.jitter, len(t_meas)))
        arrive = np.maximum.accumulate(arrive)
        bz = self.sense(self.field(width_at(t_meas), contact_width, strength, speed, offset,
                                   start if lead else None), rng)[:, 2]
        keep = arrive <= t_end
        return width_at(arrive[keep]), bz[keep], arrive[keep], width_at

    def stepped(self, rng, contact_width, strength, step=2 * MM, per_step=20, offset: float = 0.0):
        """The paper's protocol: 2 mm steps from STEP_START above expected, ``per_step``
        samples at each step once the fingers stand still; a step the hand's force cap
        blocks ends where the fingers stopped. Returns (widths m, Bz T)."""
        start = self.width + STEP_START
        steps = np.arange(start, self.width - 5 * MM - 1e-9, -step)  # to min_width, as minimum_contact_grasp
        steps = np.maximum(steps, contact_width - self.blocked_squeeze(1 * MM))
        w = np.repeat(steps, per_step)
        bz = self.sense(self.field(w, contact_width, strength, 1 * MM, offset), rng)[:, 2]
        return w, bz


def record(world: GraspWorld, start: float, end: float, speed: float, stepped: bool,
           step: float = 2 * MM, per_step: int = 20):
    """(widths m, Bz T, times s) of one closing in a full grasp world, sample by sample
    through the gripper and magnetometer interfaces only (the slow path, for tests)."""
    g, mag, ch = world.gripper, world.magnetometer, Channel.bz()
    g.move(start, 0.02)
    mag.clear()
    w, s, t = [], [], []
    if stepped:
        for target in np.arange(start, end - 1e-9, -step):
            g.move(float(target))
            mag.clear()
            for _ in range(per_step):
                x = mag.read()
                w.append(g.width()), s.append(ch(x.field)), t.append(x.t)
    else:
        g.move_async(end, speed)
        while g.width() > end + 1e-7 and g.moving:
            x = mag.read()
            w.append(g.width()), s.append(ch(x.field)), t.append(x.t)
    return np.array(w), np.array(s), np.array(t)


def start_margin(plan: KinkPlan, offset_spread: float, lead: bool = False) -> float:
    """How far above the expected contact the continuous closing starts, m: START_MARGIN,
    or more if the plan's window needs it, plus the longest push (2 x ``offset_spread``).
    Led by the sensing finger (``plan`` then the leading plan), the closing from the start
    is that finger's own gap, half the opening past the object less its offset: twice the
    window and clearance, and the offset, on top of the contact spread."""
    if lead:
        return CONTACT_SPREAD + 2 * (plan.window + WINDOW_CLEARANCE + offset_spread)
    return max(START_MARGIN, plan.window + CONTACT_SPREAD + WINDOW_CLEARANCE) + 2 * offset_spread


def kink_detector(sim: ApproachSim, speed: float, plan: KinkPlan, offset_spread: float = 0.0, stride: int = 1,
                  lead: bool = False) -> tuple[KinkDetector, float]:
    """Ours' detector for one object at one speed, with its threshold counting the looks of
    one closing, and that closing's start margin, m."""
    rate = sim.settings.rate_hz
    window, lags = plan.samples(speed, rate)
    margin = start_margin(plan, offset_spread, lead)
    n_looks = int((margin + CONTACT_SPREAD + OVERTRAVEL) / speed * rate) // stride
    det = KinkDetector(sim.noise_z, window=window, lags=lags, false_alarm=FALSE_ALARM, looks=n_looks,
                       stride=stride, degree=plan.degree)
    return det, margin


def approach_errors(sim: ApproachSim, trials: range, speed: float, plan: KinkPlan = DEFAULT_PLAN, seed: int = 1,
                    stepped: bool = True, offset_spread: float = 0.0, stride: int = 1,
                    lead: bool = False) -> dict[str, list[tuple[float, float]]]:
    """Per rule, (declared error m, stop error m) of each approach ``k`` in ``trials`` (NaN:
    not declared); approach k's randomness comes from ``seed``, the object, the setting's
    rate, the speed, the offset spread and k alone. See `run_object`."""
    rate = sim.settings.rate_hz
    det, margin = kink_detector(sim, speed, plan, offset_spread, stride, lead)
    window, lags = det.window, det.lags
    rows: dict[str, list[tuple[float, float]]] = {"ours": [], "threshold": [], "step": []}
    for k in trials:
        key = [seed, list(OBJECTS).index(sim.name), int(rate), int(speed * 1e7)]
        if offset_spread > 0:
            key.append(int(round(offset_spread * 1e6)))
        rng = np.random.default_rng(key + [k])
        wp, e, g = sim.draw(rng, offset_spread)
        w, bz, t, width_at = sim.continuous(rng, wp, g, speed, e, margin, lead)
        wc = sim.first_contact(wp, e, sim.width + margin if lead else None)
        z = hinge_statistics(w[0] - w, bz, window, lags, sim.noise_z, degree=plan.degree)
        i = first_kink(z, det.threshold, stride)  # KinkDetector.run's rule, on the Bz channel
        if i is not None:
            rows["ours"].append((w[i] - wc, width_at(t[i] + sim.stop_latency) - wc))
        else:
            rows["ours"].append((np.nan, np.nan))
        rise = bz - np.minimum.accumulate(bz)
        hit = np.flatnonzero(rise >= 13 * UT)
        rows["threshold"].append((w[hit[0]] - wc,) * 2 if len(hit) else (np.nan, np.nan))
        if stepped:
            ws, bs = sim.stepped(rng, wp, g, offset=e)
            sd = StepGradientDetector(sim.noise_z)
            sd.reset()
            ev = None
            for i in range(len(ws)):
                ev = sd.update(ws[i], bs[i], i / rate)
                if ev is None and (i + 1) % 20 == 0:
                    ev = sd.end_step()
                if ev is not None:
                    break
            wc_step = sim.first_contact(wp, e)  # its steps close symmetrically
            rows["step"].append((ev.width - wc_step,) * 2 if ev is not None else (np.nan, np.nan))
    return rows


BOUND_OFFSET = 1.0 * MM  #: the touch bound's object, toward the sensing finger (it touches first)


def touch_bound(sim: ApproachSim, speed: float, plan: KinkPlan, offset: float = BOUND_OFFSET,
                after: float = TARGET) -> dict:
    """How detectable the sensing finger's touch is, noise-free, nominal sticker strength:
    Bz's slope against closing 0.1 mm before and after it (uT/mm), ``plan``'s largest |z|
    ``after`` m past it, and the z of the same slope change with the approach known exactly,
    on Bz alone and on the three axes weighted by their noise (an upper bound for any test
    on those ``after`` m; each axis' slope change from the same 0.1 mm stretches)."""
    rate = sim.settings.rate_hz
    det, _ = kink_detector(sim, speed, plan, PLACEMENT_HALF_WIDTH)
    wp = sim.width
    wc = sim.first_contact(wp, offset)
    n = int((plan.window + 2 * after) / speed * rate)
    w = wc + plan.window + after / 2 - np.arange(n) * speed / rate
    b = sim.field(w, wp, 1.0, speed, offset) @ sim.gain.T
    x = wc - w  # closing past the touch
    z = np.abs(hinge_statistics(w[0] - w, b[:, 2], det.window, det.lags, sim.noise_z, degree=plan.degree))
    z_plan = float(np.nanmax(z[np.argmin(np.abs(x - after))]))

    def slope(lo, hi):
        m = (x > lo) & (x <= hi)
        return np.array([np.polyfit(x[m], b[m, k], 1)[0] for k in range(3)])

    before, past = slope(-0.1 * MM, 0.0), slope(0.0, 0.1 * MM)
    sd = np.hypot(np.asarray(sim.settings.noise_sd, float), np.asarray(sim.settings.lsb, float) / np.sqrt(12.0))
    ramp = float(np.sqrt(np.sum(x[(x > 0) & (x <= after)] ** 2)))
    change = (past - before) / sd
    return {"approach_uT_per_mm": before[2] / UT * MM, "touch_uT_per_mm": past[2] / UT * MM,
            "threshold_z": det.threshold, "z_plan": z_plan, "z_known_bz": float(abs(change[2]) * ramp),
            "z_known_3axes": float(np.linalg.norm(change) * ramp)}


def run_object(sim: ApproachSim, trials: int, speed: float, plan: KinkPlan = DEFAULT_PLAN,
               seed: int = 1, stepped: bool = True, offset_spread: float = 0.0, stride: int = 1,
               lead: bool = False) -> dict:
    """All three rules on ``trials`` approaches of one object at one speed. Ours tests every
    ``stride``-th sample (its threshold counts only those looks). ``lead``: ours and the
    authors' rule on closings led by the sensing finger (``plan`` is then the one for it,
    e.g. ``KinkPlan.leading()``); the paper's steps stay symmetric."""
    det, margin = kink_detector(sim, speed, plan, offset_spread, stride, lead)
    rows = approach_errors(sim, range(trials), speed, plan, seed, stepped, offset_spread, stride, lead)
    out = _plan_info(det, plan, stride, margin, lead)
    for name, r in rows.items():
        if r:
            out[name] = summarize(np.array(r))
    return out


def _plan_info(det: KinkDetector, plan: KinkPlan, stride: int, margin: float, lead: bool) -> dict:
    return {"threshold_z": det.threshold, "window_samples": det.window, "lags_samples": list(det.lags),
            "window_mm": plan.window / MM, "lags_mm": [m / MM for m in plan.lags],
            "degree": plan.degree, "stride": stride, "start_margin_mm": margin / MM, "lead": lead}


def summarize(r: np.ndarray) -> dict:
    """Rows (declared error m, stop error m) -> counts and error distribution in mm."""
    return summarize_mm(r[:, 0] / MM, r[:, 1] / MM)


def summarize_mm(e: np.ndarray, stop: np.ndarray) -> dict:
    """Declared and stop errors, mm (NaN: not declared) -> counts and error distribution."""
    found = np.isfinite(e)
    ef, sf = e[found], stop[found]
    after = ef[ef <= 0]

    def stats(x):
        if not len(x):
            return None
        a = np.abs(x)
        return {"mean": _f(x.mean()), "p95_abs": _f(np.percentile(a, 95)), "max_abs": _f(a.max())}

    return {"approaches": int(len(e)), "declared": int(found.sum()), "missed": int((~found).sum()),
            "false_detections": int((ef > 0).sum()),
            "within_0.3mm": int(((ef <= 0) & (ef >= -TARGET / MM)).sum()),
            "error_mm": stats(ef), "error_after_contact_mm": stats(after),
            "stop_error_mm": stats(sf)}


def _f(x):
    return None if not np.isfinite(x) else round(float(x), 4)


BATCH = 25  #: approaches per unit of work
RULES = ("ours", "threshold", "step")


@dataclass(frozen=True)
class Options:
    """What every unit of a run shares: ours' plan (already the leading one with ``lead``)."""

    plan: KinkPlan
    offset_spread: float = 0.0
    stride: int = 1
    lead: bool = False


@dataclass(frozen=True)
class Unit:
    """Approaches ``first`` to ``first + count - 1`` of one object, setting, speed and rig;
    ``stepped``: the paper's steps too."""

    setting: str
    object: str
    rig: int
    speed: float
    first: int
    count: int
    stepped: bool


@lru_cache(maxsize=8)
def _sim(name: str, rig: int, setting: str) -> ApproachSim:
    _, df, osr, rate = SETTINGS[setting]
    return ApproachSim(name, rig, df, osr, rate)


def run_unit(opts: Options, u: Unit) -> list[dict]:
    """One row per approach of ``u``: each rule's declared error and ours' stop error, mm
    (None: not declared); its randomness from the rig seed and the approach's index alone."""
    errs = approach_errors(_sim(u.object, u.rig, u.setting), range(u.first, u.first + u.count), u.speed,
                           opts.plan, u.rig, u.stepped, opts.offset_spread, opts.stride, opts.lead)
    rows = []
    for j in range(u.count):
        row = {"setting": u.setting, "object": u.object, "rig": u.rig, "speed_mm_s": u.speed / MM,
               "trial": u.first + j, "ours_stop_mm": errs["ours"][j][1] / MM}
        for rule in RULES:
            row[f"{rule}_mm"] = errs[rule][j][0] / MM if errs[rule] else None
        rows.append(row)
    return rows


def plan_units(trials: int, speeds, settings, rigs, steps: bool = True, batch: int = BATCH,
               objects=tuple(OBJECTS)) -> list[Unit]:
    """Every unit of a run: per setting, object, speed (the paper's steps at the first) and
    rig, the rig's ``trials`` approaches in batches of ``batch``."""
    return [Unit(key, name, rig, v, first, min(batch, trials - first), j == 0 and steps)
            for key in settings for name in OBJECTS if name in objects for j, v in enumerate(speeds) for rig in rigs
            for first in range(0, trials, batch)]


def _mm(rows: list[dict], col: str) -> np.ndarray:
    return np.array([np.nan if r[col] is None else r[col] for r in rows], float)


def _rule_rigs(rows: list[dict], rule: str) -> dict:
    """Per rig: the share within 0.3 mm, false detections and |error| p95 (mm) of ``rule``;
    their median, 90th-percentile and worst rig."""
    def share(rs):
        e = _mm(rs, f"{rule}_mm")
        return float(np.mean((e <= 0) & (e >= -TARGET / MM)))

    def false(rs):
        return float(np.sum(_mm(rs, f"{rule}_mm") > 0))

    def p95(rs):
        e = _mm(rs, f"{rule}_mm")
        e = e[np.isfinite(e)]
        return float(np.percentile(np.abs(e), 95)) if len(e) else np.nan

    return {"within_share": over_rigs(by_rig(rows, share), worse="low"),
            "false_detections": over_rigs(by_rig(rows, false)),
            "p95_abs_mm": over_rigs(by_rig(rows, p95))}


def summary(units: list[Unit], results: list[list[dict]], opts: Options) -> list[dict]:
    """One run per setting, object and speed: each rule's trial statistics over every rig's
    approaches, and its figures over the rigs (`_rule_rigs`)."""
    groups: dict[tuple[str, str, float], list[dict]] = {}
    stepped: set[tuple[str, str, float]] = set()
    for u, rows in zip(units, results, strict=True):
        groups.setdefault((u.setting, u.object, u.speed), []).extend(rows)
        if u.stepped:
            stepped.add((u.setting, u.object, u.speed))
    runs = []
    for (key, name, v), rows in groups.items():
        sim = _sim(name, rows[0]["rig"], key)
        det, margin = kink_detector(sim, v, opts.plan, opts.offset_spread, opts.stride, opts.lead)
        r = _plan_info(det, opts.plan, opts.stride, margin, opts.lead)
        r.update(setting=SETTINGS[key][0], object=name, speed_mm_s=v / MM, noise_z_uT=sim.noise_z / UT,
                 rigs=len({x["rig"] for x in rows}), _errors_mm={})
        for rule in RULES:
            if rule == "step" and (key, name, v) not in stepped:
                continue
            e = _mm(rows, f"{rule}_mm")
            r[rule] = summarize_mm(e, _mm(rows, "ours_stop_mm") if rule == "ours" else e)
            r[rule]["over_rigs"] = _rule_rigs(rows, rule)
            r["_errors_mm"][rule] = e.tolist()
        runs.append(r)
    return runs


def run(trials: int = 100, speeds=(0.05 * MM, 0.02 * MM), settings=("paper", "fast"), rigs=range(1000, 1010),
        plan: KinkPlan = DEFAULT_PLAN, offset_spread: float = 0.0, stride: int = 1, lead: bool = False,
        steps: bool = True, jobs: int | None = None, ray: str | None = None, progress=None, on_result=None,
        png: str | None = None, batch: int = BATCH, objects=tuple(OBJECTS)) -> dict:
    """Every rule on ``trials`` approaches per rig, object (of ``objects``), setting and speed,
    on the executor (``batch`` approaches a unit); the result's ``rows`` are in unit order
    whatever the workers and the batches."""
    opts = Options(plan.leading() if lead else plan, offset_spread, stride, lead)
    units = plan_units(trials, speeds, settings, list(rigs), steps, batch, objects)
    results = run_units(partial(run_unit, opts), units, jobs=jobs, ray=ray, progress=progress, on_result=on_result)
    used = opts.plan
    result = {"trials_per_rig": trials, "rigs": [min(rigs), max(rigs)], "date": datetime.date.today().isoformat(),
              "contact_spread_mm": CONTACT_SPREAD / MM, "strength_spread": STRENGTH_SPREAD,
              "start_margin_mm": start_margin(used, offset_spread, lead) / MM, "false_alarm_per_approach": FALSE_ALARM,
              "plan": {"window_mm": used.window / MM, "lags_mm": [m / MM for m in used.lags],
                       "degree": used.degree, "stride": stride},
              "lead": lead, "offset_spread_mm": offset_spread / MM,
              "runs": summary(units, results, opts), "rows": [r for rs in results for r in rs]}
    if png:
        plot(result, png)
        result["figure"] = str(png)
    for r in result["runs"]:
        r.pop("_errors_mm", None)
    return result


def plot(result: dict, path) -> None:
    """Per object: the error distribution of each rule at each speed (ours) and, for the
    paper's and the authors' rules, at the first speed (their closings do not depend on it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objs = list(OBJECTS)
    sets = sorted({r["setting"] for r in result["runs"]})
    fig, axes = plt.subplots(len(sets), len(objs), figsize=(4.4 * len(objs), 3.2 * len(sets)), squeeze=False)
    for a, st in enumerate(sets):
        for b, name in enumerate(objs):
            ax = axes[a][b]
            runs = [r for r in result["runs"] if r["setting"] == st and r["object"] == name]
            bins = np.linspace(-2.5, 7.0, 96)
            for r in runs:
                e = np.array(r["_errors_mm"]["ours"], float)
                lab = f"ours {r['speed_mm_s']:g} mm/s ({np.isfinite(e).sum()} declared)"
                ax.hist(np.clip(e[np.isfinite(e)], -2.5, 7), bins, histtype="step", label=lab)
            for rule, style in (("threshold", ":"), ("step", "--")):
                r0 = next((r for r in runs if rule in r["_errors_mm"]), None)
                if r0 is None:
                    continue
                e = np.array(r0["_errors_mm"][rule], float)
                ax.hist(np.clip(e[np.isfinite(e)], -2.5, 7), bins, histtype="step", ls=style, color="k",
                        label=f"{'authors 13 uT' if rule == 'threshold' else 'paper 2 mm steps'} "
                              f"({np.isfinite(e).sum()} declared)")
            ax.axvspan(-TARGET / MM, 0, color="g", alpha=0.15, lw=0)
            ax.set_title(f"{name.replace('_', ' ')}, {st}", fontsize=9)
            ax.set_xlabel("declared width - true contact width (mm); > 0: before contact")
            ax.set_ylabel("approaches")
            ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(result: dict) -> str:
    """Markdown table of a run: each rule's trial statistics over all rigs, then the share
    within 0.3 mm and the false detections on the median, 90th-percentile and worst rig."""
    lines = ["| setting | object | speed mm/s | rule | declared | false | within 0.3 mm | "
             "error mean mm | abs p95 mm | abs max mm | within 0.3 mm %, rig median / p90 / worst "
             "| false, rig median / p90 / worst |", "|---" * 12 + "|"]
    for r in result["runs"]:
        for rule in RULES:
            if rule not in r:
                continue
            s = r[rule]
            e = s["error_mm"] or {}
            g = s["over_rigs"]
            lines.append(f"| {r['setting']} | {r['object']} | {r['speed_mm_s']:g} | {rule} | "
                         f"{s['declared']}/{s['approaches']} | {s['false_detections']} | "
                         f"{s['within_0.3mm']} | {e.get('mean')} | {e.get('p95_abs')} | {e.get('max_abs')} | "
                         f"{fmt_rigs(g['within_share'], 100, 1)} | {fmt_rigs(g['false_detections'], 1, 0)} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.detection", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=100, help="approaches per rig, object, setting and speed")
    p.add_argument("--speeds", type=float, nargs="+", default=[0.05, 0.02], help="closing speeds, mm/s of width")
    p.add_argument("--settings", nargs="+", default=["paper", "fast"], choices=list(SETTINGS))
    add_run_args(p, rigs=10)
    p.add_argument("--png", default=None, help="figure of the error distributions")
    p.add_argument("--offset-spread", type=float, default=PLACEMENT_HALF_WIDTH / MM,
                   help="objects off the grasp centre uniform in +- this, mm (default: "
                        "sim.grasp_world.PLACEMENT_HALF_WIDTH; 0: centred)")
    p.add_argument("--plan", default="default", choices=list(PLANS),
                   help="ours' window, lags and approach polynomial (contact.kink.KinkPlan; long: LONG_PLAN)")
    p.add_argument("--stride", type=int, default=1, help="ours tests every N-th sample (fewer looks)")
    p.add_argument("--lead", action="store_true",
                   help="closings led by the sensing finger (minimum_contact_grasp lead=True; the "
                        "plan's window halved); the paper's steps stay symmetric")
    p.add_argument("--no-steps", action="store_true", help="skip the paper's stepped rule")
    p.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS),
                   help="only these objects (default all; their approaches are the same as in a full run)")
    p.add_argument("--bound", action="store_true",
                   help="instead of approaches: per rig, object, setting and speed, how detectable the "
                        "sensing finger's touch is noise-free (touch_bound); writes DIR/detection_bound.json")
    a = p.parse_args(argv)
    # --bound writes only detection_bound.json: the approaches' files may stay
    checked = argparse.Namespace(**{**vars(a), "out": None}) if a.bound else a
    bad = bad_args("detection", checked, trials=a.trials, stride=a.stride, speeds=min(a.speeds))
    if bad is None and a.bound:
        bad = occupied("detection", a.out, ["detection_bound.json"], a.force)
    if bad is None and a.offset_spread < 0:
        bad = f"detection: --offset-spread must be >= 0; instead received {a.offset_spread}"
    if bad is None and a.png and Path(a.png).exists() and not a.force:
        bad = f"detection: --png {a.png} exists; pass --force to replace it"
    if bad:
        return refuse(bad)
    out, t0 = Path(a.out), time.time()
    if a.bound:
        return _bound_main(a, out)
    from magsticker.cli.console import progress

    prog, cb = progress("detection units")
    with RowLog(out, "detection") as log, prog:
        r = run(a.trials, [v * MM for v in a.speeds], a.settings, asked_rigs(a), plan=PLANS[a.plan],
                offset_spread=a.offset_spread * MM, stride=a.stride, lead=a.lead, steps=not a.no_steps,
                jobs=asked_jobs(a), ray=a.ray, progress=cb, on_result=log, png=a.png, objects=a.objects)
    r.update(run_info(t0, asked_jobs(a), a.ray))
    write_result(out, "detection", r)
    print(table(r))
    print(f"{a.rigs} rigs from {a.rig_seed} x {a.trials} approaches {cost_line(r)}")
    return 0


def _bound_main(a: argparse.Namespace, out: Path) -> int:
    plan = PLANS[a.plan]
    rows = [dict(setting=key, object=name, rig=rig, speed_mm_s=v, **touch_bound(_sim(name, rig, key), v * MM, plan))
            for key in a.settings for name in a.objects for v in a.speeds for rig in asked_rigs(a)]
    write_result(out, "detection_bound", {"plan": a.plan, "offset_mm": BOUND_OFFSET / MM, "after_mm": TARGET / MM,
                                          "date": datetime.date.today().isoformat(), "rows": rows})
    print("| setting | object | speed mm/s | rig | approach uT/mm | touch uT/mm | threshold | z plan | "
          "z known approach, Bz | z known approach, 3 axes |\n" + "|---" * 10 + "|")
    for r in rows:
        print(f"| {r['setting']} | {r['object']} | {r['speed_mm_s']:g} | {r['rig']} | {r['approach_uT_per_mm']:.1f} | "
              f"{r['touch_uT_per_mm']:.1f} | {r['threshold_z']:.2f} | {r['z_plan']:.1f} | {r['z_known_bz']:.1f} | "
              f"{r['z_known_3axes']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
