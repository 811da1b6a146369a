"""``headd bench vision --real [DIR]``: the disparity measurements on real photographs with
ground truth, the way the head uses them, beside OpenCV StereoBM and StereoSGBM, per pair.

The pairs of DIR (by default Debian's ``opencv-doc`` examples): every ``<name>L.<ext>``,
``<name>R.<ext>``, ``<name>GT.png`` triple (Middlebury's layout: the disparity
x_left - x_right in pixels at full size, 0 where unknown; "Aloe" in opencv-doc) and every
Middlebury 2014/2021 scene in DIR or its subdirectories (``im0.png``, ``im1.png``,
``disp0.pfm``, ``calib.txt``: :mod:`headd.bench.middlebury`), both at ``--scale`` of their
size, fixated in crops of the head's image size (512x480) where the image holds two of
them each way, else 256x256; and every chessboard calibration pair
(``left<name>.*``, ``right<name>.*``, OpenCV's stereo set in opencv-doc), rectified with
headd's calibration of them, its truth the board's plane (:mod:`headd.bench.board_pairs`),
fixated in 256x256 crops (the images are 640x480, the board 100-210 px of disparity).
Each fixation is what vergence makes of the pair: the right image shifted so the fixated
point has zero disparity (its ground truth, rounded), a crop around it in both. Scored on
the crop's centre (its middle half each way) where the truth is known and the residual
within 12 px (inside every method's range). Each pair's fixations are split in two sets
(``--split``: even-numbered for tuning, odd-numbered for the report; docs/vision.md), and
every figure is of one set, per pair:

* the dense map (``disparity_map``) beside StereoBM in the second paper's active setting
  (-16..+15 px, block 9) and StereoSGBM in the same range: median |error| and the
  fraction over 1 px on the pixels both headd and the other call valid, each one's own
  coverage; and the time per crop (the first pair's);
* at the crop's centre, against its ground truth: the vergence loop's centre disparity
  (``center_disparity`` at level 0: the plane through the dense map of the central
  96x96 crop, 2 levels, grown from the centre out to 24 px) and the fixation's
  residual, the plane over the whole 24-px disk, 3 levels (``vision.surface``), which
  the depth is corrected by; both on the fixations
  as cut (``centre``: the centre's residual is the truth's rounding, within 0.5 px, and
  0 where the truth is in whole pixels, as Aloe's is) and with the residual drawn in
  +-0.7 px, as the loop reaches level 0 (``centre_drawn``: the right crop shifted by
  the rest, cubic); against a truth in whole pixels the 0.15 px target is not
  measurable (``truth_whole_px``; the target None);
* the error as a function of coverage, sweeping the confidence thresholds (JSON, and a
  PNG per pair with StereoBM's and SGBM's points), so a user can choose the trade-off;
* photometric variants of the right image (gain, offset, gamma, noise, JPEG): how far
  each moves both measures of the centre from the clean pair's, and the dense map's
  median error.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from headd.bench.common import interleaved_ms, machine
from headd.config import ConfigError
from headd.sim.photos import PHOTO_DIRECTORY as OPENCV_SAMPLES  # opencv-doc's samples

CROP = (480, 512)                         # the head's image, rows x columns
BOARD_CROP = (256, 256)                   # the calibration pairs: 640x480, 100-210 px
SMALL_CROP = (256, 256)                   # under twice the head's image each way
RANGE = (-16, 32)                         # StereoBM's minDisparity, numDisparities
SCORED_PX = 12.0                          # scored residuals: inside every method's range
DRAWN_PX = 0.7                            # the centre's residual as the loop reaches level 0
SPLITS = ("tune", "report")
THRESHOLD_SCALES = (0.5, 1.0, 2.0)             # the measured pixels' curve, no span filled
FILL_SPANS = (0, 8, 16, 32, 64, 128)           # the flat spans' curve, default thresholds
VARIANTS = ("gain 0.8", "gain 1.2", "offset -20", "offset +20", "gamma 0.8", "gamma 1.25",
            "noise 2", "jpeg 70")


@dataclass(frozen=True)
class Pair:
    """A real pair with ground truth: grey images, the true disparity x_left - x_right
    (px, 0 where unknown), and the crop its fixations take (rows, columns)."""

    name: str
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray
    crop: tuple[int, int] = CROP


@dataclass(frozen=True)
class Fixation:
    """One fixated crop: both images, the ground truth of the residual disparity and
    where it is known on the crop's centre."""

    point: tuple[int, int]               # (row, column) in the left image
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray                    # residual disparity, px
    scored: np.ndarray                   # bool: the centre, where the truth is known


