"""The head lidar and its person finder on the default plant: how far a person is found, how fast.

One person stands at a seeded random free point; one robot stands at a seeded random free
point 1-20 m from them. Per pose: the simulator casts the robot's scan (`fleet.lidar`) and
`LidarPeople.find` looks for unmapped person-sized things in it. A person is found when a
thing lies within 0.5 m of them; a thing farther from them is a false find. Recall counts only
the poses with a clear line from the lidar to the person (nothing of the plant in between, by
a ray cast without the person), so it measures the finder, not the walls. The same poses with
nobody on the floor count false finds too. Times are medians on one core.

    python -m bench.bench_lidar --poses 2000 --seed 0 [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time

import mujoco
import numpy as np
from tqdm import tqdm

from fleet.hazards.manager import Hazards
from fleet.hazards.people import PersonSpec
from fleet.lidar import Lidar, LidarConfig
from fleet.scenarios import intruder_appearance
from fleet.world import build_world
from robot_agent.perception.lidar_people import LidarPeople
from robot_agent.planning.occupancy import OccupancyGrid
from shared.facility import load_facility

FOUND_M = 0.5
BANDS = ((1, 5), (5, 10), (10, 15), (15, 20))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--poses", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    facility = load_facility("default")
    world = build_world(facility, ["g1_0"])
    model, data = world.model, mujoco.MjData(world.model)
    hazards = Hazards(world)
    lidar = Lidar(model, LidarConfig(), np.random.default_rng(args.seed))
    static = OccupancyGrid.from_polygons(*facility.bounds, facility.obstacle_footprints(), 0.1)
    finder = LidarPeople(static)
    rng = np.random.default_rng(args.seed)
    spec = PersonSpec("bench_person", "unknown", None, intruder_appearance(rng), authorized=False)

    def free_point() -> tuple[float, float]:
        while True:
            x, y = rng.uniform(1, 59), rng.uniform(1, 39)
            if not static.data[static.world_to_cell(x, y)] and not static.data[static.world_to_cell(x + 0.4, y)]:
                return float(x), float(y)

    rows, cast_ms, find_ms, empty_false = [], [], [], 0
    gid = np.zeros(1, np.int32)
    for _ in tqdm(range(args.poses), desc="lidar poses", unit="pose"):
        person = free_point()
        while True:
            robot = free_point()
            if 1.0 <= math.dist(robot, person) <= 20.0:
                break
        yaw = float(rng.uniform(-math.pi, math.pi))
        if "bench_person" in hazards.people:
            hazards.remove_person("bench_person")
        hazards.update(data, 0.0)
        mujoco.mj_kinematics(model, data)
        d = np.array([person[0] - robot[0], person[1] - robot[1], 0.0])
        rng_m = float(np.linalg.norm(d))
        hit = mujoco.mj_ray(model, data, np.array([*robot, lidar.config.height]), d / rng_m,
                            np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, gid)
        clear = hit < 0 or hit > rng_m
        empty_false += len(finder.find(lidar.scan(data, "g1_0", *robot, yaw, 0.0)))
        hazards.add_standing_person(spec, *person, yaw=0.0)
        hazards.update(data, 0.0)
        mujoco.mj_kinematics(model, data)
        t0 = time.perf_counter()
        scan = lidar.scan(data, "g1_0", *robot, yaw, 0.0)
        t1 = time.perf_counter()
        things = finder.find(scan)
        t2 = time.perf_counter()
        cast_ms.append((t1 - t0) * 1e3)
        find_ms.append((t2 - t1) * 1e3)
        found = any(math.dist(t, person) <= FOUND_M for t in things)
        rows.append((rng_m, clear, found, sum(math.dist(t, person) > FOUND_M for t in things)))
    bands = []
    for lo, hi in BANDS:
        sel = [r for r in rows if lo <= r[0] < hi and r[1]]
        bands.append({"range_m": [lo, hi], "clear_poses": len(sel),
                      "recall": sum(r[2] for r in sel) / len(sel) if sel else None})
    result = {
        "command": " ".join(["python -m bench.bench_lidar", *sys.argv[1:]]),
        "machine": f"{platform.machine()}, {platform.python_version()}, mujoco {mujoco.__version__}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "poses": args.poses, "beams": lidar.config.beams, "bands": bands,
        "false_finds_with_person": sum(r[3] for r in rows), "false_finds_empty_plant": empty_false,
        "cast_ms_median": float(np.median(cast_ms)), "find_ms_median": float(np.median(find_ms)),
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
