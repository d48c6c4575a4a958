"""``model``: our estimator. Fits the sticker's exact field (all three axes) to every
sample of every scan at once.

Unknowns: the face centre (3), the tilt of the face (2), the remanence (1, with a prior
of +-30 % about the nominal), the ambient field in the chip frame (3), once two scans
cross the sensor latency (1), and when the samples span more than 50 mm the ambient
field's gradient (5). Robust (soft-L1) least squares, weighted by the noise measured
from the data itself.
Returns the estimate with its covariance and residual RMS, or refuses:
``not_found`` when no sticker signal rises above the noise even after a search,
``failed`` when the fit does not explain the data or leaves the position poorly
determined. The arm is never sent to an estimate: the scans are planned from the
previous scan's fit only where it is trusted, and always at a safe standoff.

Scan design (chosen for information, not by habit): one 30 mm pass through the start,
then one pass across it, over the estimated centre and closer (a cross: each pass
pins down the other's along-track axis, and the two directions separate the sensor
latency from the position). Both at 20 mm/s: about a third of gauss-3d's motion.
A third pass, against the first, only while a position sd is over 0.12 mm or the
latency's over 5 ms.

From far away (no clear signal on the first pass): search lines at the start's height
until one sees the sticker clearly, cross over the strongest signal, then approach
gradually (each pass at most half the estimated height above the face, never closer
than three sds), and end only once two crossing passes ran within 12 mm of the face.
"""

from __future__ import annotations

import numpy as np

from ...errors import UnsafeMotionError
from ...spec.sticker import StickerSpec
from ...units import MM, UT
from ..base import Localization, Localizer
from ..common import Stopwatch, detect, line_scan, noise_sd
from ..scan import Scan
from .fast_field import difference_columns, grid_misfit, residual, sensed_sets, shape_code
from .field import StickerFieldModel, tilted_frame
from .solver import least_squares_lm

#: lateral offsets (along v) of the search passes, in units of the pass spacing
SEARCH_ORDER = (0, 1, -1, 2, -2)  # 0: the start's own line, longer


def bin_scan(scan: Scan, k: int) -> dict:
    """Average consecutive groups of ``k`` samples (keeps the information, cuts the cost)."""
    n = len(scan) // k * k
    def b(a):
        return a[:n].reshape(-1, k, *a.shape[1:]).mean(axis=1)
    pos = b(scan.pad_position)
    t = b(scan.t)
    vel = np.gradient(pos, t, axis=0) if len(t) > 1 else np.zeros_like(pos)
    return {"t": t, "pos": pos, "vel": vel, "field": b(scan.field), "rot": scan.pad_rotation}


#: largest step of one iteration per parameter (mm, mm, mm, rad, rad, log, uT x3, ms, uT/cm x5)
MAX_STEP = np.array([5.0, 5.0, 5.0, 0.1, 0.1, 0.3, 50.0, 50.0, 50.0, 10.0, 2.0, 2.0, 2.0, 2.0, 2.0])

#: the parameters that make a compiled kernel's set (fast_field.sensed_sets): centre, tilts, latency
SET_OF = np.array([0, 1, 2, 3, 4, 9])
#: the parameters' box (units as in MAX_STEP)
LOWER = np.r_[-80, -80, -80, -0.35, -0.35, np.log(0.3), -2000, -2000, -2000, -20.0, -np.full(5, 5.0)]
UPPER = np.r_[80, 80, 80, 0.35, 0.35, np.log(3.0), 2000, 2000, 2000, 80.0, np.full(5, 5.0)]

#: a basis of the symmetric traceless 3 x 3 matrices: the gradient of a curl- and
#: divergence-free field (the ambient, away from its sources) has five degrees of freedom
GRADIENT_BASIS = np.array([
    [[1, 0, 0], [0, 0, 0], [0, 0, -1]], [[0, 0, 0], [0, 1, 0], [0, 0, -1]],
    [[0, 1, 0], [1, 0, 0], [0, 0, 0]], [[0, 0, 1], [0, 0, 0], [1, 0, 0]],
    [[0, 0, 0], [0, 0, 1], [0, 1, 0]]], float)
#: the unit of the gradient parameters, T/m per unit (1 uT/cm)
GRADIENT_UNIT = 1e-4


