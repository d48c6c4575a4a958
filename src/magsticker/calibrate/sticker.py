"""Sticker registration: one denser scan fits a sticker's personal model (issue 8).

Every hand-made sticker has its own strength and particle distribution (particles settle
while it cures: one face is denser). After an ordinary `model` localization, a raster of
passes at two standoffs records the field close to and farther from the face; a fit of
the sticker's pose, its mean remanence, the remanence of each slice through its thickness
and (if the data support it) point dipoles inside it gives its personal model. Which
refinement is kept is decided by held-out passes: every candidate is fitted on half of
the passes and scored on the other half (and the other way round); the simplest model
within 2 % of the best held-out residual wins, and slices the field cannot tell from a
shifted face (any slice outside 0.2x to 1.8x of their mean) are refused as unphysical.

Scan design: serpentine passes along u at 5 mm pad standoff, five lateral lines over
+-0.7 of the sticker's half-size (the near field carries the layer and clump detail),
then three along v at 9 mm (the slower decay with height separates the layers'
depths from the remanence; crossing directions separate latency from position), then the
first pass again: a sticker that moved between passes shows as a shift of that repeat.

Then, for a disc, the pad **touches the face** (`calibrate.touch`: four slow presses, down
and up, each finding where the field's slope breaks as the sticker starts to compress),
and the fit holds the face at that height (``FACE_HOLD``; the touch's own sd goes into the
slices' uncertainty), choosing among the sliced candidates only. The field alone cannot
tell a settled sticker (its magnetic centre deeper) from one whose face is lower; with the
face fixed, the slices through the thickness become measurable, and every later
localization with the registered model finds the face, not the magnetic centre's guess
of it. Without the touch the face is the field's and the slices are the prior's.
Each pass is 2 extents + 20 mm long at 25 mm/s: for the paper's R 10 mm disc 9 passes of
1.6 s, about 20 s of raster with the moves between passes, 25 s with the localization
before it (measured; 28 s for the ring and the rectangle).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from ..errors import CalibrationError, ConfigError
from ..localize.common import line_scan, move_in_steps, noise_sd
from ..localize.model import ModelLocalizer, bin_scan
from ..localize.model.field import FieldProfile, dipole_unit, layer_unit, tilted_frame
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import MM, UT
from . import files
from .quiet import quiet_sensor
from .touch import touch_face

KIND = "sticker"
#: candidate personal models: (name, slices through the thickness, with in-plane dipoles)
CANDIDATES = (("uniform", 1, False), ("layers-2", 2, False), ("layers-3", 3, False), ("dipoles", 1, True),
              ("layers-2+dipoles", 2, True))
#: prior sd of the difference of neighbouring slices' remanence, as a fraction of the
#: nominal (the field barely tells a gradient through 2 mm from a shift of the face)
LAYER_PRIOR = 0.3
#: prior sd of one refinement dipole, as a fraction of the sticker's moment (ridge)
DIPOLE_PRIOR = 0.02
#: a richer candidate is kept only if its held-out residual beats every simpler one's by this fraction
SELECT_MARGIN = 0.02
#: how tightly the fit holds the face at the touch's height, m. Not the touch's sd (that one
#: goes into the slices' uncertainty): along the valley where a deeper magnetization and a
#: lower face read alike, the field's own pull is the model's error (clumps), not a
#: measurement; held at the touch's sd (0.03 mm) it dragged the face off by up to 2 sds and
#: the slices to 1.61 / 0.39 (ideal: 1.38 / 0.62), and a localization's n to 0.2 mm
FACE_HOLD = 0.002 * MM
#: smallest relative sd of a registered remanence a localization assumes
STRENGTH_FLOOR = 0.005
SIZE_KEYS = {"disc": ("radius",), "ring": ("inner_radius", "outer_radius"), "rect": ("length", "width")}


@dataclass
class RegisteredSticker:
    """One sticker's personal model, as a registration measured it.

    Attributes:
        name: the catalog name.
        shape: 'disc', 'ring' or 'rect'. sizes: {'radius' | 'inner_radius', 'outer_radius' |
            'length', 'width': m}. thickness: m.
        remanence: mean remanence, T; remanence_sd: T.
        layers: (K,) relative remanence of K slices from the approached face inward (mean 1);
            layers_sd: (K,).
        dipole_positions: (M, 3) m in the sticker frame; dipole_moments: (M,) fractions of the
            whole moment.
        model: the kept candidate's name. heldout_rms: {candidate: held-out residual RMS, T}.
        residual_rms: T; signal_rms: T (of the sticker's own field over the scans).
        motion_time: s of arm motion the registration took.
        seen_remanence: the strength the identification's model finds from the scans of an
            ordinary localization of this sticker (the mean over the registration's own
            localizations), T; None if not measured. It differs from ``remanence`` by a few
            percent: a uniform or sliced model fitted to two passes sees the sticker's
            imperfections (clumps, settling) as a different strength than the raster does.
        seen_remanence_sd: sd of one localization's ``seen_remanence``, T (scatter of the
            registration's localizations).
    """

    name: str
    shape: str
    sizes: dict
    thickness: float
    remanence: float
    remanence_sd: float
    layers: np.ndarray
    layers_sd: np.ndarray
    dipole_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    dipole_moments: np.ndarray = field(default_factory=lambda: np.zeros(0))
    model: str = "uniform"
    heldout_rms: dict = field(default_factory=dict)
    residual_rms: float = 0.0
    signal_rms: float = 1.0
    motion_time: float = 0.0
    seen_remanence: float | None = None
    seen_remanence_sd: float | None = None
    face_sd: float | None = None  #: sd (m) of the touched face height the fit held, None if not touched

    # ------------------------------------------------------------------ use
    def profile(self, flipped: bool = False, dipoles: bool = True) -> FieldProfile:
        """The field profile estimators use; ``flipped``: the sticker lying upside down;
        ``dipoles``: with the refinement dipoles (False: slices only)."""
        if dipoles:
            p = FieldProfile(np.asarray(self.layers, float), np.asarray(self.dipole_positions, float).reshape(-1, 3),
                             np.asarray(self.dipole_moments, float))
        else:
            p = FieldProfile(np.asarray(self.layers, float))
        return p.flipped(self.thickness) if flipped else p

    def strength_sd(self) -> float:
        """Relative sd of the remanence a localization may assume (a prior on its scale):
        the registration's own sd, tripled, and never under 0.5 % (temperature, ambient)."""
        return float(max(3 * self.remanence_sd / self.remanence, STRENGTH_FLOOR))

    def as_spec(self, spec: StickerSpec) -> StickerSpec:
        """``spec`` (frame, name) with this sticker's shape, sizes and remanence."""
        return replace(spec, shape=self.shape, thickness=self.thickness, remanence=self.remanence,
                       magnetization="axial", **self.sizes)

    def applied_to(self, spec: StickerSpec) -> StickerSpec:
        """``spec`` with the registered remanence; raises ConfigError if ``spec`` describes
        another shape or size (beyond 2 %): the registration is for one sticker."""
        mine = self.describe()
        if spec.shape != self.shape or (spec.shape == "ring" and spec.magnetization != "axial"):
            raise ConfigError(f"sticker model {self.name!r} is a {mine}; the scene's sticker is a "
                              f"{spec.shape} ({spec.magnetization}): register this sticker first")
        for k in (*SIZE_KEYS[self.shape], "thickness"):
            want = self.sizes[k] if k in self.sizes else self.thickness
            if abs(getattr(spec, k) - want) > 0.02 * want:
                raise ConfigError(f"sticker model {self.name!r} is a {mine}; the scene's sticker has {k} "
                                  f"{getattr(spec, k) / MM:g} mm: register this sticker first")
        return replace(spec, remanence=self.remanence)

    def describe(self) -> str:
        sz = ", ".join(f"{k} {v / MM:g} mm" for k, v in self.sizes.items())
        return f"{self.shape} ({sz}, thickness {self.thickness / MM:g} mm)"

    # ------------------------------------------------------------------ files
    def quality(self) -> float:
        """Smaller is better: the relative residual plus the relative remanence sd."""
        return float(self.residual_rms / max(self.signal_rms, 1e-12) + self.remanence_sd / self.remanence)

    def save(self, path, force: bool = False):
        payload = {"name": self.name, "shape": self.shape,
                   "sizes_mm": {k: v / MM for k, v in self.sizes.items()}, "thickness_mm": self.thickness / MM,
                   "remanence_uT": self.remanence / UT, "remanence_sd_uT": self.remanence_sd / UT,
                   "layers": np.asarray(self.layers, float).tolist(),
                   "layers_sd": np.asarray(self.layers_sd, float).tolist(),
                   "dipole_positions_mm": (np.asarray(self.dipole_positions) / MM).reshape(-1, 3).tolist(),
                   "dipole_moments": np.asarray(self.dipole_moments, float).tolist(), "model": self.model,
                   "heldout_rms_uT": {k: v / UT for k, v in self.heldout_rms.items()},
                   "residual_rms_uT": self.residual_rms / UT, "signal_rms_uT": self.signal_rms / UT,
                   "motion_time_s": self.motion_time}
        if self.seen_remanence is not None:
            payload["seen_remanence_uT"] = self.seen_remanence / UT
            payload["seen_remanence_sd_uT"] = float(self.seen_remanence_sd or 0.0) / UT
        if self.face_sd is not None:
            payload["face_touch_sd_mm"] = self.face_sd / MM
        return files.save(path, KIND, payload, {"score": self.quality()}, force=force)

    @classmethod
    def load(cls, path) -> RegisteredSticker:
        p = files.load(path, KIND)["payload"]
        try:
            shape = str(p["shape"])
            if shape not in SIZE_KEYS:
                raise ValueError(f"shape {shape!r} is not one of disc, ring, rect")
            sizes = {k: float(p["sizes_mm"][k]) * MM for k in SIZE_KEYS[shape]}
            reg = cls(str(p["name"]), shape, sizes, float(p["thickness_mm"]) * MM, float(p["remanence_uT"]) * UT,
                      float(p["remanence_sd_uT"]) * UT, np.array(p["layers"], float), np.array(p["layers_sd"], float),
                      np.array(p["dipole_positions_mm"], float).reshape(-1, 3) * MM,
                      np.array(p["dipole_moments"], float), str(p["model"]),
                      {k: float(v) * UT for k, v in p.get("heldout_rms_uT", {}).items()},
                      float(p["residual_rms_uT"]) * UT, float(p["signal_rms_uT"]) * UT,
                      float(p.get("motion_time_s", 0.0)))
            if "seen_remanence_uT" in p:
                reg.seen_remanence = float(p["seen_remanence_uT"]) * UT
                reg.seen_remanence_sd = float(p["seen_remanence_sd_uT"]) * UT
            if "face_touch_sd_mm" in p:
                reg.face_sd = float(p["face_touch_sd_mm"]) * MM
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{path}: [payload] is incomplete or malformed ({e})") from None
        sizes_ok = all(np.isfinite(v) and 0 < v < 0.2 for v in (*reg.sizes.values(), reg.thickness))
        if not sizes_ok or (shape == "ring" and reg.sizes["inner_radius"] >= reg.sizes["outer_radius"]):
            raise CalibrationError(f"{path}: [payload] sizes must be positive and under 200 mm (a ring's inner "
                                   "radius below its outer one)")
        L = reg.layers
        if (L.ndim != 1 or not 1 <= len(L) <= 10 or L.shape != reg.layers_sd.shape or not np.all(np.isfinite(L))
                or abs(L.mean() - 1.0) > 1e-3 or np.any(L < -0.5)):
            raise CalibrationError(f"{path}: [payload] layers must be 1 to 10 finite relative remanences of "
                                   f"mean 1 (and as many layers_sd); instead received {L.tolist()}")
        seen_ok = reg.seen_remanence is None or (0.5 * reg.remanence < reg.seen_remanence < 2 * reg.remanence
                                                 and 0 <= reg.seen_remanence_sd < reg.seen_remanence)
        if (not (10 * UT < reg.remanence < 10.0) or len(reg.dipole_moments) != len(reg.dipole_positions)
                or not seen_ok):
            raise CalibrationError(f"{path}: [payload] remanence_uT must be 10 uT to 10 T, seen_remanence_uT "
                                   "within 0.5x to 2x of it, and each dipole needs a position and a moment")
        return reg


# ---------------------------------------------------------------------- the scan
def raster(spec: StickerSpec, center: np.ndarray, standoffs=(5 * MM, 9 * MM)) -> list[tuple]:
    """The registration passes: (middle (3,) m, direction (3,)) in order, serpentine."""
    u, v, n = spec.frame.T
    E = spec.extent
    out = []
    for k, off in enumerate(np.linspace(-0.7, 0.7, 5) * E):
        out.append((center + n * standoffs[0] + v * off, u * (1 if k % 2 == 0 else -1)))
    for k, off in enumerate(np.linspace(-0.6, 0.6, 3) * E):
        out.append((center + n * standoffs[1] + u * off, v * (1 if k % 2 == 0 else -1)))
    out.append(out[0])  # the repeat: did the sticker move?
    return out


def record(arm, mag, spec: StickerSpec, center: np.ndarray, speed: float = 0.025, latency: float = 0.0,
           progress=None):
    """Run :func:`raster` over ``center``; returns the scans (the last one repeats the first)."""
    plan = raster(spec, center)
    length = 2 * spec.extent + 20 * MM
    scans = []
    for i, (mid, d) in enumerate(plan):
        scans.append(line_scan(arm, mag, mid, d, length, speed, latency, reposition_speed=0.04))
        if progress:
            progress(i + 1, len(plan))
    return scans


# ---------------------------------------------------------------------- the fit
def dipole_grid(spec: StickerSpec) -> np.ndarray:
    """Fixed positions (M, 3) m of the refinement dipoles, mid-depth, inside the footprint."""
    z = -spec.thickness / 2
    if spec.shape == "rect":
        a, b = np.meshgrid([-spec.length / 3, 0.0, spec.length / 3], [-spec.width / 4, spec.width / 4])
        return np.column_stack([a.ravel(), b.ravel(), np.full(a.size, z)])
    r = 0.6 * spec.radius if spec.shape == "disc" else 0.5 * (spec.inner_radius + spec.outer_radius)
    phi = np.arange(6) * np.pi / 3
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(6, z)])



