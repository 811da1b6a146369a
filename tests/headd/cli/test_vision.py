"""``headd vision``, run as a user would."""

from __future__ import annotations

import json

from tests.conftest import headd


def test_vision_writes_the_figures_for_an_image_pair(tmp_path):
    import cv2

    from headd.vision.synthetic import shifted_pair, to_uint8

    left, right = (to_uint8(x) for x in shifted_pair(6.0, seed=2))
    cv2.imwrite(str(tmp_path / "left.png"), left)
    cv2.imwrite(str(tmp_path / "right.png"), right)
    out = tmp_path / "figures"
    result = headd("vision", str(tmp_path / "left.png"), str(tmp_path / "right.png"),
                   "--out", str(out))
    assert result.returncode == 0, result.stderr
    files = json.loads(result.stdout)["files"]
    for level in range(6):
        for kind in ("magnitude", "phase", "confidence", "disparity", "scanline"):
            assert f"level{level}_{kind}.png" in files
    overview = cv2.imread(str(out / "overview.png"))
    assert overview is not None and overview.shape == (6 * 240, 5 * 256, 3)
    dense = cv2.imread(str(out / "dense_disparity.png"))
    assert dense.shape[:2] == (480, 512) and dense.any()


def test_vision_says_what_is_wrong_with_its_input(tmp_path):
    result = headd("vision", str(tmp_path / "nope.png"), str(tmp_path / "nope.png"),
                   "--out", str(tmp_path))
    assert result.returncode == 2 and "cannot read image" in result.stderr
    result = headd("vision", "--out", str(tmp_path))
    assert result.returncode == 2 and "LEFT and RIGHT" in result.stderr