def find_pairs(directory: Path) -> list[tuple[str, Path, Path, Path]]:
    """Every ``<name>L.*``, ``<name>R.*``, ``<name>GT.png`` triple in ``directory``."""
    out = []
    for gt in sorted(directory.glob("*GT.png")):
        name = gt.name[:-len("GT.png")]
        lefts = sorted(directory.glob(f"{name}L.*"))
        rights = sorted(directory.glob(f"{name}R.*"))
        if lefts and rights:
            out.append((name, lefts[0], rights[0], gt))
    return out


def middlebury_pair(name: str, lp: Path, rp: Path, gp: Path) -> Pair:
    """One Middlebury triple read (grey images, float truth)."""
    left, right = (cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in (lp, rp))
    truth = cv2.imread(str(gp), cv2.IMREAD_UNCHANGED)
    if left is None or right is None or truth is None or truth.ndim != 2 \
            or left.shape != right.shape or left.shape != truth.shape:
        raise ConfigError(f"pair {name!r} in {lp.parent}: the images and the ground truth "
                          "are not readable single images of one size")
    return Pair(name, left, right, truth.astype(np.float32))


def load(directory: Path, scale: float = 1.0) -> list[Pair]:
    """Every pair with ground truth in ``directory``: the Middlebury triples and scenes
    (:mod:`headd.bench.middlebury`), at ``scale`` of their size, then the chessboard
    views of saved calibration pairs (:mod:`headd.bench.board_pairs`), at their own (the
    truth is the calibration's, of the images as taken)."""
    from headd.bench.board_pairs import board_pairs
    from headd.bench.middlebury import LAYOUT, find_scenes
    from headd.calibration.errors import CalibrationError

    pairs = [middlebury_pair(*found) for found in find_pairs(directory)]
    pairs = [scaled_pair(p, scale) for p in pairs + scene_pairs(find_scenes(directory))]
    try:
        boards = board_pairs(directory)
    except CalibrationError as err:
        raise ConfigError(f"the calibration pairs in {directory}: {err}") from None
    pairs += [Pair(b.name, b.left, b.right, b.truth, BOARD_CROP) for b in boards]
    if not pairs:
        how = " (apt install opencv-doc)" if directory == OPENCV_SAMPLES else ""
        raise ConfigError(f"no stereo pair with ground truth (<name>L.*, <name>R.*, "
                          f"<name>GT.png; a Middlebury scene, {LAYOUT}, or subdirectories "
                          f"of them; or chessboard pairs left<name>.*, right<name>.*) "
                          f"in {directory}{how}")
    return pairs


def scene_pairs(scenes: list[Path]) -> list[Pair]:
    """The Middlebury 2014/2021 scenes in these directories, read."""
    from headd.bench.middlebury import read_scene

    return [Pair(s.name, s.left, s.right, s.truth)
            for s in (read_scene(d) for d in scenes)]


def scaled_pair(pair: Pair, scale: float) -> Pair:
    """``pair`` at ``scale`` of its size (:func:`headd.bench.middlebury.downscale`), its
    crop chosen for that size (:func:`crop_for`)."""
    from headd.bench.middlebury import downscale

    left, right, truth = downscale(pair.left, pair.right, pair.truth, scale)
    return Pair(pair.name, left, right, truth, crop_for(truth.shape))


def crop_for(shape: tuple[int, int]) -> tuple[int, int]:
    """The head's crop where the image holds two of it each way, so the fixations spread
    over it; else 256x256 (Middlebury's scenes at quarter size, as issue 29's check)."""
    h, w = shape
    return CROP if h >= 2 * CROP[0] and w >= 2 * CROP[1] else SMALL_CROP