def stack_binned(data: list[dict], geometry: FingertipGeometry):
    """Binned passes (``bin_scan``) stacked: pad position, pad velocity and field per bin,
    and per bin the chip's rotation and its offset from the pad in the arm's frame."""
    pad = np.concatenate([d["pos"] for d in data])
    vel = np.concatenate([d["vel"] for d in data])
    meas = np.concatenate([d["field"] for d in data])
    rot = np.concatenate([np.repeat(geometry.chip_rotation(d["rot"])[None], len(d["t"]), 0) for d in data])
    off = np.concatenate([np.repeat((d["rot"] @ geometry.chip_in_pad().position)[None], len(d["t"]), 0)
                          for d in data])
    return pad, vel, meas, rot, off

class _Problem:
    """The scans as arrays, and the field basis of a candidate model at a pose."""

    def __init__(self, scans, spec: StickerSpec, geometry: FingertipGeometry, bin_size: int = 2):
        data = [bin_scan(s.valid(), bin_size) for s in scans]
        self.spec, self.F = spec, spec.frame
        self.sizes = [len(d["t"]) for d in data]
        self.pass_id = np.concatenate([np.full(n, i) for i, n in enumerate(self.sizes)])
        self.pad, self.vel, self.meas, self.rot, self.off = stack_binned(data, geometry)
        sigma = noise_sd(np.concatenate([s.field for s in scans]))
        self.w = 1.0 / (sigma / np.sqrt(bin_size))

    def basis(self, theta, origin, n_layers, dipoles, mask):
        """(N, 3, L) chip-frame fields of each linear term (slices, dipoles, ambient) at pose
        ``theta`` = (centre in F, mm (3); tilt about u, v, rad (2); latency, ms)."""
        c = origin + self.F @ (theta[0:3] * MM)
        frame = tilted_frame(self.F, theta[3], theta[4])
        pts = self.pad[mask] - self.vel[mask] * theta[5] * 1e-3 + self.off[mask]
        local = np.ascontiguousarray((pts - c) @ frame)
        cols = [layer_unit(self.spec, local, k, n_layers) for k in range(n_layers)]
        if dipoles is not None:
            cols += [dipole_unit(self.spec, local, dipoles[j:j + 1], np.ones(1)) for j in range(len(dipoles))]
        rot = self.rot[mask]
        out = [np.einsum("nj,nji->ni", b @ frame.T, rot) for b in cols]
        out += [np.broadcast_to(np.eye(3)[a] * UT, (int(mask.sum()), 3)) for a in range(3)]
        return np.stack(out, axis=-1)


