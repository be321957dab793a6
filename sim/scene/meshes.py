"""Triangle meshes of the scene (trimesh): the tilted board, its support post and the floor.

The same :class:`Part` meshes go to Mitsuba (:mod:`laserbench.sim.render.backend`) and to the ray caster that
makes the ground truth (:mod:`laserbench.sim.truth`), so that a dot falling off the board's edge onto the
floor does so in both. World frame e3 down; the floor is z = 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh

from laserbench.algorithms.errors import BadInput
from laserbench.algorithms.frames import exp_so3

from laserbench.sim.scene.description import FloorSpec, PlatformSpec, Scene
from laserbench.sim.scene.textures import TextureMap, make_texture

#: Side of the support post's square section, m.
POST_SIDE_M = 0.08


@dataclass(frozen=True, eq=False)
class Part:
    """One mesh of the scene.

    Attributes
    ----------
    name : unique object name (``board``, ``post``, ``floor``).
    surface : truth label of the surface: ``platform`` or ``floor`` (the post counts as floor:
        a dot on it is on neither landing surface, labelled ``floor`` with ``part = post``).
    vertices : (n, 3) world positions, m.
    faces : (m, 3) vertex indices, counter-clockwise seen from outside (outward normals).
    uv : (n, 2) texture coordinates (texture repeats outside [0, 1]).
    texture : the :class:`~laserbench.sim.scene.textures.TextureMap` laid on it.
    """

    name: str
    surface: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    texture: TextureMap

    @cached_property
    def trimesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def tilt_rotation(platform: PlatformSpec) -> np.ndarray:
    """Rotation (3, 3) taking e3 to the board's p3: about k = (-sin phi, cos phi, 0) by theta."""
    th, ph = math.radians(platform.inclination_deg), math.radians(platform.azimuth_deg)
    return exp_so3(th * np.array([-math.sin(ph), math.cos(ph), 0.0]))


def board_part(platform: PlatformSpec) -> Part:
    """The board: a box a x b x t whose top face (local z = 0) is the landing plane."""
    a, b = platform.size_m
    t = platform.thickness_m
    box = trimesh.creation.box(extents=(a, b, t))
    local = np.asarray(box.vertices) + np.array([0.0, 0.0, t / 2])  # top face at z = 0, body below
    R = tilt_rotation(platform)
    verts = local @ R.T + platform.top_centre
    if np.max(verts[:, 2]) >= 0.0:
        lowest = float(np.max(verts[:, 2]) - platform.top_centre[2])
        raise BadInput(f"the tilted board reaches the floor; use a height above {lowest:.3f} m",
                       field="platform.height_m")
    uv = np.stack([local[:, 0] / a + 0.5, local[:, 1] / b + 0.5], axis=1)
    tex = make_texture(platform.texture, platform.texture_seed, tile_m=max(a, b))
    return Part("board", "platform", verts, np.asarray(box.faces), uv, tex)


def post_part(platform: PlatformSpec, board: Part) -> Part:
    """Square post from the floor to the underside of the board's centre."""
    p3 = platform.p3
    under = platform.top_centre + platform.thickness_m * p3  # underside centre
    top_z = float(under[2]) + 0.5 * POST_SIDE_M * math.tan(math.radians(platform.inclination_deg))
    height = -top_z
    box = trimesh.creation.box(extents=(POST_SIDE_M, POST_SIDE_M, height))
    verts = np.asarray(box.vertices) + np.array([under[0], under[1], -height / 2])
    uv = np.stack([verts[:, 0] + verts[:, 2], verts[:, 1] + verts[:, 2]], axis=1)
    return Part("post", "floor", verts, np.asarray(box.faces), uv, board.texture)


def floor_part(floor: FloorSpec, centre: tuple[float, float]) -> Part:
    """The floor plane z = 0, a square of side ``floor.size_m`` with outward normal -e3 (up)."""
    s = floor.size_m / 2
    cx, cy = centre
    verts = np.array([[cx - s, cy - s, 0], [cx + s, cy - s, 0], [cx + s, cy + s, 0],
                      [cx - s, cy + s, 0]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 3, 2]])  # normal (b - a) x (c - a) points to -z
    tex = make_texture(floor.texture, floor.texture_seed)
    uv = verts[:, :2] / tex.tile_m
    return Part("floor", "floor", verts, faces, uv, tex)


def scene_parts(scene: Scene) -> list[Part]:
    """All meshes of ``scene``: board, optional post, floor."""
    board = board_part(scene.platform)
    parts = [board]
    if scene.platform.support:
        parts.append(post_part(scene.platform, board))
    parts.append(floor_part(scene.floor, scene.platform.centre_m))
    return parts
