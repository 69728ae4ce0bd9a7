"""The thermal fire finder on simulator frames: how often it places a fire, how well, how fast.

Fires burn on machines of the default plant (one at a time, each at a random stage-2 to
stage-3 moment, and before that at a random moment of its incipient stage: heat, no flame);
one robot stands at seeded random free poses 2-20 m from the fire, facing it within +-20 deg,
and its thermal camera renders. Per view: the fires `ThermalFireFinder.find` returns, scored
against the truth (placed within 0.5 m of the burning machine's centre, or a false placement),
and the finder's time on one core. Views of the plant with no fire at all (the same poses,
before ignition) count false placements too.

    python -m bench.bench_thermal_fire --views 300 --seed 0 [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time

import numpy as np
from tqdm import tqdm

from fleet.dataset import Scene
from robot_agent.perception.thermal import decode_frame
from robot_agent.perception.thermal_fire import ThermalFireFinder
from shared.facility import load_facility

MACHINES = ("cnc_02", "cnc_07", "press_01", "compressor_01", "transformer_01", "conveyor_b")
PLACED_M = 0.5


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--views", type=int, default=300, help="views with a fire (as many without)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    if args.views < 1:
        p.error("--views must be at least 1")
    facility = load_facility("default")
    finder = ThermalFireFinder(facility)
    rng = np.random.default_rng(args.seed)
    rows = {"fire": [], "incipient": [], "none": []}
    per_machine = -(-args.views // len(MACHINES))
    with tqdm(total=per_machine * len(MACHINES) * len(rows), unit="view") as bar:
        for m, machine in enumerate(MACHINES):
            scene = Scene(args.seed * 100 + m, 1, 160, 120, True, facility)
            center = next(e.center for e in facility.equipment if e.id == machine)
            poses = [pose for pose in (scene.pose_towards(center, 2.0, 20.0, yaw_jitter=math.radians(20))
                                       for _ in range(per_machine)) if pose is not None]
            scene.hazards.ignite(machine, at=100.0, fire_id="fire_0", alpha=0.1876, peak_kw=800.0, incipient_s=20.0)
            for kind, times in (("none", [50.0] * len(poses)),
                                ("incipient", sorted(rng.uniform(101.0, 119.0, len(poses)))),
                                ("fire", sorted(rng.uniform(125.0, 200.0, len(poses))))):
                for (x, y, yaw, d), t in zip(poses, times):
                    scene.place(x, y, yaw)
                    scene.set_time(float(t))
                    hz, sim = scene.hazards, scene.sim
                    frame = sim.thermal.capture(sim.data, scene.robot, float(t), hz.geom_temperatures(sim.data),
                                                hz.emissivity, hz.ambient, hz.puffs)
                    temp = decode_frame(frame)
                    t0 = time.perf_counter()
                    fires = finder.find(temp, frame.intrinsics, frame.camera_position, frame.camera_rotation)
                    ms = (time.perf_counter() - t0) * 1000.0
                    placed = [f for f in fires if math.dist(f.position[:2], center) <= PLACED_M] if kind != "none" else []
                    rows[kind].append({"machine": machine, "distance_m": round(d, 2),
                                       "flames_in_view": bool((temp >= finder.config.flame_c).sum()),
                                       "placed": bool(placed), "false": len(fires) - len(placed),
                                       "false_on": [f.equipment or "floor" for f in fires if f not in placed], "ms": ms})
                    bar.update()
            scene.close()
    fire, incipient = rows["fire"], rows["incipient"]
    times_ms = [r["ms"] for r in fire + incipient + rows["none"]]
    in_view = [r for r in fire if r["flames_in_view"]]
    result = {
        "command": " ".join([sys.executable.rsplit("/", 1)[-1], "-m", "bench.bench_thermal_fire", *sys.argv[1:]]),
        "machine": f"{platform.node()} {platform.machine()}, {platform.processor() or 'cpu'}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "views_with_fire": len(fire), "views_without": len(rows["none"]),
        "flames_in_view": len(in_view),
        "placed_within_0_5_m": sum(r["placed"] for r in in_view),
        "false_placements_with_fire": sum(r["false"] for r in fire),
        "false_placements_without_fire": sum(r["false"] for r in rows["none"]),
        "false_placed_on": {kind: sorted(e for r in rs for e in r["false_on"]) for kind, rs in rows.items()},
        "incipient_views": len(incipient),
        "incipient_placed_within_0_5_m": sum(r["placed"] for r in incipient),
        "false_placements_incipient": sum(r["false"] for r in incipient),
        "incipient_placed_by_machine": {m: [sum(r["placed"] for r in incipient if r["machine"] == m),
                                            sum(1 for r in incipient if r["machine"] == m)] for m in MACHINES},
        "incipient_placed_by_distance": {f"{lo}-{lo + 5} m": [sum(r["placed"] for r in incipient if lo <= r["distance_m"] < lo + 5),
                                                              sum(1 for r in incipient if lo <= r["distance_m"] < lo + 5)]
                                         for lo in (0, 5, 10, 15)},
        "placed_by_distance": {f"{lo}-{lo + 5} m": [sum(r["placed"] for r in in_view if lo <= r["distance_m"] < lo + 5),
                                                    sum(1 for r in in_view if lo <= r["distance_m"] < lo + 5)]
                               for lo in (0, 5, 10, 15)},
        "find_ms": {"median": round(float(np.median(times_ms)), 2), "p90": round(float(np.percentile(times_ms, 90)), 2),
                    "max": round(float(np.max(times_ms)), 2)},
        "find_ms_with_flames": round(float(np.median([r["ms"] for r in in_view] or [0.0])), 2),
        "find_ms_without_fire": round(float(np.median([r["ms"] for r in rows["none"]])), 2),
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