def _prior_rows(L, n_dip, remanence, grid=None):
    """(R, L) prior rows on the linear coefficients (slices, dipoles, ambient): neighbouring
    slices alike within LAYER_PRIOR, each dipole small within DIPOLE_PRIOR, and the dipoles
    together (nearly exactly) without net moment and without first moment along u and v:
    they describe non-uniformity only, never a shift of the magnetic centre or a change
    of strength, which belong to the pose and the remanence."""
    k = L - 3 - n_dip
    rows = []
    for j in range(k - 1):
        r = np.zeros(L)
        r[j], r[j + 1] = 1.0, -1.0
        rows.append(r / (LAYER_PRIOR * remanence))
    for j in range(n_dip):
        r = np.zeros(L)
        r[k + j] = 1.0 / (DIPOLE_PRIOR * remanence)
        rows.append(r)
    if n_dip and grid is not None:
        for weights in (np.ones(n_dip), grid[:, 0] / np.abs(grid[:, 0]).max(), grid[:, 1] / np.abs(grid[:, 1]).max()):
            r = np.zeros(L)
            r[k:k + n_dip] = weights * 1e3 / (DIPOLE_PRIOR * remanence)
            rows.append(r)
    return np.array(rows).reshape(-1, L)


def _solve_linear(A, y, w, n_dip, remanence, grid=None):
    """Weighted least squares of y ~ A @ c with the priors of :func:`_prior_rows`."""
    Aw = (A * w[None, :, None]).reshape(-1, A.shape[-1])
    yw = (y * w).ravel()
    P = _prior_rows(A.shape[-1], n_dip, remanence, grid)
    if len(P):
        Aw, yw = np.vstack([Aw, P]), np.r_[yw, np.zeros(len(P))]
    scale = np.maximum(np.linalg.norm(Aw, axis=0), 1e-30)
    c, *_ = np.linalg.lstsq(Aw / scale, yw, rcond=None)
    return c / scale


