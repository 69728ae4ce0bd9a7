"""Loading G1 robot models as `mujoco.MjSpec`, ready to attach into the plant world.

The default is the project's own primitive-geometry model (fleet/assets/g1.xml);
a user's own G1 MJCF (e.g. Unitree's mesh-based files) works too: its floor,
lights and scenery assets are stripped so that several robots can be attached
into one world.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import mujoco

from shared.g1 import G1_JOINT_NAMES, G1_LEG_JOINT_NAMES

__all__ = ["G1_JOINT_NAMES", "G1_XML_PATH", "attach_g1", "find_root_body", "load_g1_spec"]

G1_XML_PATH: Path = Path(__file__).resolve().parent / "assets" / "g1.xml"
"""The project's own G1 MJCF."""


def load_g1_spec(path: str | Path | None = None) -> mujoco.MjSpec:
    """Load a G1 MJCF as a spec that can be attached into a world.

    `<include>`s and mesh directories are resolved relative to the file (the
    spec remembers its directory, so meshes are still found after attaching).
    Geoms and lights attached directly to the worldbody (floors, scene lights)
    are deleted, together with textures and materials nothing uses anymore
    (ground plane, skybox).

    Args:
        path: MJCF file; None loads fleet/assets/g1.xml.

    Returns:
        The spec, names unprefixed.

    Raises:
        ValueError: If the file cannot be parsed, has no root body with a free
            joint, or lacks any of the G1 leg joints (the message names them).
    """
    path = Path(path) if path is not None else G1_XML_PATH
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises plain ValueError/Exception subclasses
        raise ValueError(f"cannot load G1 model {path}: {exc}") from exc
    _strip_scenery(spec)
    _validate(spec, path)
    return spec


def find_root_body(spec: mujoco.MjSpec) -> mujoco.MjsBody | None:
    """The first child of the worldbody that has a free joint, or None."""
    for body in spec.worldbody.bodies:
        if any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in body.joints):
            return body
    return None


def attach_g1(
    world: mujoco.MjSpec,
    robot: mujoco.MjSpec,
    prefix: str,
    xy: Sequence[float] = (0.0, 0.0),
    yaw: float = 0.0,
) -> mujoco.MjsFrame:
    """Attach a copy of a robot spec into a world at a ground pose.

    The robot is attached under a new worldbody frame at (x, y, 0) rotated by
    `yaw`; the root body keeps its own height offset from the robot file, so the
    feet stay on the floor. A copy is attached because a spec can be attached
    by reference only once.

    Args:
        world: The world spec, modified in place.
        robot: A spec from `load_g1_spec` (not modified).
        prefix: Name prefix, e.g. "g1_0/".
        xy: Ground position (m).
        yaw: Heading (rad, about +z).

    Returns:
        The frame holding the robot.
    """
    frame = world.worldbody.add_frame(
        pos=[float(xy[0]), float(xy[1]), 0.0],
        quat=[math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)],
    )
    world.attach(robot.copy(), prefix=prefix, frame=frame)
    return frame


def _strip_scenery(spec: mujoco.MjSpec) -> None:
    """Delete world-level geoms and lights and the textures/materials left unused."""
    for geom in list(spec.worldbody.geoms):
        spec.delete(geom)
    for light in list(spec.worldbody.lights):
        spec.delete(light)
    used_materials = {g.material for g in spec.geoms if g.material}
    used_materials |= {s.material for s in spec.sites if s.material}
    for material in list(spec.materials):
        if material.name not in used_materials:
            spec.delete(material)
    # Textures only matter through materials (a skybox would be duplicated per robot).
    used_textures = {t for m in spec.materials for t in m.textures if t}
    for texture in list(spec.textures):
        if texture.name not in used_textures:
            spec.delete(texture)


def _validate(spec: mujoco.MjSpec, path: Path) -> None:
    """Raise ValueError unless the spec has a free-joint root body and all leg joints."""
    if find_root_body(spec) is None:
        roots = [b.name for b in spec.worldbody.bodies]
        raise ValueError(
            f"{path}: not a G1 model: no root body with a free joint (floating base); "
            f"worldbody children: {roots}"
        )
    names = {j.name for j in spec.joints}
    missing = [n for n in G1_LEG_JOINT_NAMES if n not in names]
    if missing:
        raise ValueError(f"{path}: not a G1 model: missing leg joints {missing}")
