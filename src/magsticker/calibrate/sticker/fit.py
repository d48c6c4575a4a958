"""The registration's fit: which personal model a sticker gets, and its figures.

Every candidate (`CANDIDATES`: slices through the thickness, in-plane dipoles, a smooth
particle-density field) is fitted by variable projection (the pose and latency
nonlinearly, the linear terms and ambient at every pose; each sample weighted by its noise
and a model error proportional to its field) on half of the passes and scored
on the other half; the simplest within ``SELECT_MARGIN`` of the best held-out residual
wins, unphysical slices refused. The density field is what moves a sticker's magnetic
centre off its face centre; its prior keeps it to what a moulded sticker has. With the
face touched, the fit holds it there and only sliced candidates with the density compete.
`fit_registration` returns a `RegisteredSticker` or raises `CalibrationError`. Lengths m,
field T. Why so: docs/notes/design-calibrate.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from ...errors import CalibrationError
from ...localize.common import noise_sd
from ...localize.model.field import dipole_unit, layer_unit, tilted_frame
from ...localize.scan import Scan
from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM, MU0, UT
from ..localizer import bins, stack_bins
from ..registered import SIZE_KEYS, RegisteredSticker
from ..touch import FaceTouch


class ModelCandidate(NamedTuple):
    """A candidate personal model: its ``name``, its ``layers`` (slices through the
    thickness), whether it has in-plane ``dipoles`` and an in-plane particle-
    density field (which moves its magnetic centre off its face centre)."""

    name: str
    layers: int
    dipoles: bool
    density: bool = False


CANDIDATES = (ModelCandidate("uniform", 1, False), ModelCandidate("layers-2", 2, False),
              ModelCandidate("layers-3", 3, False), ModelCandidate("dipoles", 1, True),
              ModelCandidate("layers-2+dipoles", 2, True), ModelCandidate("layers-2+density", 2, False, True),
              ModelCandidate("layers-3+density", 3, False, True))
#: prior sd of the difference of neighbouring slices' remanence, as a fraction of the
#: nominal (the field barely tells a gradient through 2 mm from a shift of the face)
LAYER_PRIOR = 0.3
#: prior sd of one refinement dipole, as a fraction of the sticker's moment (ridge)
DIPOLE_PRIOR = 0.02
#: prior of a moulded sticker's in-plane particle density: its sd as a fraction of the
#: mean, and its correlation length, m (a smooth random field)
DENSITY_SD = 0.05
DENSITY_LENGTH = 6 * MM
#: relative sd of the model's own error of a sample's field (what clumps, a dome or a
#: moulded size leave), added to the noise in each row's weight
MODEL_REL = 0.05
#: grid step of the cells that carry the density field, m
DENSITY_STEP = 2.5 * MM
#: a richer candidate is kept only if its held-out residual beats every simpler one's by this fraction
SELECT_MARGIN = 0.02
#: how tightly the fit holds the face at the touch's height, m (not the touch's own sd,
#: which goes into the slices' uncertainty; see the design note)
FACE_HOLD = 0.002 * MM
#: the pose's parameters: centre in the sticker frame (mm, 3), tilt about u and v (rad, 2),
#: latency (ms); bounds and scales of its fit
POSE_LO = np.r_[-5, -5, -5, -0.1, -0.1, -20.0]
POSE_HI = np.r_[5, 5, 5, 0.1, 0.1, 80.0]
POSE_SCALE = np.array([0.1, 0.1, 0.1, 0.003, 0.003, 2.0])


def dipole_grid(spec: StickerSpec) -> np.ndarray:
    """Fixed positions (M, 3) m of the refinement dipoles, mid-depth, inside the footprint."""
    z = -spec.thickness / 2
    if spec.shape == "rect":
        a, b = np.meshgrid([-spec.length / 3, 0.0, spec.length / 3], [-spec.width / 4, spec.width / 4])
        return np.column_stack([a.ravel(), b.ravel(), np.full(a.size, z)])
    r = 0.6 * spec.radius if spec.shape == "disc" else 0.5 * (spec.inner_radius + spec.outer_radius)
    phi = np.arange(6) * np.pi / 3
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(6, z)])


class DensityCells(NamedTuple):
    """The cells of the in-plane particle-density field: ``positions`` (G, 3) m, mid-depth
    inside the footprint, each carrying ``fraction`` of the sticker's volume, and the prior's
    ``whiten`` (G, G): rows that turn the cells' relative densities into independent unit
    normal deviates (a smooth random field of ``DENSITY_SD`` and ``DENSITY_LENGTH``)."""

    positions: np.ndarray
    fraction: float
    whiten: np.ndarray


def density_cells(spec: StickerSpec) -> DensityCells:
    """The density cells of ``spec`` (a grid of ``DENSITY_STEP`` inside the footprint)."""
    if spec.shape == "rect":
        hu, hv = spec.length / 2, spec.width / 2
    else:
        hu = hv = spec.radius if spec.shape == "disc" else spec.outer_radius
    gu = np.arange(-hu + DENSITY_STEP / 2, hu, DENSITY_STEP)
    gv = np.arange(-hv + DENSITY_STEP / 2, hv, DENSITY_STEP)
    a, b = (x.ravel() for x in np.meshgrid(gu - gu.mean(), gv - gv.mean()))
    r = np.hypot(a, b)
    keep = (r <= spec.radius if spec.shape == "disc" else (r <= spec.outer_radius) & (r >= spec.inner_radius)
            if spec.shape == "ring" else np.ones(a.size, bool))
    pos = np.column_stack([a[keep], b[keep], np.full(int(keep.sum()), -spec.thickness / 2)])
    d2 = np.sum((pos[:, None, :2] - pos[None, :, :2]) ** 2, axis=-1)
    K = DENSITY_SD**2 * np.exp(-d2 / (2 * DENSITY_LENGTH**2)) + (1e-3 * DENSITY_SD) ** 2 * np.eye(len(pos))
    return DensityCells(pos, 1.0 / len(pos), np.linalg.inv(np.linalg.cholesky(K)))


def cell_columns(spec: StickerSpec, local: np.ndarray, cells: DensityCells) -> list[np.ndarray]:
    """B (N, 3) in the sticker frame of each cell magnetized at 1 T along n (a point dipole
    of its share of the volume), at ``local`` (N, 3) m relative to the face centre."""
    r = local[:, None, :] - cells.positions[None, :, :]
    d = np.linalg.norm(r, axis=-1)
    m = cells.fraction * spec.volume / MU0
    b = MU0 / (4 * np.pi) * m * (3 * r * (r[..., 2] / d**5)[..., None] - np.array([0.0, 0.0, 1.0]) / d[..., None] ** 3)
    return list(np.moveaxis(b, 1, 0))


class _Problem:
    """The scans as arrays, and the field basis of a candidate model at a pose."""

    def __init__(self, scans: list[Scan], spec: StickerSpec, geometry: FingertipGeometry, bin_size: int = 2):
        data = [bins(s.valid(), bin_size) for s in scans]
        self.spec, self.F = spec, spec.frame
        self.sizes = [len(d.t) for d in data]
        self.pass_id = np.concatenate([np.full(n, i) for i, n in enumerate(self.sizes)])
        rows = stack_bins(data, geometry)
        self.pad, self.vel, self.meas, self.rot, self.off = rows.pad, rows.vel, rows.meas, rows.rot, rows.off
        sigma = noise_sd(np.concatenate([s.field for s in scans]))
        self.noise = sigma / np.sqrt(bin_size)  #: (3,) sd of a row's noise, T
        signal = np.linalg.norm(self.meas - np.median(self.meas, axis=0), axis=1, keepdims=True)
        #: (N, 3) weight of each row: its noise and the model's error, ``MODEL_REL`` of its field
        self.w = 1.0 / np.sqrt(self.noise**2 + (MODEL_REL * signal) ** 2)

    def basis(self, theta: np.ndarray, origin: np.ndarray, n_layers: int, dipoles: np.ndarray | None,
              mask: np.ndarray, cells: DensityCells | None = None) -> np.ndarray:
        """(N, 3, L) chip-frame fields of each linear term (slices, dipoles, density cells,
        ambient) at pose ``theta`` = (centre in F, mm (3); tilt about u, v, rad (2);
        latency, ms)."""
        c = origin + self.F @ (theta[0:3] * MM)
        frame = tilted_frame(self.F, theta[3], theta[4])
        pts = self.pad[mask] - self.vel[mask] * theta[5] * 1e-3 + self.off[mask]
        local = np.ascontiguousarray((pts - c) @ frame)
        cols = [layer_unit(self.spec, local, k, n_layers) for k in range(n_layers)]
        if dipoles is not None:
            cols += [dipole_unit(self.spec, local, dipoles[j:j + 1], np.ones(1)) for j in range(len(dipoles))]
        if cells is not None:
            cols += cell_columns(self.spec, local, cells)
        rot = self.rot[mask]
        out = [np.einsum("nj,nji->ni", b @ frame.T, rot) for b in cols]
        out += [np.broadcast_to(np.eye(3)[a] * UT, (int(mask.sum()), 3)) for a in range(3)]
        return np.stack(out, axis=-1)


def _prior_rows(L: int, n_dip: int, remanence: float, grid: np.ndarray | None = None,
                cells: DensityCells | None = None) -> np.ndarray:
    """(R, L) prior rows on the linear coefficients (slices, dipoles, density cells,
    ambient): neighbouring slices alike within LAYER_PRIOR, each dipole small within
    DIPOLE_PRIOR, and the dipoles together (nearly exactly) without net moment and without
    first moment along u and v: they describe non-uniformity only, never a change of
    strength. The density cells follow their smooth prior and (nearly exactly) sum to
    zero; their first moment is the magnetic centre's offset from the face centre
    (without them, the pose takes it)."""
    n_cell = 0 if cells is None else len(cells.positions)
    k = L - 3 - n_dip - n_cell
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
    if cells is not None:
        block = np.zeros((n_cell + 1, L))
        block[:n_cell, k + n_dip:k + n_dip + n_cell] = cells.whiten / remanence
        block[n_cell, k + n_dip:k + n_dip + n_cell] = 1e3 / (DENSITY_SD * remanence)
        rows += list(block)
    return np.array(rows).reshape(-1, L)


def _solve_linear(A: np.ndarray, y: np.ndarray, w: np.ndarray, n_dip: int, remanence: float,
                  grid: np.ndarray | None = None, cells: DensityCells | None = None) -> np.ndarray:
    """Weighted least squares of y ~ A @ c with the priors of `_prior_rows`, by the normal
    equations of the column-scaled system (an SVD only if they are singular)."""
    Aw = (A * w[..., None]).reshape(-1, A.shape[-1])
    yw = (y * w).ravel()
    P = _prior_rows(A.shape[-1], n_dip, remanence, grid, cells)
    scale = np.maximum(np.sqrt(np.sum(Aw**2, axis=0) + np.sum(P**2, axis=0)), 1e-30)
    As, Ps = Aw / scale, P / scale
    G = As.T @ As + Ps.T @ Ps
    try:
        c = np.linalg.solve(G, As.T @ yw)
    except np.linalg.LinAlgError:
        full = np.vstack([As, Ps])
        c, *_ = np.linalg.lstsq(full, np.r_[yw, np.zeros(len(P))], rcond=None)
    return c / scale


class _FaceRow(NamedTuple):
    """The touch as one residual row on the pose: ``row @ theta - target``, in sds."""

    row: np.ndarray
    target: float


def _face_row(face: FaceTouch | None, hold: float | None = None) -> _FaceRow | None:
    """The touch's row, in sds of ``hold`` m if given, else of the touch's own sd; None without a touch."""
    if face is None:
        return None
    sd = face.sd if hold is None else hold
    row = np.zeros(6)
    row[2] = MM / sd
    return _FaceRow(row, face.height / sd)


@dataclass
class CandidateFit:
    """One candidate fitted: the pose ``theta`` (6,), the linear coefficients ``coef``
    (slices T, dipoles T, ambient uT), ``n_layers``, the ``dipoles`` grid (M, 3) m or None,
    the basis ``A`` and the pose's Jacobian ``jac_theta`` at the fit, the passes' ``mask``,
    the touch's row at its own sd ``face_row`` (for the uncertainty), the residual ``rms`` T,
    the sticker's own field ``signal_rms`` T, ``test_rms`` T on held-out passes (or None),
    and the ``cells`` of the density field (or None; their coefficients follow the dipoles')."""

    theta: np.ndarray
    coef: np.ndarray
    n_layers: int
    dipoles: np.ndarray | None
    A: np.ndarray
    jac_theta: np.ndarray
    mask: np.ndarray
    face_row: _FaceRow | None
    rms: float
    signal_rms: float
    test_rms: float | None = None
    cells: DensityCells | None = None


def fit_candidate(prob: _Problem, cand: ModelCandidate, theta0: np.ndarray, origin: np.ndarray,
                  train: np.ndarray, test: np.ndarray | None = None, face: FaceTouch | None = None) -> CandidateFit:
    """Variable projection of candidate ``cand`` on the ``train`` rows: the pose and latency
    by nonlinear least squares from ``theta0``, the slices, dipoles, density cells and ambient
    field solved linearly at every pose; ``face``: the touched face above ``origin`` (m)
    along the normal, held as a measurement of the pose's normal coordinate; scored on the
    ``test`` rows if given."""
    n_layers = cand.layers
    dip = dipole_grid(prob.spec) if cand.dipoles else None
    cells = density_cells(prob.spec) if cand.density else None
    n_dip = 0 if dip is None else len(dip)
    br0 = prob.spec.remanence
    y, w = prob.meas[train], prob.w[train]
    pin = _face_row(face, FACE_HOLD)

    def resid(th: np.ndarray) -> np.ndarray:
        A = prob.basis(th, origin, n_layers, dip, train, cells)
        c = _solve_linear(A, y, w, n_dip, br0, dip, cells)
        r = ((A @ c - y) * w).ravel()
        return r if pin is None else np.r_[r, pin.row @ th - pin.target]

    r = least_squares(resid, np.clip(theta0, POSE_LO + 1e-9, POSE_HI - 1e-9), bounds=(POSE_LO, POSE_HI),
                      diff_step=1e-4, x_scale=POSE_SCALE, max_nfev=60)
    A = prob.basis(r.x, origin, n_layers, dip, train, cells)
    c = _solve_linear(A, y, w, n_dip, br0, dip, cells)
    jac = r.jac if pin is None else r.jac[:-1]  # the data's rows; the touch's is `pin`
    out = CandidateFit(r.x, c, n_layers, dip, A, jac, train, _face_row(face),
                       float(np.sqrt(np.mean((A @ c - y) ** 2))), float(np.sqrt(np.mean((A[..., :-3] @ c[:-3]) ** 2))),
                       cells=cells)
    if test is not None:
        At = prob.basis(r.x, origin, n_layers, dip, test, cells)
        # the ambient field drifts and each pass has its own arm error: refit only those
        yt = prob.meas[test] - At[..., :-3] @ c[:-3]
        amb = np.median(yt, axis=0)
        out.test_rms = float(np.sqrt(np.mean((yt - amb) ** 2)))
    return out


def _uncertainty(prob: _Problem, f: CandidateFit) -> tuple[np.ndarray, float]:
    """Covariance of the linear coefficients from the full Jacobian (the pose's by finite
    differences), and the residual in noise sds."""
    A, w = f.A, prob.w[f.mask]
    Aw = (A * w[..., None]).reshape(-1, A.shape[-1])
    J = np.hstack([f.jac_theta, Aw])
    n_dip = 0 if f.dipoles is None else len(f.dipoles)
    P = _prior_rows(A.shape[-1], n_dip, prob.spec.remanence, f.dipoles, f.cells)
    if len(P):
        J = np.vstack([J, np.hstack([np.zeros((len(P), 6)), P])])
    if f.face_row is not None:
        J = np.vstack([J, np.r_[f.face_row.row, np.zeros(A.shape[-1])]])
    res = ((A @ f.coef - prob.meas[f.mask]) * w).ravel()
    norm_rms = float(np.sqrt(np.mean(res**2)))
    cov = np.linalg.pinv(J.T @ J) * max(norm_rms**2, 1.0)
    return cov[6:, 6:], norm_rms


def _physical(f: CandidateFit) -> bool:
    """Are the fitted slices a sticker's (each within 0.2x to 1.8x of their mean)?"""
    br = f.coef[: f.n_layers]
    rel = br / br.mean()
    return bool(br.mean() > 0 and np.all((rel > 0.2) & (rel < 1.8)))


def _pass_shift(prob: _Problem, f: CandidateFit, origin: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(3,) mm: the shift of the fitted model that best explains one pass's ``rows`` alone."""
    y = prob.meas[rows]

    def resid(dx: np.ndarray) -> np.ndarray:
        th = f.theta.copy()
        th[0:3] += dx
        A = prob.basis(th, origin, f.n_layers, f.dipoles, rows, f.cells)
        pred = A[..., :-3] @ f.coef[:-3]
        amb = np.median(y - pred, axis=0)
        return ((pred + amb - y) * prob.w[rows]).ravel()

    return least_squares(resid, np.zeros(3), diff_step=1e-3, x_scale=0.1, max_nfev=40).x


def _repeat_shift(prob: _Problem, f: CandidateFit, origin: np.ndarray, repeat: np.ndarray) -> float:
    """How far (m) the repeated first pass is from the first: each pass's own shift of the
    fitted model, differenced (what the model misses along that line is the same in both)."""
    first = _pass_shift(prob, f, origin, prob.pass_id == 0)
    return float(np.linalg.norm(_pass_shift(prob, f, origin, repeat) - first) * MM)


def fit_registration(scans: list[Scan], name: str, spec: StickerSpec, center0: np.ndarray,
                     geometry: FingertipGeometry, motion_time: float = 0.0, max_shift: float = 0.3 * MM,
                     face: FaceTouch | None = None) -> RegisteredSticker:
    """Choose the personal model by held-out passes, fit it to all passes but the last (a
    repeat of the first), check it. ``center0`` (3,) m: the localized face, where the fit
    starts; ``motion_time`` s: recorded in the result; ``max_shift`` m: the largest accepted
    shift of the repeated pass; ``face``: the touched face above ``center0``, or None.
    Raises `CalibrationError` for too little signal, a remanence far off the nominal, a fit
    that does not explain the data, or a sticker that moved."""
    prob = _Problem(scans, spec, geometry)
    n_pass = len(prob.sizes)
    main = prob.pass_id < n_pass - 1
    repeat = prob.pass_id == n_pass - 1
    peak = np.max(np.abs(prob.meas[main] - np.median(prob.meas[main], axis=0)) / prob.noise)
    if peak < 30.0:
        raise CalibrationError(f"too little signal for a registration (peak {peak:.0f} noise sds, need 30): "
                               "is the sticker there, and strong enough?")
    origin = np.asarray(center0, float)
    theta0 = np.zeros(6)
    held = _held_out(prob, theta0, origin, main, face)
    chosen, f = _chosen_fit(prob, held, theta0, origin, main, face)
    cov, norm_rms = _uncertainty(prob, f)
    k = f.n_layers
    br_k = f.coef[:k]
    br = float(br_k.mean())
    sd_k = np.sqrt(np.clip(np.diag(cov)[:k], 0, None))
    br_sd = float(np.sqrt(np.clip(np.ones(k) @ cov[:k, :k] @ np.ones(k), 0, None)) / k)
    _check(f, spec, br, norm_rms)
    shift = _repeat_shift(prob, f, origin, repeat)
    if shift > max_shift:
        raise CalibrationError(f"the sticker moved during the registration: the repeated first pass is "
                               f"{shift / MM:.2f} mm off the first (allowed {max_shift / MM:.2f} mm). Fix it "
                               "in place and register again; nothing was written")
    dip, moments = _dipoles(f, br)
    return RegisteredSticker(name, spec.shape, {kk: getattr(spec, kk) for kk in SIZE_KEYS[spec.shape]},
                             spec.thickness, br, br_sd, br_k / br, sd_k / br, dip, moments, chosen.name, held,
                             f.rms, f.signal_rms, motion_time, face_sd=None if face is None else float(face.sd))


def _held_out(prob: _Problem, theta0: np.ndarray, origin: np.ndarray, main: np.ndarray,
              face: FaceTouch | None) -> dict[str, float]:
    """Each candidate's held-out residual RMS (T): passes alternate between two folds (each
    with both standoffs), fitted on one and scored on the other, both ways; infinite when
    either fit's slices are unphysical (the field cannot tell them from a shifted face)."""
    fold = (prob.pass_id % 2 == 0)
    held = {}
    for cand in CANDIDATES:
        tr = [fit_candidate(prob, cand, theta0, origin, main & fold, main & ~fold, face),
              fit_candidate(prob, cand, theta0, origin, main & ~fold, main & fold, face)]
        held[cand.name] = float(np.sqrt(np.mean([t.test_rms ** 2 for t in tr if t.test_rms is not None])))
        if not all(_physical(t) for t in tr):
            held[cand.name] = float("inf")
    return held


def _chosen_fit(prob: _Problem, held: dict[str, float], theta0: np.ndarray, origin: np.ndarray,
                main: np.ndarray, face: FaceTouch | None) -> tuple[ModelCandidate, CandidateFit]:
    """The simplest candidate within ``SELECT_MARGIN`` of the best held-out residual, fitted
    to every main pass (the uniform one if its slices come out unphysical). With the face
    touched the slices and the density field are what is left to fit: sliced candidates
    with the density field only (its prior shrinks it to uniform where the data do not
    tell), unless none of them is physical (the uniform one always is)."""
    pool = ([c for c in CANDIDATES if c.layers >= 2 and c.density and np.isfinite(held[c.name])]
            if face is not None else [])
    pool = pool or list(CANDIDATES)
    best = min(held[c.name] for c in pool)
    chosen = next(c for c in pool if held[c.name] <= (1 + SELECT_MARGIN) * best)
    f = fit_candidate(prob, chosen, theta0, origin, main, face=face)
    if not _physical(f):
        chosen = CANDIDATES[0]
        f = fit_candidate(prob, chosen, theta0, origin, main, face=face)
    return chosen, f


def _dipoles(f: CandidateFit, br: float) -> tuple[np.ndarray, np.ndarray]:
    """The fit's point dipoles as the profile stores them: positions (M, 3) m and moments
    (M,) as fractions of the whole moment, the refinement dipoles' then the density cells'."""
    k = f.n_layers
    dip = f.dipoles if f.dipoles is not None else np.zeros((0, 3))
    moments = f.coef[k:k + len(dip)] / br
    if f.cells is None:
        return dip, moments
    g = f.coef[k + len(dip):k + len(dip) + len(f.cells.positions)] / br * f.cells.fraction
    return np.vstack([dip, f.cells.positions]), np.r_[moments, g]


def _check(f: CandidateFit, spec: StickerSpec, br: float, norm_rms: float) -> None:
    """Refuse a remanence far off the nominal, or a fit that does not explain the data."""
    if not (0.3 * spec.remanence < br < 3.0 * spec.remanence):
        raise CalibrationError(f"the fitted remanence {br / UT:.0f} uT is not within 0.3x to 3x the nominal "
                               f"{spec.remanence / UT:.0f} uT: wrong sticker, or upside down?")
    if f.rms > 0.03 * f.signal_rms and norm_rms > 4.0:
        raise CalibrationError(f"the fit does not explain the data (residual {f.rms / UT:.1f} uT RMS, "
                               f"{100 * f.rms / f.signal_rms:.1f} % of the signal): did the sticker move, "
                               "or is something magnetic nearby? Nothing was written")