def fit_candidate(prob: _Problem, n_layers: int, with_dipoles: bool, theta0, origin, train, test=None,
                  face=None):
    """Variable projection: the pose and latency by nonlinear least squares, the slices,
    dipoles and ambient field solved linearly at every pose. ``face``: (height, sd) m of
    the touched face above ``origin`` along the sticker's normal, held as a measurement of
    the pose's normal coordinate. Returns a dict."""
    dip = dipole_grid(prob.spec) if with_dipoles else None
    n_dip = 0 if dip is None else len(dip)
    br0 = prob.spec.remanence
    y, w = prob.meas[train], prob.w
    pin = _face_row(face, FACE_HOLD)

    def resid(th):
        A = prob.basis(th, origin, n_layers, dip, train)
        c = _solve_linear(A, y, w, n_dip, br0, dip)
        r = ((A @ c - y) * w).ravel()
        return r if pin is None else np.r_[r, pin[0] @ th - pin[1]]

    lo = np.r_[-5, -5, -5, -0.1, -0.1, -20.0]
    hi = np.r_[5, 5, 5, 0.1, 0.1, 80.0]
    r = least_squares(resid, np.clip(theta0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), diff_step=1e-4,
                      x_scale=np.array([0.1, 0.1, 0.1, 0.003, 0.003, 2.0]), max_nfev=60)
    A = prob.basis(r.x, origin, n_layers, dip, train)
    c = _solve_linear(A, y, w, n_dip, br0, dip)
    jac = r.jac if pin is None else r.jac[:-1]  # the data's rows; the touch's is `pin`
    out = {"theta": r.x, "coef": c, "n_layers": n_layers, "dipoles": dip, "A": A, "jac_theta": jac, "mask": train,
           "face_row": _face_row(face),  # at the touch's own sd: for the uncertainty
           "rms": float(np.sqrt(np.mean((A @ c - y) ** 2))),
           "signal_rms": float(np.sqrt(np.mean((A[..., :-3] @ c[:-3]) ** 2)))}
    if test is not None:
        At = prob.basis(r.x, origin, n_layers, dip, test)
        # the ambient field drifts and each pass has its own arm error: refit only those
        yt = prob.meas[test] - At[..., :-3] @ c[:-3]
        amb = np.median(yt, axis=0)
        out["test_rms"] = float(np.sqrt(np.mean((yt - amb) ** 2)))
    return out