def _strongest_point(scan: Scan, window: int = 15) -> np.ndarray:
    """(3,) pad position where the smoothed field deviates most from a straight-line trend
    along the pass (the ambient gradient; as in common.detect)."""
    f = scan.field
    x = np.arange(len(f))
    trend = np.polynomial.polynomial.polyfit(x, f, 1)
    dev = f - (trend[0] + np.outer(x, trend[1]))
    if len(dev) > window:
        dev = np.stack([np.convolve(dev[:, i], np.ones(window) / window, mode="same") for i in range(3)], 1)
    dev = np.linalg.norm(dev - np.median(dev, axis=0), axis=1)
    return scan.pad_position[int(np.argmax(dev))].copy()


def _project(f: np.ndarray, y: np.ndarray, w: np.ndarray):
    """Variable projection of the grid start: per candidate g, the measured field y (N, 3) T
    ~ a * f[g] + b with f (G, N, 3) T the candidate's field, a its remanence scale and b (3,)
    a constant ambient, weighted per axis by w (3,) 1/T. Returns a (G,), b (G, 3) and the
    weighted misfit (G,), inf where a <= 0 (fast_field.grid_misfit ranks the same way)."""
    fw = f * w
    yw = y * w
    sff = np.einsum("gij,gij->g", fw, fw)
    sfw = np.einsum("gij,j->gj", fw, w)  # sum_i f_ij w_j
    sfy = np.einsum("gij,ij->g", fw, yw)
    sw2 = len(y) * w**2
    syw = (yw * w).sum(axis=0)
    # normal equations of [a, b1, b2, b3]: eliminate b analytically
    denom = sff - np.sum(sfw**2 / sw2, axis=1)
    a = (sfy - np.sum(sfw * syw / sw2, axis=1)) / np.where(denom > 0, denom, np.inf)
    b = (syw[None, :] - a[:, None] * sfw) / sw2
    pred = a[:, None, None] * f + b[:, None, :]
    err = np.sum(((pred - y[None]) * w) ** 2, axis=(1, 2))
    err[a <= 0] = np.inf
    return a, b, err


def _tube(sticker: StickerSpec) -> bool:
    """A sticker wrapped around a tube (a radially magnetized ring)."""
    return sticker.shape == "ring" and sticker.magnetization == "radial"


