"""``headd bench vision``: disparity speed per 512x480 pair, beside OpenCV StereoBM and
StereoSGBM in the same run, and each method's error on that pair."""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable
from typing import Any

import numpy as np

from headd.bench.common import interleaved_ms, machine, median_ms


def _accuracy(d: np.ndarray, valid: np.ndarray, truth: float) -> dict[str, float]:
    err = d[valid] - truth
    return {"rms_px": round(float(np.sqrt(np.mean(err ** 2))), 4) if err.size else None,
            "coverage": round(float(valid.mean()), 4)}


def _dense_against_bm(dense: Callable[[], object], bm: Callable[[], object], repeats: int,
                      rounds: int) -> dict[str, Any]:
    """The dense map's time beside StereoBM's in ``rounds`` rounds of ``repeats`` calls
    each, the two taken in turn (``interleaved_ms``): each round's medians and ratio,
    and the medians over the rounds; and how many of the maps were made with the helper
    thread and how many without (``vision.concurrency.HelperChoice``)."""
    from headd.vision.concurrency import HELPER_CHOICE

    taken = dict(HELPER_CHOICE.taken)
    per_round = []
    for _ in range(rounds):
        ms = interleaved_ms({"disparity_map_ms": dense, "stereo_bm_ms": bm}, repeats)
        ms["ratio"] = round(ms["disparity_map_ms"] / ms["stereo_bm_ms"], 3)
        per_round.append(ms)
    ratios = [r["ratio"] for r in per_round]
    return {"maps_with_helper": HELPER_CHOICE.taken[True] - taken[True],
            "maps_without_helper": HELPER_CHOICE.taken[False] - taken[False],
            "rounds": per_round,
            "disparity_map_ms": statistics.median(r["disparity_map_ms"] for r in per_round),
            "stereo_bm_ms": statistics.median(r["stereo_bm_ms"] for r in per_round),
            "ratio": round(statistics.median(ratios), 3),
            "ratio_range": [min(ratios), max(ratios)],
            "rounds_no_slower": sum(ratio <= 1.0 for ratio in ratios)}


