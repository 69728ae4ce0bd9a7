"""Reasoning latency: how long the planner (and the rule baseline) take per decision.

Run from the repository root::

    python -m bench.bench_reasoning [--repeats 5] [--json out.json]

Each scenario is a whole response on the in-memory plant of the decision tests
(tests/robot_agent/decision/fakes.py: the real facility, tools, tracks, stages, baselines
and routes; a fake BMS and radio): fires on the production floor, in chemical storage and
at switchgear, a fire with its suppression offline, one whose first standoff points are
blocked, a stuck valve that resets, one that does not respond, an intruder. The time of a
decision is what `Response` records as a step's elapsed_ms: the reasoner's `decide` only,
not the tool it chose. The paper's ReAct module takes 0.72-1.23 s per decision; the goal
here is under 50 ms at the 95th percentile. One core: BLAS threads are capped before numpy
loads and the process is pinned where the OS allows.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # must precede the numpy import to take effect

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from robot_agent.decision.context import Identity, Incident  # noqa: E402
from robot_agent.decision.orchestra import ToolOrchestra, default_orchestra  # noqa: E402
from robot_agent.decision.reasoners import make_reasoner  # noqa: E402
from shared.facility import load_facility  # noqa: E402
from tests.robot_agent.decision.fakes import (  # noqa: E402
    FakePlant, fire_scene, intruder_scene, pipe_scene, run_response,
)

FACILITY = load_facility("default")
Scene = Callable[[Path], tuple[FakePlant, Incident]]


def _offline(scene: Scene, system: str) -> Scene:
    def build(tmp: Path) -> tuple[FakePlant, Incident]:
        plant, inc = scene(tmp)
        plant.systems[system] = replace(plant.systems[system], online=False)
        return plant, inc
    return build


def _blocked(tmp: Path) -> tuple[FakePlant, Incident]:
    plant, inc = fire_scene(FACILITY, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))
    ring = default_orchestra().call("knowledge_facility_map", {"x": 13.0, "y": 10.2, "radius_m": 1.0,
                                                               "standoff_m": 5.0}, plant.context())
    reachable = [tuple(p["xy"]) for p in ring.data["standoff_points"] if p["route_m"] is not None]
    plant.blocked_goals, plant.blocked_midway = {reachable[0]}, {reachable[1]}
    return plant, inc


def _unresponsive(tmp: Path) -> tuple[FakePlant, Incident]:
    plant, inc = pipe_scene(FACILITY, tmp, "valve_oil_02")
    plant.unresponsive.add("valve_oil_02")
    return plant, inc


def _production(tmp: Path) -> tuple[FakePlant, Incident]:
    return fire_scene(FACILITY, (13.0, 10.2), "production_floor", "circuit_cnc_a", (16.0, 10.5, math.pi))


SCENES: dict[str, Scene] = {
    "fire, production floor": _production,
    "fire, chemical storage (hazmat)": lambda tmp: fire_scene(FACILITY, (50.0, 31.5), "chemical_storage", None,
                                                              (47.0, 32.0, 0.0)),
    "fire, switchgear (electrical)": lambda tmp: fire_scene(FACILITY, (57.9, 4.0), "electrical_room",
                                                            "circuit_utilities", (52.5, 4.0, 0.0)),
    "fire, suppression offline": _offline(lambda tmp: fire_scene(
        FACILITY, (13.0, 10.2), "production_floor", "circuit_cnc_a", (18.5, 10.5, math.pi), s=0.08),
        "sprinklers_production"),
    "fire, standoff blocked": _blocked,
    "pipe, stuck valve": lambda tmp: pipe_scene(FACILITY, tmp, "valve_oil_01"),
    "pipe, valve not responding": _unresponsive,
    "intruder, night": lambda tmp: intruder_scene(FACILITY, 23.0, Identity(None, None, False, 4, 0.3)),
}


class TimedOrchestra(ToolOrchestra):
    """The 23 tools, each call timed (wall ms by tool name)."""

    def __init__(self) -> None:
        super().__init__(default_orchestra().get(n) for n in default_orchestra().names)
        self.ms: dict[str, list[float]] = {}

    def call(self, name, arguments, ctx):
        t0 = time.perf_counter()
        try:
            return super().call(name, arguments, ctx)
        finally:
            self.ms.setdefault(name, []).append((time.perf_counter() - t0) * 1000.0)


def percentiles(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"decisions": len(ms), "p50_ms": float(np.percentile(a, 50)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max())}


def bench(reasoner: str, repeats: int) -> dict:
    per_scene, every, tools = {}, [], TimedOrchestra()
    for name, scene in SCENES.items():
        ms, outcomes, wall = [], [], 0.0
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                plant, inc = scene(Path(tmp))
                t0 = time.perf_counter()
                r = run_response(plant, inc, make_reasoner(reasoner), 900, orchestra=tools)
                wall += time.perf_counter() - t0
            ms += [s.elapsed_ms for s in r.steps]
            outcomes.append(r.outcome)
        per_scene[name] = {**percentiles(ms), "outcomes": sorted(set(outcomes)), "steps": len(r.steps),
                           "sim_s": round(r.steps[-1].stamp - inc.opened_at, 1),
                           "response_wall_s": wall / repeats}
        every += ms
    return {"all": percentiles(every), "scenes": per_scene,
            "tools": {name: percentiles(ms) for name, ms in sorted(tools.ms.items())}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.bench_reasoning", description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="runs of each scenario")
    p.add_argument("--json", type=Path, default=None, help="write the results here too")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats must be at least 1")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    results = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
               "repeats": args.repeats, "planner": bench("planner", args.repeats), "rule": bench("rule", args.repeats)}
    print("| reasoner | scenario | decisions | p50 ms | p95 ms | max ms | outcome | steps | sim s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for reasoner in ("planner", "rule"):
        for name, r in results[reasoner]["scenes"].items():
            print(f"| {reasoner} | {name} | {r['decisions']} | {r['p50_ms']:.2f} | {r['p95_ms']:.2f} | "
                  f"{r['max_ms']:.2f} | {', '.join(r['outcomes'])} | {r['steps']} | {r['sim_s']:g} |")
        a = results[reasoner]["all"]
        print(f"| {reasoner} | **all** | {a['decisions']} | {a['p50_ms']:.2f} | **{a['p95_ms']:.2f}** | "
              f"{a['max_ms']:.2f} | | | |")
    print("\n| tool (planner runs) | calls | p50 ms | p95 ms | max ms |\n|---|---|---|---|---|")
    for name, t in results["planner"]["tools"].items():
        print(f"| `{name}` | {t['decisions']} | {t['p50_ms']:.2f} | {t['p95_ms']:.2f} | {t['max_ms']:.2f} |")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