def _face_row(face, hold: float | None = None):
    """The touch as one residual row on the pose (centre in F, mm; tilts; latency):
    (row (6,), target), so that ``row @ theta - target`` is in sds (of ``hold`` m if given,
    else of the touch's own sd); None without a touch."""
    if face is None:
        return None
    height, sd = face
    sd = sd if hold is None else hold
    row = np.zeros(6)
    row[2] = MM / sd
    return row, height / sd


def _uncertainty(prob, f):
    """sd of the linear coefficients from the full Jacobian (pose by finite differences)."""
    A, w = f["A"], prob.w
    Aw = (A * w[None, :, None]).reshape(-1, A.shape[-1])
    J = np.hstack([f["jac_theta"], Aw])
    n_dip = 0 if f["dipoles"] is None else len(f["dipoles"])
    P = _prior_rows(A.shape[-1], n_dip, prob.spec.remanence, f["dipoles"])
    if len(P):
        J = np.vstack([J, np.hstack([np.zeros((len(P), 6)), P])])
    if f["face_row"] is not None:
        J = np.vstack([J, np.r_[f["face_row"][0], np.zeros(A.shape[-1])]])
    res = ((A @ f["coef"] - prob.meas[f["mask"]]) * w).ravel()
    norm_rms = float(np.sqrt(np.mean(res**2)))
    cov = np.linalg.pinv(J.T @ J) * max(norm_rms**2, 1.0)
    return cov[6:, 6:], norm_rms


