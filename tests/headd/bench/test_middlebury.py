"""``headd bench vision --real DIR`` on Middlebury 2014/2021 scenes (im0.png, im1.png,
disp0.pfm, calib.txt): a synthetic scene of that layout written here, a random texture
seen across a slanted plane of known sub-pixel disparity, read back and scored."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from headd.bench import middlebury as mb
from headd.bench import real_vision as rv
from headd.config import ConfigError
from tests.conftest import headd

PLANE = (20.0, 0.01, 0.015)          # disparity a + b x + c y of the left pixel (x, y), px
HOLE = (slice(150, 170), slice(180, 210))    # unknown (inf) there, inside the scored centres


def plane(shape: tuple[int, int]) -> np.ndarray:
    a, b, c = PLANE
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    return a + b * xs + c * ys


def write_pfm(path: Path, image: np.ndarray, little_endian: bool = True) -> None:
    """PFM as Middlebury writes it: 'Pf', width height, the scale (its sign the byte
    order), then the rows bottom to top."""
    order, scale = ("<f4", "-1.0") if little_endian else (">f4", "1.0")
    h, w = image.shape
    path.write_bytes(f"Pf\n{w} {h}\n{scale}\n".encode()
                     + np.flipud(image).astype(order).tobytes())


def write_scene(directory: Path, shape: tuple[int, int] = (320, 400), seed: int = 0,
                little_endian: bool = True) -> np.ndarray:
    """A scene in Middlebury's layout: the texture T(u, v) in the left image at (u, v),
    in the right at x_r = u - d(u, v); its disparity with :data:`HOLE` unknown (inf)."""
    directory.mkdir(parents=True, exist_ok=True)
    h, w = shape
    a, b, c = PLANE
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, (h // 2 + 8, w // 2 + 40)).astype(np.float32)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)

    def seen(u: np.ndarray) -> np.ndarray:           # T at (u, ys), band-limited by 2x
        grey = cv2.remap(noise, u / 2, ys / 2, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        return cv2.cvtColor(np.clip(np.rint(grey), 0, 255).astype(np.uint8),
                            cv2.COLOR_GRAY2BGR)   # colour, as Middlebury's

    cv2.imwrite(str(directory / "im0.png"), seen(xs))
    cv2.imwrite(str(directory / "im1.png"), seen((xs + a + c * ys) / (1 - b)))
    truth = plane(shape).astype(np.float32)
    truth[HOLE] = np.inf
    write_pfm(directory / "disp0.pfm", truth, little_endian)
    (directory / "calib.txt").write_text(
        f"cam0=[1000 0 {w / 2}; 0 1000 {h / 2}; 0 0 1]\n"
        f"cam1=[1000 0 {w / 2 + 20}; 0 1000 {h / 2}; 0 0 1]\n"
        f"doffs=20\nbaseline=100\nwidth={w}\nheight={h}\nndisp=64\nisint=0\n"
        f"vmin=20\nvmax=30\ndyavg=0\ndymax=0\n")
    return truth


@pytest.mark.parametrize("little_endian", [True, False])
def test_a_scene_reads_back_as_written_rows_top_down_unknown_zero(tmp_path, little_endian):
    written = write_scene(tmp_path / "Synthetic-perfect", little_endian=little_endian)
    scene = mb.read_scene(tmp_path / "Synthetic-perfect")
    assert scene.name == "Synthetic-perfect"
    assert scene.left.shape == scene.right.shape == scene.truth.shape == (320, 400)
    assert scene.left.dtype == np.uint8 and scene.truth.dtype == np.float32
    known = np.isfinite(written)
    assert (scene.truth[known] == written[known]).all()           # exactly, not flipped
    assert (scene.truth[~known] == 0).all() and (~known).sum() == 20 * 30
    assert scene.truth[0, 100] < scene.truth[-1, 100]             # rises downwards, as written
    assert scene.calib["ndisp"] == "64" and scene.calib["doffs"] == "20"
    # OpenCV's PFM reader (another reading of the format) agrees, flip and byte order.
    opencv = cv2.imread(str(tmp_path / "Synthetic-perfect" / "disp0.pfm"),
                        cv2.IMREAD_UNCHANGED)
    assert np.array_equal(mb.read_pfm(tmp_path / "Synthetic-perfect" / "disp0.pfm"),
                          opencv)
    # The images are what was written, grey.
    im0 = cv2.imread(str(tmp_path / "Synthetic-perfect" / "im0.png"), cv2.IMREAD_GRAYSCALE)
    assert (scene.left == im0).all()


def test_the_scales_magnitude_is_ignored_as_middlebury_reads_pfm(tmp_path):
    values = np.array([[1.5, np.inf], [-2.0, 7.25]], np.float32)
    path = tmp_path / "d.pfm"
    path.write_bytes(b"Pf\n2 2\n-2.5\n" + np.flipud(values).astype("<f4").tobytes())
    assert np.array_equal(mb.read_pfm(path), values)


def test_the_truth_is_the_images_disparity(tmp_path):
    """StereoBM on the loaded pair agrees with the loaded truth: the images and the
    truth are aligned (a flipped or mis-scaled truth is off by pixels)."""
    write_scene(tmp_path / "s")
    (pair,) = rv.load(tmp_path / "s")
    d, valid = rv.opencv_map(cv2.StereoBM_create(numDisparities=48, blockSize=9),
                             pair.left, pair.right)
    m = valid & (pair.truth > 0)
    m[:, :80] = False                                             # StereoBM's blind side
    assert m.sum() > 0.5 * m.size
    assert np.median(np.abs(d[m] - pair.truth[m])) < 0.3


def test_a_scene_scaled_down_keeps_its_truth_with_its_images(tmp_path):
    write_scene(tmp_path / "s", shape=(640, 800))
    (pair,) = rv.load(tmp_path / "s", scale=0.5)
    assert pair.left.shape == pair.right.shape == pair.truth.shape == (320, 400)
    assert pair.crop == rv.SMALL_CROP
    d, valid = rv.opencv_map(rv.matchers()["stereo_bm"], pair.left, pair.right)
    m = valid & (pair.truth > 0)
    m[:, :60] = False
    assert m.sum() > 0.5 * m.size
    assert np.median(np.abs(d[m] - pair.truth[m])) < 0.3          # ~10-14 px, halved
    assert (pair.truth[75:85, 90:105] == 0).all()                 # the hole, halved


@pytest.mark.parametrize("factor", [0.25, 0.3])
def test_downscaling_averages_the_truth_over_each_pixels_footprint(factor):
    full = plane((200, 240)).astype(np.float32)
    full[41, 81] = 0.0                                            # one unknown pixel
    grey = np.zeros(full.shape, np.uint8)
    left, right, truth = mb.downscale(grey, grey, full, factor)
    h, w = truth.shape
    assert (h, w) == left.shape == right.shape == (round(200 * factor), round(240 * factor))
    sx, sy = w / 240, h / 200
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    a, b, c = PLANE
    expected = sx * (a + b * ((xs + 0.5) / sx - 0.5) + c * ((ys + 0.5) / sy - 0.5))
    unknown = truth == 0
    assert 1 <= unknown.sum() <= 4                                # only around that pixel
    row, col = np.argwhere(unknown)[0]
    assert abs(row - 41 * sy) < 1.5 and abs(col - 81 * sx) < 1.5
    assert np.allclose(truth[~unknown], expected[~unknown], atol=1e-3)


def test_the_crop_is_the_heads_where_two_fit_each_way_else_256():
    assert rv.crop_for((1110, 1282)) == rv.CROP                   # Aloe's, as before
    assert rv.crop_for((497, 741)) == rv.SMALL_CROP == (256, 256)  # a 2014 scene, quarter
    assert rv.crop_for((959, 1282)) == rv.SMALL_CROP


def test_the_bench_scores_a_middlebury_scene_in_a_subdirectory(tmp_path):
    write_scene(tmp_path / "Synthetic-perfect")
    result = headd("bench", "vision", "--real", str(tmp_path), "--fixations", "2",
                   "--repeats", "2", "--no-plot", timeout=300)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["scale"] == 1.0 and list(out["pairs"]) == ["Synthetic-perfect"]
    pair = out["pairs"]["Synthetic-perfect"]
    assert len(pair["fixations"]) == 2 and pair["crop"] == [256, 256]
    for method in ("disparity_map", "stereo_bm", "stereo_sgbm"):
        s = pair["own_valid"][method]
        assert s["coverage"] > 0.3 and s["median_error_px"] < 0.3, (method, s)


def _truncated_pfm(d: Path) -> None:
    (d / "disp0.pfm").write_bytes((d / "disp0.pfm").read_bytes()[:1000])


def _nan_pfm(d: Path) -> None:
    write_pfm(d / "disp0.pfm", np.full((320, 400), np.nan, np.float32))


def _colour_pfm(d: Path) -> None:
    (d / "disp0.pfm").write_bytes(b"PF\n400 320\n-1\n" + bytes(400 * 320 * 12))


def _small_im1(d: Path) -> None:
    cv2.imwrite(str(d / "im1.png"), np.zeros((320, 399), np.uint8))


def _calib_width(d: Path) -> None:
    calib = d / "calib.txt"
    calib.write_text(calib.read_text().replace("width=400", "width=1600"))


def _no_ndisp(d: Path) -> None:
    calib = d / "calib.txt"
    calib.write_text(calib.read_text().replace("ndisp=64\n", ""))


BAD = {
    "missing calib": (lambda d: (d / "calib.txt").unlink(), "calib.txt", "missing"),
    "missing disparity": (lambda d: (d / "disp0.pfm").unlink(), "disp0.pfm", "missing"),
    "missing right": (lambda d: (d / "im1.png").unlink(), "im1.png", "missing"),
    "unreadable pfm": (_truncated_pfm, "disp0.pfm", "not a readable PFM"),
    "colour pfm": (_colour_pfm, "disp0.pfm", "one-channel"),
    "text for pfm": (lambda d: (d / "disp0.pfm").write_text("hello\n"), "disp0.pfm",
                     "its header is not"),
    "pfm too long": (lambda d: (d / "disp0.pfm").write_bytes(
        (d / "disp0.pfm").read_bytes() + bytes(4)), "disp0.pfm", "512004 bytes"),
    "calib not text": (lambda d: (d / "calib.txt").write_bytes(b"\xff\xfe\x00"),
                       "calib.txt", "not readable"),
    "left not an image": (lambda d: (d / "im0.png").write_bytes(b"not a png"), "im0.png",
                          "not a readable image"),
    "nan only": (_nan_pfm, "disp0.pfm", "no known disparity"),
    "size mismatch": (_small_im1, "im1.png", "399x320, but im0.png is 400x320"),
    "calib size": (_calib_width, "calib.txt", "width=1600"),
    "calib without ndisp": (_no_ndisp, "calib.txt", "ndisp"),
}


@pytest.mark.parametrize("fault", list(BAD))
def test_a_bad_scene_is_one_line_naming_its_file(tmp_path, fault):
    spoil, file, what = BAD[fault]
    write_scene(tmp_path / "s")
    spoil(tmp_path / "s")
    with pytest.raises(ConfigError, match=what) as err:
        rv.load(tmp_path)
    assert str(tmp_path / "s" / file) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("fault", ["unreadable pfm", "missing calib", "left not an image"])
def test_the_bench_says_a_bad_scene_in_one_line(tmp_path, fault):
    spoil, file, what = BAD[fault]
    write_scene(tmp_path)                                        # DIR itself the scene
    spoil(tmp_path)
    result = headd("bench", "vision", "--real", str(tmp_path), "--no-plot", timeout=60)
    assert result.returncode == 2 and result.stdout == ""
    assert str(tmp_path / file) in result.stderr and what in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


@pytest.mark.parametrize("scale", ["0", "1.5", "nan", "x"])
def test_a_scale_outside_zero_to_one_is_refused(tmp_path, scale):
    result = headd("bench", "vision", "--real", str(tmp_path), "--scale", scale, timeout=60)
    assert result.returncode == 2 and "--scale" in result.stderr