def fixations(pair: Pair, count: int) -> list[Fixation]:
    """``count`` fixations spread over the image (an even pick of a grid made as fine as
    needed), each where the truth is known and the crop lies inside both images."""
    h, w = pair.truth.shape
    ch, cw = pair.crop
    if h < ch or w < cw:
        raise ConfigError(f"pair {pair.name!r} is {w}x{h}, smaller than its {cw}x{ch} crop")
    found: list[Fixation] = []
    for finer in range(8):
        rows = max(1, round(np.sqrt(count * h / w))) + finer
        cols = -(-count // rows) + finer
        found = [f for y in np.linspace(ch // 2, h - ch // 2, rows).astype(int)
                 for x in np.linspace(cw // 2, w - cw // 2, cols + 2)[1:-1].astype(int)
                 if (f := _fixation(pair, int(y), int(x))) is not None]
        if len(found) >= count:
            break
    pick = np.unique(np.linspace(0, len(found) - 1, min(count, len(found))).round().astype(int))
    return [found[i] for i in pick] if found else []


def split(fix: list[Fixation], which: str) -> list[Fixation]:
    """The fixations of one set: ``tune`` the even-numbered ones, ``report`` the odd."""
    return fix[SPLITS.index(which)::2]


def drawn_residual(f: Fixation, rng: np.random.Generator) -> Fixation:
    """``f`` with its right crop shifted (cubic interpolation, by less than 1.2 px) so the
    residual at the centre is drawn uniformly in +-``DRAWN_PX``, the truth shifted with it."""
    h, w = f.truth.shape
    shift = float(f.truth[h // 2, w // 2]) - rng.uniform(-DRAWN_PX, DRAWN_PX)
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32) - np.float32(shift),
                         np.arange(h, dtype=np.float32))
    right = cv2.remap(f.right, xs, ys, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    return replace(f, right=right, truth=f.truth - np.float32(shift))


def _fixation(pair: Pair, y: int, x: int) -> Fixation | None:
    """The crop fixated at (y, x), or None where the truth is unknown or the shifted
    right crop would leave the image. Scored: the crop's centre (its middle half each
    way) where the truth is known and the residual within ``SCORED_PX``."""
    ch, cw = pair.crop
    truth = pair.truth
    d0 = int(round(float(truth[y, x])))
    x0 = x - cw // 2
    if truth[y, x] <= 0 or x0 - d0 < 0 or x0 + cw > truth.shape[1]:
        return None
    window = (slice(y - ch // 2, y + ch // 2), slice(x0, x0 + cw))
    residual = truth[window] - d0
    known = (truth[window] > 0) & (np.abs(residual) <= SCORED_PX)
    centre = np.zeros_like(known)
    centre[ch // 4:3 * ch // 4, cw // 4:3 * cw // 4] = True
    return Fixation((y, x), np.ascontiguousarray(pair.left[window]),
                    np.ascontiguousarray(pair.right[window[0], x0 - d0:x0 - d0 + cw]),
                    residual, known & centre)


def matchers() -> dict[str, Any]:
    lo, n = RANGE
    bm = cv2.StereoBM_create(numDisparities=n, blockSize=9)
    bm.setMinDisparity(lo)
    sgbm = cv2.StereoSGBM_create(minDisparity=lo, numDisparities=n, blockSize=9,
                                 P1=8 * 81, P2=32 * 81, uniquenessRatio=10,
                                 speckleWindowSize=100, speckleRange=2)
    return {"stereo_bm": bm, "stereo_sgbm": sgbm}


def opencv_map(matcher: Any, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = matcher.compute(left, right).astype(np.float32) / 16.0      # fixed point, 4 bits
    return d, d >= RANGE[0]                    # invalid: minDisparity - 1


def scores(maps: list[tuple[np.ndarray, np.ndarray]], fix: list[Fixation],
           also: list[np.ndarray] | None = None) -> dict[str, float | None]:
    """Median |error|, fraction over 1 px and coverage over the scored pixels (where
    ``also``'s masks are valid too, when given)."""
    errors, covered, scored = [], 0, 0
    for k, ((d, valid), f) in enumerate(zip(maps, fix, strict=True)):
        m = valid & f.scored
        if also is not None:
            m &= also[k]
        errors.append(np.abs(d[m] - f.truth[m]))
        covered += int(m.sum())
        scored += int(f.scored.sum())
    e = np.concatenate(errors) if errors else np.empty(0)
    return {"median_error_px": round(float(np.median(e)), 4) if e.size else None,
            "over_1px": round(float((e > 1.0).mean()), 4) if e.size else None,
            "coverage": round(covered / max(1, scored), 4)}


def centre_value(left: np.ndarray, right: np.ndarray) -> float | None:
    """The vergence loop's centre disparity at level 0, called as the loop calls it
    (window 3, else 7; at level 0 both read the plane through the dense map of the
    central crop, ``vision.level``)."""
    from headd.vision import center_disparity

    for window in (3, 7):
        d = center_disparity(left, right, 0, window=window)
        if d is not None:
            return d
    return None


def surface_value(left: np.ndarray, right: np.ndarray) -> float | None:
    """The residual a fixation's depth is corrected by: the plane through the dense
    disparity within 24 px of the centre, at the centre (``vision.surface``)."""
    from headd.vision.surface import centre_surface

    found = centre_surface(left, right)
    return None if found is None else found.disparity_px


MEASURES = {"centre_disparity": lambda f: centre_value(f.left, f.right),
            "fixation_residual": lambda f: surface_value(f.left, f.right)}


def centre_scores(fix: list[Fixation]) -> dict[str, dict[str, Any]]:
    """Per measure of the centre: how many fixations it measured, its median |error|
    against the truth at the centre, the values, and whether the truth is in whole
    pixels (``truth_whole_px``: then a perfect answer is off it by up to 0.5 px)."""
    cy, cx = fix[0].truth.shape[0] // 2, fix[0].truth.shape[1] // 2
    whole = all(_whole_steps(f.truth[f.scored] - f.truth[cy, cx]) for f in fix)
    out = {}
    for name, measure in MEASURES.items():
        values = [measure(f) for f in fix]
        errors = [abs(v - f.truth[cy, cx]) for v, f in zip(values, fix, strict=True)
                  if v is not None and f.scored[cy, cx]]
        out[name] = {"measured": sum(v is not None for v in values), "of": len(values),
                     "median_error_px": round(float(np.median(errors)), 4) if errors else None,
                     "truth_whole_px": whole, "values": values}
    return out


def _whole_steps(differences: np.ndarray) -> bool:
    """Whether the truth's differences from its value at the centre are whole pixels
    (Aloe's truth is uint8; float32 arithmetic leaves them within 1e-3)."""
    return bool(np.all(np.abs(differences - np.rint(differences)) < 1e-3))


def variant(name: str, image: np.ndarray, seed: int) -> np.ndarray:
    """The right image as another camera would give it."""
    kind, value = name.split()
    x = image.astype(np.float32)
    if kind == "gain":
        x *= float(value)
    elif kind == "offset":
        x += float(value)
    elif kind == "gamma":
        x = 255.0 * (x / 255.0) ** float(value)
    elif kind == "noise":
        x += np.random.default_rng(seed).normal(0.0, float(value), x.shape).astype(np.float32)
    else:
        _, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(value)])
        return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def coverage_curve(fix: list[Fixation]) -> list[dict[str, Any]]:
    """The dense map's error against its coverage, along its two knobs: the confidence
    thresholds scaled, with no flat span filled (the measured pixels alone); and the
    longest flat span filled, at the default thresholds (``vision.spans``)."""
    from headd.vision import disparity_map
    from headd.vision.params import DEFAULT_PARAMS

    out = []
    for s in THRESHOLD_SCALES:
        params = replace(DEFAULT_PARAMS, fill_span_px=0,
                         image_threshold=min(0.95, DEFAULT_PARAMS.image_threshold * s),
                         sum_threshold=min(0.95, DEFAULT_PARAMS.sum_threshold * s))
        maps = [disparity_map(f.left, f.right, params=params) for f in fix]
        out.append({"knob": "thresholds", "threshold_scale": s, "fill_span_px": 0,
                    **scores(maps, fix)})
    for span in FILL_SPANS:
        params = replace(DEFAULT_PARAMS, fill_span_px=span)
        maps = [disparity_map(f.left, f.right, params=params) for f in fix]
        out.append({"knob": "fill_span", "threshold_scale": 1.0, "fill_span_px": span,
                    **scores(maps, fix)})
    return out


def photometric(fix: list[Fixation], clean_centres: dict[str, list[float | None]],
                clean: dict[str, Any], seed: int) -> dict[str, Any]:
    """Per variant: how far each measure of the centre moves from the clean pair's
    (median over the fixations both measured), and the dense maps' median error,
    headd's and StereoBM's."""
    from headd.vision import disparity_map

    bm = matchers()["stereo_bm"]
    out = {}
    for name in VARIANTS:
        changed = [replace(f, right=variant(name, f.right, seed + k)) for k, f in enumerate(fix)]
        moves: dict[str, Any] = {}
        for measure, values in clean_centres.items():
            now = [MEASURES[measure](f) for f in changed]
            moved = [abs(a - b) for a, b in zip(now, values, strict=True)
                     if a is not None and b is not None]
            moves[measure] = {"move_px": round(float(np.median(moved)), 4) if moved else None,
                              "compared": len(moved)}
        ours = scores([disparity_map(f.left, f.right) for f in changed], changed)
        theirs = scores([opencv_map(bm, f.left, f.right) for f in changed], changed)
        out[name] = {
            "moves": moves, "disparity_map": ours, "stereo_bm": theirs,
            "disparity_map_error_rise": _rise(ours, clean["disparity_map"]),
            "stereo_bm_error_rise": _rise(theirs, clean["stereo_bm"]),
        }
    return out


def _rise(now: dict[str, Any], before: dict[str, Any]) -> float | None:
    a, b = now["median_error_px"], before["median_error_px"]
    return None if a is None or not b else round(a / b - 1.0, 4)


def bench_real_vision(args: argparse.Namespace) -> dict[str, Any]:
    """The figures above for each pair, as JSON, on one set of fixations (``args.split``)."""
    from headd.vision import disparity_map

    directory = Path(args.real)
    pairs = load(directory, args.scale)
    chosen = {p.name: split(fixations(p, 2 * args.fixations), args.split) for p in pairs}
    for pair in pairs:
        if not chosen[pair.name]:
            raise ConfigError(f"pair {pair.name!r}: no fixation with known ground truth "
                              f"fits a {pair.crop[1]}x{pair.crop[0]} crop")
    per_pair = {p.name: pair_figures(p, chosen[p.name], args.seed) for p in pairs}
    one = chosen[pairs[0].name][0]
    times = interleaved_ms({"disparity_map": lambda: disparity_map(one.left, one.right),
                            **{k: lambda m=m: m.compute(one.left, one.right)
                               for k, m in matchers().items()}}, args.repeats)
    return {
        "bench": "vision-real", "machine": machine(), "directory": str(directory),
        "scale": args.scale,
        "split": args.split, "split_rule": "each pair's fixations in their grid order: "
        "the even-numbered are the tuning set, the odd-numbered the report set",
        "opencv_range_px": [RANGE[0], RANGE[0] + RANGE[1] - 1], "scored_within_px": SCORED_PX,
        "ms_per_crop": {"pair": pairs[0].name, **times}, "pairs": per_pair,
        "targets": {name: all(f["targets"].values()) for name, f in per_pair.items()},
    }


def pair_figures(pair: Pair, fix: list[Fixation], seed: int) -> dict[str, Any]:
    """One pair's figures on the fixations ``fix``."""
    from headd.vision import disparity_map

    ours = [disparity_map(f.left, f.right) for f in fix]
    opencv = {k: [opencv_map(m, f.left, f.right) for f in fix] for k, m in matchers().items()}
    clean = {"disparity_map": scores(ours, fix), **{k: scores(v, fix) for k, v in opencv.items()}}
    on_both = {}
    for k, theirs in opencv.items():
        both = [o[1] & t[1] for o, t in zip(ours, theirs, strict=True)]
        on_both[f"with_{k}"] = {"disparity_map": scores(ours, fix, both),
                                k: scores(theirs, fix, both)}
    centre = centre_scores(fix)
    rng = np.random.default_rng(seed)
    drawn = centre_scores([drawn_residual(f, rng) for f in fix])
    result: dict[str, Any] = {
        "fixations": [list(f.point) for f in fix], "crop": [pair.crop[1], pair.crop[0]],
        "own_valid": clean, "both_valid": on_both,
        "centre": {m: {k: v for k, v in c.items() if k != "values"} for m, c in centre.items()},
        "centre_drawn": {m: {k: v for k, v in c.items() if k != "values"}
                         for m, c in drawn.items()},
        "coverage_curve": coverage_curve(fix),
        "photometric": photometric(fix, {m: c["values"] for m, c in centre.items()}, clean,
                                   seed),
    }
    result["targets"] = targets(result)
    return result


def targets(result: dict[str, Any]) -> dict[str, bool | None]:
    """One pair's issue 29 Done-when 1 and 2 and issue 17's photometric ones, as measured."""
    with_bm = result["both_valid"]["with_stereo_bm"]
    ours, bm = with_bm["disparity_map"], with_bm["stereo_bm"]
    # Done-when 2 is of the residual drawn in +-0.7 px, as the loop reaches level 0.
    # Against a truth in whole pixels (Aloe's) an error of 0.15 px cannot be shown: a
    # perfect answer is off it by 0.25 px median. Not measurable there: None, not met.
    centre = result["centre_drawn"]["centre_disparity"]
    variants = result["photometric"].values()

    def at_most(a: float | None, b: float | None) -> bool:
        return a is not None and b is not None and a <= b

    centre_median = None if centre["truth_whole_px"] else at_most(centre["median_error_px"],
                                                                  0.15)

    return {
        "median_error_no_worse_than_stereo_bm": at_most(ours["median_error_px"],
                                                        bm["median_error_px"]),
        "over_1px_no_worse_than_stereo_bm": at_most(ours["over_1px"], bm["over_1px"]),
        "coverage_at_least_60_percent": result["own_valid"]["disparity_map"]["coverage"] >= 0.6,
        "centre_answers_at_90_percent": centre["measured"] >= 0.9 * centre["of"],
        "centre_median_error_at_most_0.15_px": centre_median,
        # The fixation's residual (the plane at the centre) is what its depth uses.
        "centre_moves_at_most_0.1_px": all(
            at_most(v["moves"]["fixation_residual"]["move_px"], 0.1) for v in variants),
        "dense_error_rises_at_most_20_percent": all(
            at_most(v["disparity_map_error_rise"], 0.2) for v in variants),
    }


def coverage_figures(result: dict[str, Any], directory: Path) -> list[Path]:
    """Per pair, the error against coverage (``vision-real-coverage-<pair>.png``): headd's
    curve, StereoBM's and SGBM's points."""
    from headd.experiments.plots import line_plot

    paths = []
    for name, figures in result["pairs"].items():
        series = {}
        for knob, label in (("thresholds", "headd measured, thr. x0.5-2"),
                            ("fill_span", "headd, spans 0-128 px")):
            curve = [c for c in figures["coverage_curve"] if c["knob"] == knob]
            series[label] = ([c["coverage"] for c in curve],
                             [c["median_error_px"] for c in curve])
        for k in ("stereo_bm", "stereo_sgbm"):
            s = figures["own_valid"][k]
            series[k] = ([s["coverage"]], [s["median_error_px"]])
        paths.append(line_plot(
            series, directory / f"vision-real-coverage-{name}.png",
            title=f"{name}: error against coverage, {len(figures['fixations'])} fixated "
            f"crops ({result['split']} set)", xlabel="coverage of the crop centre",
            ylabel="median |error| [px]"))
    return paths