class ModelLocalizer(Localizer):
    """The physics-model estimator (``--method model``)."""

    name, axes = "model", ("u", "v", "n")

    def __init__(self, *a, scan_speed: float = 0.02, pass_length: float = 30 * MM,
                 close_standoff: float = 5 * MM, search_spacing: float = 25 * MM,
                 search_length: float = 80 * MM, max_residual: float = 4.0,
                 max_relative_residual: float = 0.06, max_sd: float = 1 * MM,
                 bin_size: int = 2, max_extra_passes: int = 6, min_descent_snr: float = 5.0,
                 refine_sd: float = 0.12 * MM, remanence_prior_sd: float = 0.3,
                 approach_fraction: float = 0.5, strong_standoff: float = 12 * MM,
                 reverse_passes: bool = True, refine_latency_sd: float = 5e-3,
                 gradient_span: float = 50 * MM, clear_detect: float = 1.5, grid_stride: int = 2,
                 registered=None, **kw):
        super().__init__(*a, **kw)
        #: a registered sticker (calibrate.sticker.RegisteredSticker): its own remanence and
        #: field profile replace the uniform magnet of the nominal remanence
        self.registered = registered
        self.scan_speed = scan_speed
        self.pass_length = pass_length
        self.close_standoff = close_standoff
        self.search_spacing = search_spacing
        self.search_length = search_length
        self.max_residual = max_residual  #: residual RMS always accepted, in noise sds
        #: residual RMS accepted as a fraction of the sticker's signal RMS: real stickers are not
        #: uniform magnets, so a fit close to one leaves a few percent (clumps, settling)
        self.max_relative_residual = max_relative_residual
        self.max_sd = max_sd  #: largest accepted position sd per axis, m
        self.bin_size = bin_size
        self.max_extra_passes = max_extra_passes  #: crossing passes at most after the first
        #: plan the first crossing pass from the first pass's fit only when its signal RMS is
        #: this many noise sds; otherwise cross at the start
        self.min_descent_snr = min_descent_snr
        self.refine_sd = refine_sd  #: stop adding passes once every position sd is below this, m
        #: sd of the log remanence about the nominal a user knows (the paper's recipe gives
        #: 3500 to 4500 uT, its code 4000 to 5000: about +-30 %). Far from the sticker the
        #: field's strength and its distance are nearly interchangeable (a stronger magnet
        #: farther away); without this prior a weak fit drifts to the remanence bound and
        #: puts the face centimetres too deep, and the next pass would be planned into it.
        #: Close passes pin the remanence far better than this, so there it does not matter.
        self.remanence_prior_sd = remanence_prior_sd
        #: a planned pass descends at most to this fraction of the estimated height above the
        #: face (the paper's "move half of it"): an estimate from far away may be biased by
        #: more than its sd says, so the approach is gradual
        self.approach_fraction = approach_fraction
        #: passes flown at most this high above the estimated face see a strong field; the
        #: passes end only once two such passes cross (from far away the first passes only
        #: find the sticker and bring the pad down to it)
        self.strong_standoff = strong_standoff
        self.reverse_passes = reverse_passes
        #: ... and the latency's sd is below this, s: a latency traded against the position
        #: along the first pass shifts the estimate along it while the position sd looks small
        self.refine_latency_sd = refine_latency_sd
        #: fit a linear ambient gradient (5 parameters) when the samples span more than this,
        #: m: over 50 mm a 50 uT/m gradient (steel of the table, the arm's motors) changes the
        #: ambient by a few uT, as much as a sticker 3 cm away gives; left out, a weak fit
        #: explains the gradient with a sticker far to one side. Over a 30 mm cross it is
        #: under 1.5 uT against hundreds: left out there, it cannot trade with the position.
        self.gradient_span = gradient_span
        #: a first pass (or search line) whose ``detect`` score is at least this sees the
        #: sticker clearly; 1 means just above the noise (common.detect)
        self.clear_detect = clear_detect
        self.grid_stride = grid_stride  #: the start grid ranks candidates on every k-th sample
        self._bins = {}  # id(scan) -> (scan, its bins): every fit of a localization bins the earlier scans again

    # ------------------------------------------------------------------ procedure
    def localize(self, arm, mag, sticker: StickerSpec) -> Localization:
        sw = Stopwatch()
        self._bins.clear()
        if self.registered is not None:
            sticker = self.registered.applied_to(sticker)  # refuses another shape or size
        F = sticker.frame
        u, v, n = F.T
        model = StickerFieldModel(sticker, self.registered.profile() if self.registered is not None else None)
        start = arm.pose().position.copy()
        speed = self.scan_speed
        scans = [line_scan(arm, mag, start, u, self.pass_length, speed, self.latency)]
        self.last_scans = scans  # kept for diagnostics (bench/crb.py), not used again
        sigma = noise_sd(scans[0].field)
        anchor = start  # where to cross while no fit is trusted: the strongest signal seen
        d0 = detect(scans[0], sigma)
        if d0 < self.clear_detect:
            # No sticker clearly in sight: search lines along u at the start's height, until
            # one sees the signal clearly above the noise (or the pattern ends). Every line
            # that saw the sticker at all goes into the fit, the clearest first.
            seen = [(d0, scans[0])] if d0 >= 1.0 else []
            for k in SEARCH_ORDER:
                c = start + v * k * self.search_spacing
                s = line_scan(arm, mag, c, u, self.search_length, speed * 2, self.latency)
                d = detect(s, sigma)
                if d >= 1.0:
                    seen.append((d, s))
                if d >= self.clear_detect:
                    break
            if not seen:
                return Localization.refuse("not_found", "no sticker signal above the noise at the start or "
                                           f"in a search of +-{max(SEARCH_ORDER) * self.search_spacing / MM:.0f} mm",
                                           axes=self.axes, compute_s=sw.times)
            seen.sort(key=lambda ds: -ds[0])
            scans = [s for _, s in seen]
            self.last_scans = scans
            anchor = _strongest_point(scans[0])
        with sw:
            fit = self.fit(scans, sticker, model, F, sigma, fit_latency=False)
        if fit is None:
            return Localization.refuse("failed", "first pass: the fit did not converge", axes=self.axes,
                                       compute_s=sw.times)
        # Crossing passes, alternating v and u: each over the current estimate and closer, with
        # a margin of three sds along the approach axis (always safe), or over the strongest
        # signal seen at the start's own height (vision's standoff) when the fit is not trusted. A pass is
        # added only while the position is still poorly determined: usually one suffices.
        for k in range(self.max_extra_passes):
            # v, -u, -v, u, ...: the later passes run against the earlier ones, so the
            # latency (which shifts every sample back along its own motion) separates from
            # the position instead of trading against it
            direction = (v, -u, -v, u)[k % 4] if self.reverse_passes else (v, u)[k % 2]
            center_b = self._plan_cross(fit, arm.pose().position, start, n)
            if k == 0 and center_b is not None and self._weak(fit):
                # One pass of a weak field has more than one explanation: complete the cross
                # over the strongest signal first, and plan from the fit of both passes.
                center_b = None
            planned = center_b is not None
            if not planned:
                center_b = anchor
            try:
                scans.append(line_scan(arm, mag, center_b, direction, self.pass_length, speed, self.latency))
            except UnsafeMotionError:
                if not planned:
                    raise
                # the motion limits refused the planned pass (say, under the table plane): the
                # fit was wrong, so cross at the start's height instead
                planned = False
                scans.append(line_scan(arm, mag, anchor, direction, self.pass_length, speed, self.latency))
            sigma = noise_sd(np.concatenate([s.field for s in scans]))
            with sw:
                # from the previous fit; and, unless that already explains the data with a
                # well-determined position, from a fresh grid too (the better is kept)
                fits = [self.fit(scans, sticker, model, F, sigma, fit_latency=True, init=fit)]
                if not (self._acceptable(fits[0]) and np.all(fits[0]["sd"] < 1 * MM)):
                    fits.append(self.fit(scans, sticker, model, F, sigma, fit_latency=True, init=None))
            fits = [f for f in fits if f is not None]
            if not fits:
                return Localization.refuse("failed", "joint fit did not converge", axes=self.axes,
                                           compute_s=sw.times)
            fit = min(fits, key=lambda f: f["cost"])
            if (self._acceptable(fit) and np.all(fit["sd"] < self.refine_sd) and self._crossed_close(scans, fit, n)
                    and fit["latency_sd"] < self.refine_latency_sd):
                break
        return self._judge(fit, sw)

    def _acceptable(self, fit) -> bool:
        """Does the fit explain the data (within noise, or within a few percent of the signal)?"""
        return fit is not None and (fit["norm_rms"] <= self.max_residual
                                    or fit["rms"] <= self.max_relative_residual * fit["signal_rms"])

    def _crossed_close(self, scans, fit, n) -> bool:
        """Did two passes in different directions run within ``strong_standoff`` of the
        estimated face?"""
        dirs = []
        for s in scans:
            p = s.pad_position
            if len(p) < 2 or np.mean((p - fit["center"]) @ n) > self.strong_standoff:
                continue
            d = p[-1] - p[0]
            dirs.append(d / max(np.linalg.norm(d), 1e-12))
        return any(abs(a @ b) < 0.5 for i, a in enumerate(dirs) for b in dirs[i + 1:])

    def _weak(self, fit) -> bool:
        """Is the fitted sticker signal below ``min_descent_snr`` noise sds (RMS)?"""
        noise = fit["rms"] / max(fit["norm_rms"], 1e-12)
        return fit["signal_rms"] < self.min_descent_snr * noise

    def _plan_cross(self, fit, here, start, n):
        """Centre of the next crossing pass planned from a fit, or None (cross at the start)
        if the fit does not explain the data. The pass goes over the estimate; it descends
        only as far as three sds (plus 1 mm) of the estimated face allow, never closer than
        ``close_standoff``, never up, and not at all while the depth is unknown (sd over
        10 mm): then it moves across at its own height, which is always safe."""
        if not self._acceptable(fit):
            return None
        c_est, sd = fit["center"], fit["sd"]
        if not np.all(np.isfinite(c_est)):
            return None
        pad_height = (here - c_est) @ n
        if pad_height <= 0:
            return None
        if np.all(np.isfinite(sd)) and sd[2] < 10 * MM:
            h = min(pad_height, max(self.close_standoff, 3 * sd[2] + 1 * MM,
                                    self.approach_fraction * pad_height))
        else:
            h = pad_height
        center_b = c_est + n * h
        if np.linalg.norm((center_b - start) - n * ((center_b - start) @ n)) > 0.08:
            return None  # farther than vision's error allows: not this sticker
        return center_b

    def _judge(self, fit, sw) -> Localization:
        if not self._acceptable(fit):
            return Localization.refuse(
                "failed", f"the model does not explain the data (residual {fit['rms'] / UT:.1f} uT RMS, "
                f"{fit['norm_rms']:.1f} noise sds; wrong shape or a disturbed field?)", axes=self.axes,
                compute_s=sw.times, residual_rms=fit["rms"])
        if not np.all(fit["sd"] < self.max_sd):
            return Localization.refuse("failed", f"position poorly determined (sd {np.round(fit['sd'] / MM, 2).tolist()} mm)",
                                       axes=self.axes, compute_s=sw.times)
        return Localization("ok", fit["center"], axes=self.axes, normal=None if fit.get("tube") else fit["frame"][:, 2],
                            covariance=fit["cov"], residual_rms=fit["rms"], compute_s=sw.times,
                            extras={"remanence_uT": fit["remanence"] / UT, "latency_ms": fit["latency"] * 1e3,
                                    "latency_sd_ms": fit["latency_sd"] * 1e3,
                                    "ambient_uT": (fit["ambient"] / UT).tolist()})

    # ------------------------------------------------------------------ the fit
    def fit(self, scans, sticker, model, F, sigma, fit_latency, init=None, crb_truth=None):
        data = [self._binned(s) for s in scans]
        pad = np.concatenate([d["pos"] for d in data])
        vel = np.concatenate([d["vel"] for d in data])
        meas = np.concatenate([d["field"] for d in data])
        rots = [d["rot"] for d in data]
        sizes = [len(d["t"]) for d in data]
        geo = self.geometry
        chip_rot = [geo.chip_rotation(r) for r in rots]
        chip_off = [r @ geo.chip_in_pad().position for r in rots]
        w = 1.0 / (sigma / np.sqrt(self.bin_size))
        origin = pad.mean(axis=0)
        fit_gradient = bool(np.linalg.norm(np.ptp(pad, axis=0)) > self.gradient_span)

        def unpack(x):
            c = origin + F @ (x[0:3] * MM)  # position in the sticker frame (u, v, n), mm
            frame = tilted_frame(F, x[3], x[4])
            br = sticker.remanence * np.exp(x[5])
            amb = x[6:9] * UT
            tau = x[9] * 1e-3 if fit_latency else 0.0
            return c, frame, br, amb, tau

        # per-sample chip offset and rotation (each pass has one orientation)
        off_i = np.concatenate([np.repeat(chip_off[k][None], n_k, 0) for k, n_k in enumerate(sizes)])
        rot_i = np.concatenate([np.repeat(chip_rot[k][None], n_k, 0) for k, n_k in enumerate(sizes)])
        n_pts = len(pad)
        # the ambient gradient's five basis fields in the chip frames (5, N, 3), T per unit
        grad_b = (np.stack([np.einsum("nj,nji->ni", (pad - origin) @ E.T, rot_i) for E in GRADIENT_BASIS])
                  * GRADIENT_UNIT if fit_gradient else None)
        #: finite-difference steps of the parameters that move the sticker or the samples
        steps = {0: 1e-3, 1: 1e-3, 2: 1e-3, 3: 1e-5, 4: 1e-5, 9: 1e-2}

        # the compiled path knows the uniform magnet only: a registered profile takes the model's
        code = shape_code(sticker) if model.profile is None else None

        # the compiled kernels' set (face centre m, tilts rad, latency s) of parameters x:
        # x[SET_OF] * set_scale (the latency's scale 0 while it is not fitted)
        set_scale = np.array([MM, MM, MM, 1.0, 1.0, 1e-3 if fit_latency else 0.0])

        def kernel_sets(xs):
            """(K, 6) sets of the compiled kernels for parameter sets xs (K, P)."""
            return xs[:, SET_OF] * set_scale

        def sensed(xs):
            """Unit-remanence field in the chip frames (K, N, 3) for parameter sets xs (K, P):
            every set in one kernel call (shift and rotate the observers, not the sticker)."""
            if code is not None:
                return sensed_sets(pad, vel, off_i, rot_i, origin, F, kernel_sets(xs), *code)
            local = []
            frames = []
            for x in xs:
                c, frame, _, _, tau = unpack(x)
                pts = pad - vel * tau + off_i
                local.append((pts - c) @ frame)
                frames.append(frame)
            bl = model.local_unit(np.concatenate(local)).reshape(len(xs), n_pts, 3)
            out = np.empty_like(bl)
            for k, frame in enumerate(frames):
                out[k] = np.einsum("nj,nji->ni", bl[k] @ frame.T, rot_i)
            return out

        def amb_of(x):
            if not fit_gradient:
                return x[6:9] * UT
            return x[6:9] * UT + np.tensordot(x[10:15], grad_b, axes=1)

        # the solver asks for the Jacobian where it last evaluated the residual: keep that field
        last = {}

        def unit_field(x):
            """The unit-remanence field (N, 3) at x, from the last evaluation when it was at x."""
            if "x" not in last or not np.array_equal(last["x"], x):
                last["x"], last["f"], last["s"] = x.copy(), sensed(x[None])[0], kernel_sets(x[None])[0]
            return last["f"]

        def predict(x):
            return sticker.remanence * np.exp(x[5]) * unit_field(x) + amb_of(x)

        # a registered sticker's strength is known: a prior on the remanence scale (x[5])
        prior_sd = self.registered.strength_sd() if self.registered is not None else self.remanence_prior_sd

        def resid(x):
            if code is None:
                r = ((predict(x) - meas) * w).ravel()
                return r if prior_sd is None else np.append(r, x[5] / prior_sd)
            # compiled: the same numbers in one call, the field kept for the Jacobian
            r = np.empty(n_pts * 3 + (prior_sd is not None))
            f0 = np.empty((n_pts, 3))
            s0 = x[SET_OF] * set_scale
            residual(pad, vel, off_i, rot_i, origin, F, s0, *code, sticker.remanence * np.exp(x[5]),
                     amb_of(x).reshape(-1, 3), meas, w, f0, r)
            last["x"], last["f"], last["s"] = x.copy(), f0, s0
            if prior_sd is not None:
                r[-1] = x[5] / prior_sd
            return r

        def jac(x):
            """d resid / d x, the free columns only: sticker and latency parameters by forward
            differences (one kernel call for all of them), remanence and ambient analytically."""
            br = sticker.remanence * np.exp(x[5])
            f0 = unit_field(x)
            J = J_fixed.copy(order="F")
            if code is not None:  # straight into J
                difference_columns(pad, vel, off_i, rot_i, origin, F, last["s"], fd_entry,
                                   (x[fd_idx] + fd_steps) * fd_scale, *code, f0, br, fd_steps, w, J, fd_cols, col[5])
            else:
                xs = np.repeat(x[None], len(fd_idx), 0)
                xs[np.arange(len(fd_idx)), fd_idx] += fd_steps
                Jp = J[:n_pts * 3].reshape(n_pts, 3, n_free)  # a view: rows 3 i + a
                Jp[:, :, fd_cols] = (br * (sensed(xs) - f0) / fd_steps[:, None, None] * w).transpose(1, 2, 0)
                Jp[:, :, col[5]] = br * f0 * w
            return J

        # x: centre (3, mm), tilt (2, rad), log remanence scale, ambient (3, uT), latency (ms),
        # ambient gradient (5, uT/cm); the latency and the gradient are fixed unless fitted
        if init is None:
            x0 = np.r_[self._initial(pad, meas, w, sticker, model, F, chip_rot, chip_off, sizes, origin),
                       0.0, np.zeros(5)]
        else:  # continue from a previous fit (its centre is absolute; the origin moved)
            x0 = np.r_[F.T @ (init["center"] - origin) / MM, init["x"][3:9], 0.0, init["x"][10:15]]
            # the previous gradient is in the ambient about its own origin: move it here
            x0[6:9] += np.tensordot(init["x"][10:15], GRADIENT_BASIS, axes=1) @ (origin - init["origin"]) \
                @ rot_i[0] * GRADIENT_UNIT / UT
        x0[9] = self.latency * 1e3 if fit_latency else 0.0
        if not fit_gradient:
            x0[10:15] = 0.0
        lo, hi = LOWER, UPPER
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        free = np.ones(len(x0), bool)
        free[9] = fit_latency
        free[10:15] = fit_gradient
        if _tube(sticker):
            # A ring around a tube looks the same turned about its axis: that rotation (tilt a)
            # is not observable. Keep it at zero; the face centre then stands for the tube's
            # axis (offset by the outer radius along n), which is fully determined.
            free[3] = False
            x0[3] = 0.0
        xfix = x0.copy()
        # the Jacobian's columns: the free parameters' (col: a parameter's column), and which
        # of them the finite differences take
        n_free = int(free.sum())
        col = np.cumsum(free) - 1
        fd_idx = np.array([i for i in steps if free[i]], int)
        fd_steps = np.array([steps[i] for i in fd_idx])
        fd_cols = col[fd_idx]
        # where each step lands in the compiled kernels' set (kernel_sets) and in its units
        fd_entry = np.searchsorted(SET_OF, fd_idx)
        fd_scale = set_scale[fd_entry]
        # the Jacobian's columns that do not depend on x: the ambient, its gradient, the prior;
        # column-major, as the solver always had it (its products then round the same way)
        J_fixed = np.zeros((n_pts * 3 + (prior_sd is not None), n_free), order="F")
        J_fixed[:n_pts * 3].reshape(n_pts, 3, n_free)[:, :, col[6]:col[6] + 3] = np.diag(UT * w)
        if fit_gradient:
            J_fixed[:n_pts * 3].reshape(n_pts, 3, n_free)[:, :, col[10]:col[10] + 5] = \
                grad_b.transpose(1, 2, 0) * w[None, :, None]
        if prior_sd is not None:
            J_fixed[-1, col[5]] = 1.0 / prior_sd
        if crb_truth is not None:
            return self._crb(crb_truth, origin, F, sticker, jac, free, len(x0))

        def full(xf):
            x = xfix.copy()
            x[free] = xf
            return x

        try:
            r = least_squares_lm(lambda xf: resid(full(xf)), lambda xf: jac(full(xf)), x0[free],
                                 lo[free], hi[free], f_scale=2.0, max_step=MAX_STEP[free])
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(r.x)):
            return None
        xr = full(r.x)
        res = (r.fun if prior_sd is None else r.fun[:-1]).reshape(-1, 3)
        norm_rms = float(np.sqrt(np.mean(res**2)))
        J = np.zeros((len(r.fun), len(x0)))
        J[:, free] = r.jac
        try:
            cov_x = np.linalg.pinv(J.T @ J) * max(norm_rms**2, 1.0)
        except np.linalg.LinAlgError:
            return None
        c, frame, br, amb, tau = unpack(xr)
        cov = F @ cov_x[:3, :3] @ F.T * MM**2
        rms = float(np.sqrt(np.mean((res / w) ** 2)))
        signal_rms = float(np.sqrt(np.mean((predict(xr) - amb_of(xr)) ** 2)))
        return {"x": xr, "center": c, "frame": frame, "remanence": br, "ambient": amb, "latency": tau,
                "cov": cov, "sd": np.sqrt(np.clip(np.diag(F.T @ cov @ F), 0, None)),
                "norm_rms": norm_rms, "rms": rms, "signal_rms": signal_rms, "origin": origin,
                "cost": float(r.cost), "tube": _tube(sticker),
                "latency_sd": float(np.sqrt(max(cov_x[9, 9], 0.0))) * 1e-3 if fit_latency else np.inf}

    def _binned(self, scan: Scan) -> dict:
        """``bin_scan`` of the scan's valid samples, computed once per scan (scans are not
        changed after they are recorded; the scan is kept with its bins, so its id is not
        reused while cached)."""
        hit = self._bins.get(id(scan))
        if hit is None or hit[0] is not scan:
            if len(self._bins) >= 32:
                self._bins.clear()
            hit = self._bins[id(scan)] = (scan, bin_scan(scan.valid(), self.bin_size))
        return hit[1]

    @staticmethod
    def _crb(truth, origin, F, sticker, jac, free, n_par):
        """Cramer-Rao bound at the true parameters: the sd (3,) m of the face centre in the
        sticker frame that no unbiased estimator using these samples can beat."""
        x = np.zeros(n_par)
        x[0:3] = F.T @ (truth["center"] - origin) / MM
        x[5] = np.log(truth["remanence"] / sticker.remanence)
        x[6:9] = truth["ambient"] / UT
        if n_par > 9:
            x[9] = truth.get("latency", 0.0) * 1e3
        J = jac(x)
        cov = np.linalg.pinv(J.T @ J)
        full = np.full((n_par, n_par), np.nan)
        full[np.ix_(free, free)] = cov
        return np.sqrt(np.diag(full)[:3]) * MM

    def _initial(self, pad, meas, w, sticker, model, F, chip_rot, chip_off, sizes, origin):
        """Grid over the centre (variable projection: for each candidate centre the remanence
        and the ambient field are solved linearly), all candidates in one kernel call per pass.

        One pass: along-track near its peak, across-track +-20 mm. Several passes: a square
        of +-12 mm (a ring: its outer radius plus 4 mm) around the strongest sample. Depths
        4 to 40 mm below the pads."""
        u, v, n = F.T
        dev = np.linalg.norm(meas - np.median(meas, axis=0), axis=1)
        p_peak = pad[int(np.argmax(dev))]
        if len(sizes) == 1:
            du = ((p_peak - origin) @ u) + np.array([-3.0, 0.0, 3.0]) * MM
            # a strong field is near the pass; a weak one may be far to either side
            reach = 20 if dev.max() > 40 * UT else 45
            dv = ((p_peak - origin) @ v) + np.arange(-reach, reach + 0.1, 5.0) * MM
        else:
            # a ring has no material at its centre: its strongest sample may lie over the
            # annulus, an outer radius from the centre; reach that far and 4 mm more
            reach = max(12.0, sticker.extent / MM + 4.0) if sticker.shape == "ring" else 12.0
            steps = np.linspace(-reach, reach, 2 * int(np.ceil(reach / 4.0)) + 1) * MM
            du = ((p_peak - origin) @ u) + steps
            dv = ((p_peak - origin) @ v) + steps
        dn = np.array([5, 8, 12, 17, 24, 34, 45]) * MM + ((origin - p_peak) @ n)
        G = np.stack(np.meshgrid(du, dv, dn, indexing="ij"), -1).reshape(-1, 3)
        centers = origin + G[:, 0:1] * u + G[:, 1:2] * v - G[:, 2:3] * n
        # the compiled path knows the uniform magnet only: a registered profile takes the model's
        code = shape_code(sticker) if model.profile is None else None
        if code is not None:  # all candidates in one compiled call
            off_i = np.concatenate([np.repeat(chip_off[k][None], n_k, 0) for k, n_k in enumerate(sizes)])
            rot_i = np.concatenate([np.repeat(chip_rot[k][None], n_k, 0) for k, n_k in enumerate(sizes)])
            sets = np.zeros((len(G), 6))
            sets[:, 0:3] = (centers - origin) @ F
            # every second sample is plenty to rank candidates 4 mm apart (the fit uses all)
            sub = slice(None, None, self.grid_stride)
            pad, off_i, rot_i, y = (np.ascontiguousarray(a[sub]) for a in (pad, off_i, rot_i, meas))
            # rank the candidates without a (G, N, 3) array of fields (allocating and sweeping
            # it took longer than the kernel); then the best one's field, projected as before
            g = int(np.argmin(grid_misfit(pad, off_i, rot_i, origin, F, sets, *code, sticker.remanence, y, w)))
            f = sticker.remanence * sensed_sets(pad, np.zeros_like(pad), off_i, rot_i, origin, F, sets[g:g + 1],
                                                *code)
            a, b, err = _project(f, y, w)
            k = 0  # the one candidate projected
        else:
            f_all, i0 = [], 0
            for k, n_k in enumerate(sizes):
                pts = pad[i0:i0 + n_k] + chip_off[k]
                # the field is translation invariant: shift the observers instead of the sticker
                rel = (pts[None, :, :] - centers[:, None, :]).reshape(-1, 3) + origin
                f_all.append(model.field(rel, origin, F, sticker.remanence).reshape(len(G), n_k, 3) @ chip_rot[k])
                i0 += n_k
            f = np.concatenate(f_all, axis=1)
            a, b, err = _project(f, meas, w)
            g = k = int(np.argmin(err))
        if not np.isfinite(err[k]):
            return np.zeros(9)
        return np.r_[F.T @ (centers[g] - origin) / MM, 0.0, 0.0, np.log(np.clip(a[k], 0.31, 2.9)), b[k] / UT]
