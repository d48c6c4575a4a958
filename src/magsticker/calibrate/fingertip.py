"""Fingertip calibration: where the chip really sits in the fingertip (issue 8).

Nobody knows exactly where the MLX90393 sits in a 3D-printed fingertip: a few tenths of
a millimetre and a degree or two off (print and solder tolerances). No fit of a single
orientation can tell: a chip offset shifts every estimate the same way. But the offset
turns with the wrist and the sticker does not. So: localize one sticker, then record a
short cross of passes over it at several wrist orientations (turned about the approach
axis, and tilted), and fit everything at once: the sticker (position, tilt, remanence),
the chip's offset (3) and rotation (3) in the pad frame, the ambient field in the base
frame (Earth, room) and in the chip frame (the hand's own steel), and the sensor latency.
Turning about the approach axis separates the lateral offset and the chip's rotation from
the sticker; tilting separates the offset along the approach axis from the sticker's
height; the two ambient terms separate because one turns with the chip and one does not.

What limits it is the arm's repeatability (about 0.1 mm per move), not the sensor's
noise: every pass has its own small offset, which the fit carries as nuisance parameters
with that prior (six per pass), so the reported sds include it. The offset along the
approach axis is the weakest (seen only through the tilted passes, at sin(35 deg) of
itself): sd about 0.04 mm. Touching the sticker's face with the contact detector would fix
that axis more directly, but the fast simulated world has no contact between the pad and
a sticker yet (a world change), so it is not done here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..errors import CalibrationError
from ..localize.common import line_scan, noise_sd
from ..localize.field_model import StickerFieldModel, tilted_frame
from ..localize.model import ModelLocalizer, bin_scan
from ..robots.base import Arm
from ..robots.pose import facing_rotation
from ..sensors.base import Magnetometer
from ..sensors.geometry import CHIP_IN_PAD_ROTATION, FingertipGeometry
from ..units import DEG, MM, UT
from ..world.scene import StickerSpec
from . import files

KIND = "fingertip"
#: the arm's repeatability (a move ends within this of its target), m; per axis sd half of it
ARM_REPEATABILITY = 0.1 * MM
#: global parameters of the fit (sticker 6, chip offset 3 and rotation 3, ambient 6,
#: latency 1, gains 6); then 6 pass offsets (mm) per pass
N_FIT = 25


@dataclass
class FingertipCalibration:
    """The chip's pose in the pad frame, as measured.

    Attributes:
        depth: nominal chip depth below the pad surface, m.
        offset: (3,) chip position correction in pad coordinates, m.
        rotation: (3, 3) chip orientation correction (chip frame).
        offset_sd: (3,) m. tilt_sd: (3,) rad (rotation vector components).
        residual_rms: T. motion_time: s of arm motion the calibration took.
    """

    depth: float
    offset: np.ndarray
    rotation: np.ndarray
    offset_sd: np.ndarray
    tilt_sd: np.ndarray
    residual_rms: float
    motion_time: float = 0.0

    def geometry(self) -> FingertipGeometry:
        return FingertipGeometry(self.depth, np.asarray(self.offset), np.asarray(self.rotation))

    @property
    def tilt(self) -> np.ndarray:
        """(3,) rotation vector of the correction, rad."""
        return Rotation.from_matrix(self.rotation).as_rotvec()

    def save(self, path, force: bool = False):
        payload = {"depth_mm": self.depth / MM, "offset_mm": (self.offset / MM).tolist(),
                   "tilt_rotvec_deg": (self.tilt / DEG).tolist(),
                   "offset_sd_mm": (self.offset_sd / MM).tolist(), "tilt_sd_deg": (self.tilt_sd / DEG).tolist(),
                   "residual_rms_uT": self.residual_rms / UT, "motion_time_s": self.motion_time}
        score = float(np.linalg.norm(self.offset_sd) / MM + np.linalg.norm(self.tilt_sd) / DEG * 0.1)
        return files.save(path, KIND, payload, {"score": score}, force=force)

    @classmethod
    def load(cls, path) -> "FingertipCalibration":
        p = files.load(path, KIND)["payload"]
        try:
            depth = float(p["depth_mm"]) * MM
            off = np.array(p["offset_mm"], float) * MM
            rv = np.array(p["tilt_rotvec_deg"], float) * DEG
            osd = np.array(p["offset_sd_mm"], float) * MM
            tsd = np.array(p["tilt_sd_deg"], float) * DEG
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{path}: [payload] is incomplete or malformed ({e})") from None
        if off.shape != (3,) or rv.shape != (3,) or not np.all(np.isfinite(np.r_[off, rv])):
            raise CalibrationError(f"{path}: [payload] offset_mm and tilt_rotvec_deg must be 3 finite numbers")
        if np.linalg.norm(off) > 5 * MM or np.linalg.norm(rv) > 20 * DEG:
            raise CalibrationError(f"{path}: an offset of {np.linalg.norm(off) / MM:.2f} mm or a tilt of "
                                   f"{np.linalg.norm(rv) / DEG:.1f} deg is not a fingertip (max 5 mm, 20 deg)")
        return cls(depth, off, Rotation.from_rotvec(rv).as_matrix(), osd, tsd,
                   float(p.get("residual_rms_uT", 0.0)) * UT, float(p.get("motion_time_s", 0.0)))


def orientations(sticker: StickerSpec, yaws_deg=(0, 90, 180, 270), tilt_deg=35.0,
                 tilt_dirs_deg=(0, 60, 120, 180, 240, 300)) -> list[np.ndarray]:
    """Pad orientations facing the sticker: turned about the approach axis, then tilted by
    ``tilt_deg`` toward several directions. Each pass carries its own random repeatability
    error of the arm (+-0.1 mm): that, not the sensor's noise, limits the calibration. The
    offset along the approach axis is seen only through the tilted passes (it moves the
    chip sideways by sin(tilt) of itself), so they are many and steep: six at 35 deg
    (measured over ten trial seeds on paper-disc: that axis's sd 0.05 -> 0.038 mm against
    four at 25 deg, in 55 s instead of 50 s of arm motion)."""
    base = facing_rotation(sticker.normal)
    out = [base @ Rotation.from_euler("z", y, degrees=True).as_matrix() for y in yaws_deg]
    for d in np.radians(tilt_dirs_deg):
        axis = np.array([np.cos(d), np.sin(d), 0.0])
        out.append(base @ Rotation.from_rotvec(axis * np.radians(tilt_deg)).as_matrix())
    return out


def rotate_in_steps(arm: Arm, rotation: np.ndarray, speed: float, max_angle: float = 25 * DEG) -> None:
    """Turn the pad to ``rotation`` about its own origin, in steps the limits accept."""
    cur = arm.pose()
    rel = Rotation.from_matrix(cur.rotation.T @ rotation)
    n = max(1, int(np.ceil(rel.magnitude() / max_angle)))
    for k in range(1, n + 1):
        step = Rotation.from_rotvec(rel.as_rotvec() * k / n).as_matrix()
        arm.move_to(cur.position, speed=speed, rotation=cur.rotation @ step)


def record(arm: Arm, mag: Magnetometer, sticker: StickerSpec, center: np.ndarray, height: float = 7 * MM,
           pass_length: float = 16 * MM, speed: float = 0.025, rotations=None, progress=None,
           reposition_speed: float = 0.04):
    """Cross passes over ``center`` at each orientation; returns the scans."""
    F = sticker.frame
    u, v, n = F.T
    rotations = orientations(sticker) if rotations is None else rotations
    scans = []
    above = center + n * height
    for i, R in enumerate(rotations):
        arm.move_to(above, speed=reposition_speed)
        rotate_in_steps(arm, R, reposition_speed)
        for d in (u, v):
            scans.append(line_scan(arm, mag, above, d, pass_length, speed, reposition_speed=reposition_speed))
        if progress:
            progress(i + 1, len(rotations))
    rotate_in_steps(arm, facing_rotation(sticker.normal), reposition_speed)
    return scans


def fit(scans, sticker: StickerSpec, depth: float, center0: np.ndarray, bin_size: int = 2,
        arm_repeatability: float = ARM_REPEATABILITY):
    """Joint fit of the sticker, the chip's pose in the pad frame and the ambient fields.

    Each pass also gets its own offset of the pad, changing linearly along the pass from
    the error left by the move before it to its own (the arm's repeatability: prior sd of
    half ``arm_repeatability`` per axis): that error, not the sensor's noise, is what limits
    the calibration, and without it the reported sds were 2 to 4 times too small."""
    F = sticker.frame
    model = StickerFieldModel(sticker)
    data = [bin_scan(s.valid(), bin_size) for s in scans]
    data = [d for d in data if len(d["t"]) >= 2]
    P = len(data)
    repeat_sd = arm_repeatability / 2
    # per sample: its pass and how far along it (0 to 1)
    frac = [(d["t"] - d["t"][0]) / max(d["t"][-1] - d["t"][0], 1e-9) for d in data]
    sigma = noise_sd(np.concatenate([s.field for s in scans]))
    w = 1.0 / (sigma / np.sqrt(bin_size))
    origin = center0
    nominal = np.array([0.0, 0.0, -depth])

    def unpack(x):
        c = origin + F @ (x[0:3] * MM)
        frame = tilted_frame(F, x[3], x[4])
        br = sticker.remanence * np.exp(x[5])
        off = x[6:9] * MM
        rot = Rotation.from_rotvec(x[9:12]).as_matrix()
        return c, frame, br, off, rot, x[12:15] * UT, x[15:18] * UT, x[18] * 1e-3

    def gain(x):
        """The chip's sensitivity: per-axis gains and a symmetric cross-axis part (the
        antisymmetric part of a small cross-axis matrix is a rotation, fitted as such)."""
        g = np.diag(np.exp(x[19:22]))
        g[0, 1] = g[1, 0] = x[22]
        g[0, 2] = g[2, 0] = x[23]
        g[1, 2] = g[2, 1] = x[24]
        return g

    def predict(x):
        c, frame, br, off, rot, earth, hand, tau = unpack(x)
        G = gain(x)
        dl = x[N_FIT:].reshape(P, 2, 3) * MM
        out = []
        for k, d in enumerate(data):
            R = d["rot"]
            chip_rot = R @ CHIP_IN_PAD_ROTATION @ rot
            shift = ((1 - frac[k])[:, None] * dl[k, 0] + frac[k][:, None] * dl[k, 1]) @ F.T
            pts = d["pos"] - d["vel"] * tau + R @ (nominal + off) + shift
            b = model.field(pts, c, frame, br) + earth
            out.append((b @ chip_rot + hand) @ G.T)
        return np.concatenate(out)

    meas = np.concatenate([d["field"] for d in data])

    n_meas = meas.size
    pass_of = np.concatenate([np.full(len(d["t"]), k) for k, d in enumerate(data)])
    fr = np.concatenate(frac)

    def resid(x):
        return np.r_[((predict(x) - meas) * w).ravel(), x[N_FIT:] * MM / repeat_sd]

    steps = np.r_[[1e-4] * 3, [1e-5] * 2, 1e-5, [1e-4] * 3, [1e-5] * 3, [1e-3] * 6, 1e-3, [1e-5] * 3, [1e-5] * 3]

    def jac(x):
        """Finite differences for the 25 global parameters; a pass offset moves that pass's
        samples, the same as moving the sticker the other way (columns from the centre's)."""
        f0 = resid(x)[:n_meas]
        J = np.zeros((n_meas + 6 * P, len(x)))
        for i in range(N_FIT):
            xp = x.copy()
            h = steps[i] if xp[i] + steps[i] <= hi[i] else -steps[i]
            xp[i] += h
            J[:n_meas, i] = (resid(xp)[:n_meas] - f0) / h
        Jc = -J[:n_meas, 0:3].reshape(-1, 3, 3)  # d/d(centre) in F, per mm
        for k in range(P):
            m = pass_of == k
            rows = np.flatnonzero(np.repeat(m, 3))
            base = N_FIT + 6 * k
            J[rows, base:base + 3] = (Jc[m] * (1 - fr[m])[:, None, None]).reshape(-1, 3)
            J[rows, base + 3:base + 6] = (Jc[m] * fr[m][:, None, None]).reshape(-1, 3)
        J[n_meas + np.arange(6 * P), N_FIT + np.arange(6 * P)] = MM / repeat_sd
        return J

    x0 = np.zeros(N_FIT + 6 * P)  # the sticker where the localization put it, the chip nominal
    lo = np.r_[[-10] * 3, [-0.2] * 2, np.log(0.3), [-3] * 3, [-0.2] * 3, [-2000] * 6, -20, [-0.2] * 3, [-0.1] * 3,
               [-2.0] * (6 * P)]
    hi = np.r_[[10] * 3, [0.2] * 2, np.log(3.0), [3] * 3, [0.2] * 3, [2000] * 6, 80, [0.2] * 3, [0.1] * 3,
               [2.0] * (6 * P)]
    r = least_squares(resid, x0, jac=jac, bounds=(lo, hi), loss="soft_l1", f_scale=2.0, x_scale="jac",
                      max_nfev=100)
    res = r.fun[:n_meas].reshape(-1, 3)
    norm_rms = float(np.sqrt(np.mean(res**2)))
    Jf = jac(r.x)
    cov = np.linalg.pinv(Jf.T @ Jf) * max(norm_rms**2, 1.0)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    pred = predict(r.x)
    c, frame, br, off, rot, earth, hand, tau = unpack(r.x)
    G = gain(r.x)
    signal = pred - (np.concatenate([np.repeat((G @ ((CHIP_IN_PAD_ROTATION @ rot).T @ d["rot"].T @ earth + hand))[None],
                                               len(d["t"]), 0) for d in data]))
    return {"offset": off, "rotation": rot, "offset_sd": sd[6:9] * MM, "tilt_sd": sd[9:12],
            "rms": float(np.sqrt(np.mean((res / w) ** 2))), "norm_rms": norm_rms,
            "signal_rms": float(np.sqrt(np.mean(signal**2))), "center": c, "remanence": br,
            "latency": tau, "earth": earth, "hand": hand, "gain": G}


def calibrate_fingertip(arm: Arm, mag: Magnetometer, sticker: StickerSpec,
                        geometry: FingertipGeometry | None = None, progress=None) -> FingertipCalibration:
    """The whole procedure: localize, record the orientations, fit, check.

    Raises :class:`CalibrationError` when the data cannot support a calibration (no
    sticker, a fit that does not explain the data, an offset left undetermined)."""
    geometry = geometry or FingertipGeometry()
    t0 = arm.now()
    loc = ModelLocalizer(geometry=geometry).localize(arm, mag, sticker)
    if not loc.ok:
        raise CalibrationError(f"fingertip calibration needs the sticker localized first: {loc.status}, {loc.reason}")
    scans = record(arm, mag, sticker, loc.center, progress=progress)
    f = fit(scans, sticker, geometry.depth, loc.center)
    motion = arm.now() - t0
    if f["norm_rms"] > 4.0 and f["rms"] > 0.06 * f["signal_rms"]:
        raise CalibrationError(
            f"the fit does not explain the data (residual {f['rms'] / UT:.1f} uT RMS, {f['norm_rms']:.1f} noise "
            "sds): did the sticker move, or is something magnetic nearby? Nothing was written")
    if np.max(f["offset_sd"]) > 0.05 * MM or np.max(f["tilt_sd"]) > 0.3 * DEG:
        raise CalibrationError(
            f"the data leave the chip's pose undetermined (sd {np.round(f['offset_sd'] / MM, 3).tolist()} mm, "
            f"{np.round(f['tilt_sd'] / DEG, 2).tolist()} deg): use a stronger sticker or a closer height")
    return FingertipCalibration(geometry.depth, f["offset"], f["rotation"], f["offset_sd"], f["tilt_sd"],
                                f["rms"], motion)


def true_fingertip(world) -> tuple[np.ndarray, np.ndarray]:
    """The simulation's truth in the calibration's terms, for scoring only: the chip's offset
    (3,) m and its effective tilt (3,) rad as the sensor senses (the antisymmetric part of
    its cross-axis sensitivity is indistinguishable from a rotation, so it counts as tilt)."""
    from scipy.linalg import polar

    st = world.sensor_truth
    U, _ = polar(st.gain_matrix, side="left")  # gain = P @ U
    off = st.chip_in_pad.position - np.array([0.0, 0.0, -world.scene.sensor.depth])
    rot = CHIP_IN_PAD_ROTATION.T @ st.chip_in_pad.rotation @ U.T
    return off, Rotation.from_matrix(rot).as_rotvec()
