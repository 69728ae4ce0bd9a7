"""A user's own G1 MJCF loads through --g1-model: Unitree's files build into the plant and walk."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from fleet.locomotion import make_locomotion
from fleet.world import build_world
from shared.facility import parse_facility
from tests.fleet.test_locomotion import ROOM

REFERENCE = (Path(__file__).resolve().parents[2] / ".." / "shared" / "reference" / "unitree_g1").resolve()
needs_reference = pytest.mark.skipif(not REFERENCE.is_dir(),
                                     reason=f"Unitree's G1 model is not at {REFERENCE}")


@needs_reference
@pytest.mark.parametrize("name", ["g1_29dof.xml", "scene_12dof.xml"])
def test_unitree_model_builds_and_walks_in_the_plant(name: str) -> None:
    world = build_world(parse_facility(ROOM), ["g1_0", "g1_1"], g1_model=str(REFERENCE / name))
    data = mujoco.MjData(world.model)
    loc = make_locomotion("kinematic", world, data, rng=np.random.default_rng(0))
    start = loc.state("g1_0").x
    loc.command("g1_0", 0.5, 0.0, 0.0)
    for _ in range(40):
        loc.step(0.05)
    assert loc.state("g1_0").x - start > 0.5
    assert loc.collisions("g1_0") == 0
    assert world.index.robot("g1_1").camera_id >= 0  # a head camera, added where the file has none
