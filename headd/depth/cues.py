"""The three depth cues of Interaction Range §II on an active head: vergence, stereo
disparity after active rectification, familiar size. Plain numpy/OpenCV on images and angles.

Stereo disparity: each verged view is rotated (a homography, K R_virtual R_camera^T K^-1)
onto a virtual camera at the same optical centre looking straight ahead, so the pair is
parallel; the fixation point's disparity there is known from the vergence, so the right
view is shifted by it and StereoBM searches only -16..+15 px around the fixation (as the
paper). Depth comes from the rectified pair's own geometry: the baseline between the two
actual optical centres, b - (r + f)(sin a_l + sin a_r), and the distance of their plane
in front of the baseline, (r + f) cos a; eq. 2 (b, and r + f) is its small-angle form
(2.4 % off at 1 m for the humanoid head).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from headd.depth.triangulation import triangulate
from headd.drivers.kinematics import camera_poses
from headd.drivers.model import HeadModel


@dataclass(frozen=True)
class CueResult:
    z_mm: float | None
    detail: dict


def vergence_depth(joints: dict[str, float], model: HeadModel,
                   residual_px: float = 0.0) -> CueResult:
    """Depth from the vergence angles: eq. 9, the distance of the axes' crossing from the
    cyclopean point, which is eq. 1, z = b / (2 tan(theta_v / 2)), when the vergence is
    symmetric. ``residual_px``, the centre disparity still measured at convergence,
    corrects the left angle by atan(residual / f) (what the encoder cannot resolve)."""
    left = joints["left_vergence"] + math.degrees(math.atan2(residual_px,
                                                              model.camera.focal_px))
    theta = left + joints["right_vergence"]
    fixation = triangulate(left, joints["right_vergence"], model.geometry.baseline_mm)
    if fixation is None:
        return CueResult(None, {"vergence_deg": theta, "reason": "the axes do not meet"})
    return CueResult(fixation.z_mm, {"vergence_deg": theta,
                                     "gamma_deg": fixation.gamma_deg})


def segment_hue(image_bgr: np.ndarray, hue: int, *, hue_tolerance: int = 6,
                min_saturation: int = 120) -> np.ndarray:
    """The largest connected region of this hue (colour segmentation), as a bool mask."""
    hsv_hue, saturation, _ = cv2.split(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV))
    mask = cv2.bitwise_and(cv2.LUT(hsv_hue, _hue_table(int(hue), int(hue_tolerance))),
                           cv2.compare(saturation, min_saturation, cv2.CMP_GE))
    # The labels alone and their areas counted: OpenCV's statistics cost seven times the
    # labelling (0.8 ms against 0.1 on a 400x300 frame), for the one area needed.
    n, labels = cv2.connectedComponents(mask, connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    biggest = 1 + int(np.argmax(np.bincount(labels.ravel(), minlength=n)[1:]))
    return labels == biggest


@lru_cache(maxsize=64)
def _hue_table(hue: int, tolerance: int) -> np.ndarray:
    """255 for each 8-bit hue within ``tolerance`` of ``hue`` round the circle (OpenCV's
    hue runs 0..179), else 0: one table lookup a pixel instead of four array passes."""
    diff = np.abs(np.arange(256, dtype=np.int16) - hue)
    diff = np.minimum(diff, 180 - diff)                    # hue is circular
    return np.where(diff <= tolerance, 255, 0).astype(np.uint8)


def width_px(mask: np.ndarray) -> float | None:
    """The object's width in pixels: the median over its rows of their extent (robust to
    a ragged edge row)."""
    rows = np.nonzero(mask.any(axis=1))[0]
    if len(rows) < 3:
        return None
    widths = []
    for r in rows:
        cols = np.nonzero(mask[r])[0]
        widths.append(cols[-1] - cols[0] + 1)
    return float(np.median(widths))


def familiar_size_depth(image_bgr: np.ndarray, hue: int, object_width_mm: float,
                        model: HeadModel, camera_angle_deg: float = 0.0) -> CueResult:
    """Eq. 3: z = (f W / w + r + f) cos(theta), w the segmented width on the sensor."""
    mask = segment_hue(image_bgr, hue)
    w = width_px(mask)
    if w is None:
        return CueResult(None, {"reason": "object not found"})
    cam, f = model.camera, model.camera.focal_mm
    r = model.geometry.optical_offset_mm - f
    z = (f * object_width_mm / (w * cam.pixel_pitch_mm) + r + f) * math.cos(
        math.radians(camera_angle_deg))
    return CueResult(z, {"width_px": w})


def rectify(left: np.ndarray, right: np.ndarray, model: HeadModel,
            joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The verged pair seen by parallel virtual cameras at the same optical centres:
    (left, right, their baseline mm, their distance in front of the baseline mm)."""
    cam = model.camera
    f = cam.focal_px
    K = np.array([[f, 0, cam.cx], [0, f, cam.cy], [0, 0, 1.0]])
    actual = camera_poses(model, joints)
    virtual = camera_poses(model, {**joints, "left_vergence": 0.0, "right_vergence": 0.0})
    out = []
    for image, a, v in zip((left, right), actual, virtual, strict=True):
        H = K @ v.rotation @ a.rotation.T @ np.linalg.inv(K)
        out.append(cv2.warpPerspective(image, H, (cam.width, cam.height),
                                       flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
    # In the head frame (undo pan and tilt): the centres' separation and depth.
    head = virtual[0].rotation.T @ np.diag([1.0, -1.0, 1.0])
    cl, cr = head.T @ actual[0].centre, head.T @ actual[1].centre
    return out[0], out[1], float(cr[0] - cl[0]), float(0.5 * (cl[2] + cr[2]))


def _mean_disparity(left_grey: np.ndarray, right_grey: np.ndarray, mask: np.ndarray,
                    min_disparity: int, num_disparities: int, block: int = 9) -> float | None:
    bm = cv2.StereoBM_create(numDisparities=num_disparities, blockSize=block)
    bm.setMinDisparity(min_disparity)
    rows = np.nonzero(mask.any(axis=1))[0]
    if len(rows) == 0:
        return None
    # Only the object's rows and what its blocks and the prefilter reach above and below:
    # the same disparities there as over the whole image, at a fraction of the cost.
    # Not when that reaches the image's bottom, where StereoBM's last rows depend on the
    # height it is given (found in random pairs; crops above it, and from the top, agreed
    # bit for bit in 1166 of 1166).
    reach = block + 4
    y0, y1 = max(0, int(rows[0]) - reach), int(rows[-1]) + 1 + reach
    if y1 >= mask.shape[0]:
        y0, y1 = 0, mask.shape[0]
    d = bm.compute(np.ascontiguousarray(left_grey[y0:y1]),
                   np.ascontiguousarray(right_grey[y0:y1])).astype(np.float32) / 16.0
    valid = mask[y0:y1] & (d >= min_disparity)
    if valid.sum() < 5:
        return None
    return float(d[valid].mean())           # the paper averages the object's disparities


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def centre_window(shape: tuple[int, ...], fraction: float = 0.1) -> np.ndarray:
    """A square mask at the image centre, ``fraction`` of the width on a side: the
    fixated region when no object is segmented (free gaze)."""
    h, w = shape[:2]
    half = max(4, int(round(fraction * w / 2)))
    mask = np.zeros((h, w), bool)
    mask[h // 2 - half:h // 2 + half, w // 2 - half:w // 2 + half] = True
    return mask


def stereo_disparity_depth(left: np.ndarray, right: np.ndarray, hue: int | None,
                           model: HeadModel, joints: dict[str, float],
                           search: tuple[int, int] = (-16, 16)) -> CueResult:
    """Stereo disparity after active rectification, searched around the fixation, on the
    object of ``hue`` (colour images) or, with ``hue`` None, on the centre window."""
    lr, rr, baseline, offset = rectify(left, right, model, joints)
    fixation = vergence_depth(joints, model).z_mm
    if fixation is None:
        return CueResult(None, {"reason": "no fixation"})
    f = model.camera.focal_px
    shift = int(round(baseline * f / max(fixation - offset, 1.0)))
    # Shift the right view so the fixation has ~0 disparity: the search stays near zero.
    moved = np.zeros_like(rr)
    moved[:, shift:] = rr[:, :rr.shape[1] - shift] if shift > 0 else rr
    mask = segment_hue(lr, hue) if hue is not None else centre_window(lr.shape)
    d = _mean_disparity(_grey(lr), _grey(moved), mask, search[0], search[1] - search[0])
    if d is None:
        return CueResult(None, {"reason": "no disparity on the object"})
    disparity = d + shift
    z = baseline * f / disparity + offset if disparity > 0 else None
    return CueResult(z, {"disparity_px": disparity, "baseline_mm": baseline,
                         "offset_mm": offset})


def static_stereo_depth(left_bgr: np.ndarray, right_bgr: np.ndarray, hue: int,
                        model: HeadModel, num_disparities: int = 96) -> CueResult:
    """Static-parallel stereo (vergence 0): StereoBM over 0..num_disparities px."""
    mask = segment_hue(left_bgr, hue)
    grey = cv2.cvtColor(left_bgr, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right_bgr, cv2.COLOR_BGR2GRAY)
    d = _mean_disparity(*grey, mask, 0, num_disparities)
    if d is None or d <= 0:
        return CueResult(None, {"reason": "no disparity on the object"})
    cam = model.camera
    offset = model.geometry.optical_offset_mm
    return CueResult(model.geometry.baseline_mm * cam.focal_px / d + offset,
                     {"disparity_px": d})


# Stereo's own matching noise after the pair is rectified: StereoBM's 1/16 px steps and
# the texture's (assumed, a quarter pixel averaged over the window).
MATCHING_SIGMA_PX = 0.25


def calibration_sigma_mm(z_mm: float, model: HeadModel) -> float:
    """The standard deviation of a depth triangulated at ``z_mm`` from the model's own
    uncertainty (a calibrated head's; 0 for a preset): each vergence zero's error turns
    the sum of the angles, dZ = Z^2 / B d(a_l + a_r), and the baseline's scales the
    depth, dZ = Z dB / B (taken independent: the file keeps standard errors only)."""
    b, known = model.geometry.baseline_mm, model.uncertainty
    sigma_sum = math.radians(math.hypot(*known.vergence_zero_deg))
    return math.hypot(z_mm * z_mm / b * sigma_sum, z_mm * known.baseline_mm / b)


def fixation_cues(left: np.ndarray, right: np.ndarray, model: HeadModel,
                  joints: dict[str, float], residual_px: float = 0.0,
                  ) -> tuple[dict[str, dict[str, float | str | None]], dict[str, float | None]]:
    """Every cue's depth and sigma at a converged fixation of free gaze, and their fusion.

    Vergence (eq. 9, the residual disparity folded in) has the encoders' quantisation
    and, on a calibrated head, its calibration's uncertainty (:func:`calibration_sigma_mm`);
    stereo after active rectification on the centre window has the same encoder error
    (the rectification uses the same angles) plus its matching noise, so the two are
    correlated and fused by their covariance (which gives stereo a weight near zero
    when the loop has converged: it then measures what vergence does, with more noise).
    Familiar size needs a known object, which free gaze has not."""
    from headd.depth.fusion import fuse_correlated
    from headd.depth.triangulation import vergence_sigma_mm

    b, f = model.geometry.baseline_mm, model.camera.focal_px
    res = max(model.axes["left_vergence"].resolution_deg,
              model.axes["right_vergence"].resolution_deg)
    out: dict[str, dict[str, float | str | None]] = {}
    verg = vergence_depth(joints, model, residual_px)
    sd = stereo_disparity_depth(left, right, None, model, joints)
    if sd.z_mm is not None and verg.z_mm is not None:
        # Stereo gives the depth in front of the baseline; the fixation's distance from
        # the cyclopean point is that over the cosine of the gaze angle.
        sd = CueResult(sd.z_mm / math.cos(math.radians(verg.detail["gamma_deg"])), sd.detail)
    present, sigmas = [], []
    for name, cue in (("vergence", verg), ("sd", sd)):
        if cue.z_mm is None:
            out[name] = {"z_mm": None, "sigma_mm": None,
                         "reason": str(cue.detail.get("reason", "no estimate"))}
            continue
        shared = math.hypot(vergence_sigma_mm(cue.z_mm, b, res),
                            calibration_sigma_mm(cue.z_mm, model))
        own = 0.0 if name == "vergence" else cue.z_mm ** 2 / (f * b) * MATCHING_SIGMA_PX
        out[name] = {"z_mm": round(cue.z_mm, 2), "sigma_mm": round(math.hypot(shared, own), 3)}
        present.append(cue.z_mm)
        sigmas.append((shared, own))
    out["fs"] = {"z_mm": None, "sigma_mm": None, "reason": "no known object at the fixation"}
    if not present:
        return out, {"z_mm": None, "sigma_mm": None}
    shared_part = np.array([s for s, _ in sigmas])
    cov = np.outer(shared_part, shared_part) + np.diag([o * o for _, o in sigmas])
    z, sigma = fuse_correlated(present, cov)
    return out, {"z_mm": round(z, 2), "sigma_mm": round(sigma, 3)}