def bench_vision(args: argparse.Namespace) -> dict[str, Any]:
    """ms per 512x480 pair: center_disparity at each level and the dense map, beside
    OpenCV StereoBM (64 disparities, block 9) and StereoSGBM on the same pair, in the
    same run (the dense map and StereoBM in ``--rounds`` rounds, their calls taken in
    turn); and how right each is on that pair (it has a known disparity)."""
    if args.real:
        return _real(args)
    if args.replay:
        return _replay(args)
    import cv2

    from headd.vision import center_disparity, disparity_map, max_levels
    from headd.vision.synthetic import shifted_pair, to_uint8

    truth = args.disparity
    left_f, right_f = shifted_pair(truth, (480, 512), seed=args.seed)
    left, right = to_uint8(left_f), to_uint8(right_f)
    n = args.repeats
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=9)
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=64, blockSize=9)
    levels = max_levels(left.shape)
    center = {str(level): median_ms(lambda lv=level: center_disparity(left, right, lv), n)
              for level in range(levels)}
    against_bm = _dense_against_bm(lambda: disparity_map(left, right),
                                   lambda: bm.compute(left, right), n, args.rounds)
    dense_ms, bm_ms = against_bm["disparity_map_ms"], against_bm["stereo_bm_ms"]
    sgbm_ms = median_ms(lambda: sgbm.compute(left, right), max(3, n // 5))
    threads = cv2.getNumThreads()
    # For reference only: StereoBM as the dense map runs OpenCV (one thread). The ratio
    # is taken against StereoBM on OpenCV's own setting, the faster of the two.
    cv2.setNumThreads(1)
    try:
        bm_one_thread_ms = median_ms(lambda: bm.compute(left, right), max(3, n // 5))
    finally:
        cv2.setNumThreads(threads)
    ours, confident = disparity_map(left, right)
    bm_d = bm.compute(left, right).astype(np.float32) / 16.0      # fixed point, 4 bits
    sgbm_d = sgbm.compute(left, right).astype(np.float32) / 16.0
    return {
        "bench": "vision", "machine": machine(),
        "pair": {"shape": list(left.shape), "disparity_px": truth, "seed": args.seed,
                 "kind": "textured plane, right(x) = left(x + d), uint8"},
        "repeats": n, "rounds": args.rounds,
        "center_disparity_ms": center,
        "disparity_map_ms": dense_ms, "disparity_map_levels": levels,
        "stereo_bm_ms": bm_ms, "stereo_sgbm_ms": sgbm_ms,
        "stereo_bm_one_thread_ms": bm_one_thread_ms,
        "disparity_map_against_stereo_bm": against_bm,
        # The dense map sets OpenCV single-threaded while it runs (vision.concurrency.
        # opencv_serial: the thread pool's wake-ups cost it more than they gain) and runs
        # on one thread or two of its own (the caller's and a helper: vision.dense, "the
        # second core"), whichever it measures faster (vision.concurrency.HelperChoice;
        # the maps each way in disparity_map_against_stereo_bm); center_disparity,
        # StereoBM and StereoSGBM run on OpenCV's setting.
        "opencv_threads": {"setting": threads, "disparity_map": 1,
                           "center_disparity": threads, "stereo_bm": threads,
                           "stereo_sgbm": threads},
        "disparity_map_threads": "1 or 2",
        "ratios": {
            # the median of the rounds' ratios (each round's calls taken in turn)
            "disparity_map_over_stereo_bm": against_bm["ratio"],
            "disparity_map_over_stereo_sgbm": round(dense_ms / sgbm_ms, 3),
            "center_level0_over_stereo_bm": round(center["0"] / bm_ms, 3),
        },
        "accuracy": {
            "disparity_map": _accuracy(ours, confident, truth),
            "stereo_bm": _accuracy(bm_d, bm_d >= 0, truth),
            "stereo_sgbm": _accuracy(sgbm_d, sgbm_d >= 0, truth),
        },
        "targets": {"center_disparity_level0_at_most_3_ms": center["0"] <= 3.0,
                    "disparity_map_no_slower_than_stereo_bm": against_bm["ratio"] <= 1.0},
    }


def _real(args: argparse.Namespace) -> dict[str, Any]:
    """``--real``: the real pairs' figures (:mod:`headd.bench.real_vision`), and each
    pair's error-against-coverage PNG unless ``--no-plot``, their paths on stderr."""
    from pathlib import Path

    from headd.bench.real_vision import bench_real_vision, coverage_figures
    from headd.cli.figures import say_written
    from headd.pictures import ensure_directory

    result = bench_real_vision(args)
    if not args.no_plot:
        ensure_directory(args.out)
        paths = coverage_figures(result, Path(args.out))
        result["figures"] = [str(p) for p in paths]
        say_written("figure", paths, json_output=True)       # stdout is the JSON
    return result


def _replay(args: argparse.Namespace) -> dict[str, Any]:
    """``--replay BAG``: the pairs a daemon's loop converged on (headd record --images),
    the dense map timed beside StereoBM on them as on the synthetic pair, and what is left
    at the centre (Dc at level 0: the vergence loop's residual) and the map's coverage."""
    import cv2

    from headd.ros2.bag import BagError
    from headd.ros2.replay import MATCH_S, ReplayTimeline
    from headd.vision import center_disparity, disparity_map

    timeline = ReplayTimeline(args.replay)
    pairs = [r.frame for r in timeline.frames()
             if any(abs(r.frame.t_left - t) <= MATCH_S for t in timeline.converged)]
    if not pairs:
        raise BagError(f"{args.replay}: no converged pair recorded (headd record --images "
                         "during an exploration)")
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=9)
    turn = {"i": 0}

    def next_pair() -> Any:
        turn["i"] = (turn["i"] + 1) % len(pairs)
        return pairs[turn["i"]]

    def dense() -> object:
        pair = next_pair()
        return disparity_map(pair.left, pair.right)

    def block() -> object:
        pair = next_pair()
        return bm.compute(pair.left, pair.right)

    against_bm = _dense_against_bm(dense, block, args.repeats, args.rounds)
    residual = [center_disparity(p.left, p.right, 0) for p in pairs]
    measured = [abs(r) for r in residual if r is not None]
    coverage = [float(disparity_map(p.left, p.right)[1].mean()) for p in pairs]
    return {"bench": "vision", "machine": machine(), "bag": args.replay,
            "pairs": len(pairs), "shape": list(pairs[0].left.shape),
            "repeats": args.repeats, "rounds": args.rounds,
            "disparity_map_against_stereo_bm": against_bm,
            "centre_residual_px": {
                "measured": len(measured),
                "median_abs": round(statistics.median(measured), 4) if measured else None,
                "max_abs": round(max(measured), 4) if measured else None},
            "disparity_map_coverage_median": round(statistics.median(coverage), 4),
            "targets": {"disparity_map_no_slower_than_stereo_bm": against_bm["ratio"] <= 1.0}}
