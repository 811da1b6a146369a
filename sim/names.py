"""The simulator's scenes and the ways of texturing them, by name: what a config and the
command line may give (``[cameras] scene``, ``[sim] textures``). Apart from
:mod:`headd.sim.scene`, which builds them, so that a command's parser lists them without
loading OpenCV and numpy."""

from __future__ import annotations

SCENES = ("lab", "plane", "blank", "board")
# How the scenes are textured ([sim] textures): each texture by its own procedure, or
# every one but "plain" by crops of real photographs (headd.sim.photos).
TEXTURE_SETS = ("procedural", "photos")
