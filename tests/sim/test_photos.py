"""Real photographs as the simulator's textures ([sim] textures = "photos"): crops of
opencv-doc's photographs, the same for the same seed, and the closed loop on them."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from headd.backends import check_assembly
from headd.cli import main
from headd.config import ConfigError, parse_config
from headd.drivers.model import HUMANOID
from headd.sim import photos
from headd.sim.photos import PHOTOS, PhotosMissing, grey_photo, require_photos
from headd.sim.scene import build_scene, lab_scene, linear_unit_scene, rail_objects

try:
    require_photos()
    HAVE_PHOTOS = True
except PhotosMissing:
    HAVE_PHOTOS = False
needs_photos = pytest.mark.skipif(not HAVE_PHOTOS, reason=f"opencv-doc's photographs are not "
                                  f"in {photos.PHOTO_DIRECTORY}: apt install opencv-doc")


def _source_of(block: np.ndarray) -> str | None:
    """The photograph ``block`` is a verbatim crop of (at one photo pixel a texel)."""
    for name in PHOTOS:
        photo = grey_photo(name)
        if photo.shape[0] < block.shape[0] or photo.shape[1] < block.shape[1]:
            continue
        sq = cv2.matchTemplate(photo.astype(np.float32), block.astype(np.float32),
                               cv2.TM_SQDIFF)
        if float(sq.min()) < 1e-3 * block.size:
            return name
    return None


@needs_photos
def test_the_lab_in_photos_is_photo_crops_the_same_for_a_seed_and_its_size_kept():
    scene, again, other = lab_scene(0, "photos"), lab_scene(0, "photos"), lab_scene(1, "photos")
    procedural = lab_scene(0)
    assert [s.name for s in scene.surfaces] == [s.name for s in procedural.surfaces]
    for s, p in zip(scene.surfaces, procedural.surfaces, strict=True):
        assert (s.width_mm, s.height_mm, s.texture.shape) == (p.width_mm, p.height_mm,
                                                              p.texture.shape)
    assert all(np.array_equal(a.texture, b.texture)
               for a, b in zip(scene.tiles, again.tiles, strict=True))
    assert not all(np.array_equal(a.texture, b.texture)
                   for a, b in zip(scene.tiles, other.tiles, strict=True))
    # The front wall's first block is a photograph's own pixels, not noise made like one.
    wall = next(s for s in scene.surfaces if s.name == "front wall").texture
    block = wall[:photos.PHOTO_BLOCK_TEXELS, :photos.PHOTO_BLOCK_TEXELS]
    assert _source_of(block[:200, :200]) is not None
    assert _source_of(procedural.surfaces[0].texture[:200, :200]) is None


@needs_photos
def test_photo_objects_keep_their_hue_and_the_photo_in_their_brightness():
    obj = rail_objects(0)[3]
    scene = linear_unit_scene(obj, 800.0, 0, "photos")
    face = scene.surfaces[0].texture
    hsv = cv2.cvtColor(face, cv2.COLOR_BGR2HSV)
    hue = hsv[..., 0].astype(int)
    assert np.mean(np.minimum(abs(hue - obj.hue), 180 - abs(hue - obj.hue)) <= 6) > 0.95
    procedural = linear_unit_scene(obj, 800.0, 0).surfaces[0].texture
    assert not np.array_equal(face, procedural)
    # The wall behind it is photographs too.
    wall = scene.surfaces[1].texture
    assert _source_of(wall[:200, :200]) is not None


def test_missing_photographs_are_one_line_naming_the_package(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(photos, "PHOTO_DIRECTORY", tmp_path)
    grey_photo.cache_clear()
    build_scene.cache_clear()
    with pytest.raises(PhotosMissing, match="apt install opencv-doc"):
        require_photos(tmp_path)
    code = main(["explore", "--scene", "lab", "--textures", "photos", "--json"])
    err = capsys.readouterr().err
    assert code != 0
    assert err.count("\n") == 1 and "apt install opencv-doc" in err, err
    grey_photo.cache_clear()
    build_scene.cache_clear()


def test_the_config_key_takes_the_two_sets_and_names_a_wrong_one():
    assert parse_config({"sim": {"textures": "photos"}}).sim.textures == "photos"
    assert parse_config({}).sim.textures == "procedural"
    check_assembly(parse_config({"sim": {"textures": "photos"}}))
    # The config holds the string; the assembly checks it against the simulator's sets.
    wrong = parse_config({"sim": {"textures": "photo"}})
    with pytest.raises(ConfigError, match=r"sim\.textures.*procedural.*photos"):
        check_assembly(wrong)


@needs_photos
def test_the_loop_measures_the_lab_in_photos(tmp_path):
    """One view of the closed loop on the photo-textured lab: fixations converge and
    their depths agree with the scene's truth (the loop's figures, beside the procedural
    lab's, are in docs/calibration.md)."""
    from headd.explorer import Explorer, ExploreSettings
    from headd.simrig import SimRig

    with SimRig.build("lab", textures="photos") as rig:
        result = Explorer(rig.motion, rig.cameras, rig.model, rig.clock,
                          ExploreSettings(azimuth=(-12.0, -8.0), elevation=(0.0, 0.0)),
                          truth=rig.truth).explore()
    errors = [p.relative_error for p in result.points if p.relative_error is not None]
    assert errors, result.outcome
    assert max(errors) < 0.01


def test_linear_unit_refuses_an_unknown_texture_set():
    from headd.experiments.linear_unit import run_linear_unit

    with pytest.raises(ValueError, match="unknown textures 'photo'"):
        run_linear_unit(positions=1, objects=1, textures="photo", model=HUMANOID, workers=1)


@needs_photos
def test_the_daemons_simulated_cameras_show_the_scene_in_the_configured_textures():
    from headd.backends import make_cameras, make_motion

    config = parse_config({"sim": {"textures": "photos"}})
    cameras = make_cameras(config, make_motion(config))
    photo_lab, procedural_lab = lab_scene(0, "photos"), lab_scene(0)
    shown = [t.texture for t in cameras.scene.tiles]
    assert all(np.array_equal(a, t.texture) for a, t in zip(shown, photo_lab.tiles, strict=True))
    assert not np.array_equal(shown[0], procedural_lab.tiles[0].texture)


@needs_photos
def test_the_linear_unit_runs_on_photo_objects_and_its_fixations_converge_on_a_textured_one():
    from headd.experiments.linear_unit import run_linear_unit

    samples = run_linear_unit(positions=2, objects=1, textures="photos", workers=1)
    assert len(samples) == 2
    for s in samples:
        assert s.cycles > 0, s.reason
        # Vergence within the carrier's placement error (+-30 mm) and a margin.
        assert abs(s.estimates["vergence"] - s.platform_mm) < 60.0


def test_textures_on_the_daemons_explore_is_refused_in_one_line(capsys):
    """The daemon's cameras are textured by its own config, not by its client."""
    assert main(["explore", "--textures", "photos"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--textures goes with --scene" in err, err
