"""Every dense map and mask of a fixed set of pairs, to check that a change meant only to
make the vision faster leaves them bit for bit as they were (issue 33).

    python tools/dense_maps.py before.npz [--replay BAG] [--helper on|off]
    python tools/dense_maps.py --compare before.npz after.npz   # exit 1 if any differ

The pairs: the synthetic ones of ``headd bench vision`` and 11 more (7 shapes, -60 to
+58 px, uint8 and float), each converged pair of BAG (``headd record BAG --images``
during an exploration), and 8 fixations of each of opencv-doc's pairs (Aloe and the
boards, as ``headd bench vision --real`` cuts them, and with the residual drawn). Of each:
the dense map and its mask (and, for every third pair, with levels 1-3, row step 1, the
constant model, no checks, the paper's confidence rule), the centre disparity at levels
0-3 and the fixation's plane. Main's maps: the same command with ``PYTHONPATH`` at a
copy of main's tree (``git archive main | tar -x -C DIR``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from dataclasses import replace

import numpy as np

from headd.vision import DEFAULT_PARAMS, center_disparity, disparity_map
from headd.vision.surface import centre_surface
from headd.vision.synthetic import shifted_pair, to_uint8

SYNTHETIC = [(-60, (480, 512)), (-33.7, (480, 512)), (0.4, (480, 512)), (45.2, (480, 512)),
             (58, (480, 512)), (7.5, (240, 256)), (-3.2, (128, 128)), (2.1, (64, 64)),
             (9.9, (101, 133)), (-11, (481, 511)), (4, (96, 96))]
VARIANTS = {"lv3": ({"levels": 3}), "lv2": {"levels": 2}, "lv1": {"levels": 1},
            "rs1": {"params": replace(DEFAULT_PARAMS, row_step=1)},
            "const": {"params": replace(DEFAULT_PARAMS, model="constant")},
            "nocheck": {"params": replace(DEFAULT_PARAMS, consistency_px=0.0, min_match=0.0,
                                          fill_span_px=0, smooth_window=1)},
            "paper": {"params": replace(DEFAULT_PARAMS, confidence_rule="paper",
                                        iterations=3, refine_iterations=2)}}


def pairs(bag: str | None) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """The named pairs, in a fixed order."""
    left, right = shifted_pair(12.3, (480, 512), seed=0)
    yield "bench_u8", to_uint8(left), to_uint8(right)
    yield "bench_f", left, right
    for i, (d, shape) in enumerate(SYNTHETIC):
        left, right = shifted_pair(d, shape, seed=i + 1)
        yield f"syn{i}_f", left, right
        yield f"syn{i}_u8", to_uint8(left), to_uint8(right)
    if bag:
        from headd.ros2.replay import MATCH_S, ReplayTimeline

        timeline = ReplayTimeline(bag)
        frames = [r.frame for r in timeline.frames()
                  if any(abs(r.frame.t_left - t) <= MATCH_S for t in timeline.converged)]
        for i, frame in enumerate(frames):
            yield f"lab{i}", frame.left, frame.right
    from headd.bench import real_vision

    rng = np.random.default_rng(0)
    for pair in real_vision.load(real_vision.OPENCV_SAMPLES):
        for j, fix in enumerate(real_vision.fixations(pair, 8)):
            yield f"{pair.name}_{j}", fix.left, fix.right
            drawn = real_vision.drawn_residual(fix, rng)
            yield f"{pair.name}_{j}_drawn", drawn.left, drawn.right


def maps(bag: str | None) -> dict[str, np.ndarray]:
    """Every array, by name."""
    out: dict[str, np.ndarray] = {}
    for k, (name, left, right) in enumerate(pairs(bag)):
        runs = {"": {}, **(VARIANTS if k % 3 == 0 else {})}
        for variant, kwargs in runs.items():
            d, valid = disparity_map(left, right, **kwargs)
            key = f"{name}.{variant}" if variant else name
            out[key + ".d"], out[key + ".v"] = d, valid
        centres = [center_disparity(left, right, level) for level in range(4)]
        out[name + ".centre"] = np.array([np.nan if c is None else c for c in centres])
        plane = centre_surface(left, right)
        out[name + ".surface"] = np.array([np.nan if plane is None else plane.disparity_px])
    return out


def differing(before: str, after: str) -> list[str]:
    """The names whose arrays are not the same bit for bit (NaN equal to NaN), and the
    names only one file has."""
    a, b = np.load(before), np.load(after)
    names = sorted(set(a.files) | set(b.files))
    return [n for n in names if n not in a.files or n not in b.files
            or a[n].dtype != b[n].dtype or a[n].shape != b[n].shape
            or not np.array_equal(a[n], b[n], equal_nan=a[n].dtype.kind == "f")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", help="the .npz file to write")
    parser.add_argument("--replay", metavar="BAG", help="a bag's converged pairs as well")
    parser.add_argument("--helper", choices=("on", "off"),
                        help="the dense map's helper thread always or never (default: "
                             "as HelperChoice measures)")
    parser.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        names = differing(*args.compare)
        for name in names:
            print("differs:", name)
        print(f"{len(np.load(args.compare[0]).files)} arrays, {len(names)} differ")
        return 1 if names else 0
    if not args.out:
        parser.error("give the .npz file to write, or --compare BEFORE AFTER")
    if args.helper:
        from headd.vision.concurrency import HELPER_CHOICE

        HELPER_CHOICE.helper_pays = lambda: args.helper == "on"    # type: ignore[method-assign]
    found = maps(args.replay)
    np.savez_compressed(args.out, **found)
    print(f"{args.out}: {len(found)} arrays", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