#: lateral start offsets (u, v) of the registration's extra ordinary localizations, m, at
#: the first localization's standoff
VIEW_STARTS = ((6 * MM, -6 * MM), (-6 * MM, 6 * MM))


def register_sticker(arm, mag, name: str, spec: StickerSpec, geometry: FingertipGeometry | None = None,
                     latency: float = 0.0, progress=None, max_shift: float = 0.3 * MM,
                     views=VIEW_STARTS, touch: bool | None = None,
                     sensor_settings="quiet") -> RegisteredSticker:
    """The whole procedure: localize, record the raster, touch the face, choose and fit
    the personal model.

    Args:
        spec: the sticker as its user knows it (shape, sizes, nominal remanence, face normal).
        geometry: the fingertip calibration's geometry (nominal if None).
        latency: believed sensor latency, s (a starting value; the fit refines it).
        max_shift: largest accepted shift between the first pass and its repeat, m.
        views: start offsets (u, v) m of the extra ordinary localizations after the raster;
            with the first one, they measure the strength identification will see
            (``seen_remanence``). Empty: not measured.
        touch: press the pad onto the face to fix its height (`calibrate.touch`); None:
            for a disc (the only shape whose compression the simulation models).
        sensor_settings: the chip's settings for the touch's slow presses (see
            `calibrate.quiet.quiet_sensor`; "quiet" by default, switched back after).
    Raises:
        CalibrationError when the data cannot support a registration; nothing is written.
    """
    if spec.shape == "ring" and spec.magnetization == "radial":
        raise CalibrationError("registration supports discs, axial rings and rectangles, not a ring around a "
                               "tube (radial magnetization)")
    geometry = geometry or FingertipGeometry()
    t0 = arm.now()
    start = arm.pose().position.copy()
    first = ModelLocalizer(geometry=geometry, latency=latency)
    loc = first.localize(arm, mag, spec)
    if not loc.ok:
        raise CalibrationError(f"registration needs the sticker localized first: {loc.status}, {loc.reason}")
    scans = record(arm, mag, spec, loc.center, latency=latency, progress=progress)
    view_scans = [list(loc.scans)]
    u, v, n = spec.frame.T
    height = max((start - loc.center) @ n, 5 * MM)
    for du, dv in views:
        move_in_steps(arm, loc.center + n * height + u * du + v * dv, 0.04)
        other = ModelLocalizer(geometry=geometry, latency=latency).localize(arm, mag, spec)
        if other.ok:
            view_scans.append(list(other.scans))
    face = None
    if touch is None:
        touch = spec.shape == "disc"
    if touch:
        with quiet_sensor(mag, sensor_settings):
            br = loc.extras.get("remanence_uT")
            ft = touch_face(arm, mag, spec, loc.center, geometry, remanence=None if br is None else br * UT)
        face = (ft.height, ft.sd)
    motion = arm.now() - t0
    reg = fit_registration(scans, name, spec, loc.center, geometry, motion, max_shift, face=face)
    if views:
        from .identify import seen_strength

        seen = [seen_strength(vs, spec, reg, geometry, latency) for vs in view_scans]
        seen = [x for x in seen if x is not None]
        if len(seen) >= 2:
            reg.seen_remanence = float(np.mean(seen))
            reg.seen_remanence_sd = float(np.std(seen, ddof=1))
    return reg


def fit_registration(scans, name, spec, center0, geometry, motion_time=0.0, max_shift=0.3 * MM, face=None):
    """Choose the personal model by held-out passes, fit it to all passes, check it.
    ``face``: (height, sd) m of the touched face above ``center0`` along the normal, or None."""
    prob = _Problem(scans, spec, geometry)
    n_pass = len(prob.sizes)
    main = prob.pass_id < n_pass - 1
    repeat = prob.pass_id == n_pass - 1
    peak = np.max(np.abs(prob.meas[main] - np.median(prob.meas[main], axis=0)) * prob.w)
    if peak < 30.0:
        raise CalibrationError(f"too little signal for a registration (peak {peak:.0f} noise sds, need 30): "
                               "is the sticker there, and strong enough?")
    origin = np.asarray(center0, float)
    theta0 = np.zeros(6)
    # held-out: passes alternate between two folds (each fold has both standoffs)
    fold = (prob.pass_id % 2 == 0)
    held = {}
    for cname, k, dip in CANDIDATES:
        tr = [fit_candidate(prob, k, dip, theta0, origin, main & fold, main & ~fold, face),
              fit_candidate(prob, k, dip, theta0, origin, main & ~fold, main & fold, face)]
        held[cname] = float(np.sqrt(np.mean([t["test_rms"] ** 2 for t in tr])))
        if not all(_physical(t) for t in tr):
            held[cname] = float("inf")  # slices the field cannot tell from a shifted face
    # With the face touched the slices are what the touch measures (the held-out field
    # cannot tell them from a shifted face, which the touch now forbids): sliced
    # candidates only, unless none of them is physical. The uniform one always is.
    pool = [c for c in CANDIDATES if c[1] >= 2 and np.isfinite(held[c[0]])] if face is not None else []
    pool = pool or list(CANDIDATES)
    best = min(held[c[0]] for c in pool)
    chosen = next(c for c in pool if held[c[0]] <= (1 + SELECT_MARGIN) * best)
    f = fit_candidate(prob, chosen[1], chosen[2], theta0, origin, main, face=face)
    if not _physical(f):
        chosen = CANDIDATES[0]
        f = fit_candidate(prob, 1, False, theta0, origin, main, face=face)
    cov, norm_rms = _uncertainty(prob, f)
    k = f["n_layers"]
    br_k = f["coef"][:k]
    br = float(br_k.mean())
    sd_k = np.sqrt(np.clip(np.diag(cov)[:k], 0, None))
    br_sd = float(np.sqrt(np.clip(np.ones(k) @ cov[:k, :k] @ np.ones(k), 0, None)) / k)
    if not (0.3 * spec.remanence < br < 3.0 * spec.remanence):
        raise CalibrationError(f"the fitted remanence {br / UT:.0f} uT is not within 0.3x to 3x the nominal "
                               f"{spec.remanence / UT:.0f} uT: wrong sticker, or upside down?")
    if f["rms"] > 0.03 * f["signal_rms"] and norm_rms > 4.0:
        raise CalibrationError(f"the fit does not explain the data (residual {f['rms'] / UT:.1f} uT RMS, "
                               f"{100 * f['rms'] / f['signal_rms']:.1f} % of the signal): did the sticker move, "
                               "or is something magnetic nearby? Nothing was written")
    shift = _repeat_shift(prob, f, origin, repeat)
    if shift > max_shift:
        raise CalibrationError(f"the sticker moved during the registration: the repeated first pass is "
                               f"{shift / MM:.2f} mm off the first (allowed {max_shift / MM:.2f} mm). Fix it "
                               "in place and register again; nothing was written")
    dip = f["dipoles"] if f["dipoles"] is not None else np.zeros((0, 3))
    moments = f["coef"][k:k + len(dip)] / br
    return RegisteredSticker(name, spec.shape, {kk: getattr(spec, kk) for kk in SIZE_KEYS[spec.shape]},
                             spec.thickness, br, br_sd, br_k / br, sd_k / br, dip, moments, chosen[0], held,
                             f["rms"], f["signal_rms"], motion_time,
                             face_sd=None if face is None else float(face[1]))


def _physical(f) -> bool:
    """Are the fitted slices a sticker's (each within 0.2x to 1.8x of their mean)?"""
    br = f["coef"][: f["n_layers"]]
    rel = br / br.mean()
    return bool(br.mean() > 0 and np.all((rel > 0.2) & (rel < 1.8)))


def _repeat_shift(prob, f, origin, repeat) -> float:
    """How far (m) the repeated first pass is from the fitted model: fit its own position."""
    dip, k = f["dipoles"], f["n_layers"]
    n_dip = 0 if dip is None else len(dip)
    coef = f["coef"]
    y = prob.meas[repeat]

    def resid(dx):
        th = f["theta"].copy()
        th[0:3] += dx
        A = prob.basis(th, origin, k, dip, repeat)
        pred = A[..., :-3] @ coef[:-3]
        amb = np.median(y - pred, axis=0)
        return ((pred + amb - y) * prob.w).ravel()

    r = least_squares(resid, np.zeros(3), diff_step=1e-3, x_scale=0.1, max_nfev=40)
    del n_dip
    return float(np.linalg.norm(r.x) * MM)
