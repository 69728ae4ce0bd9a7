"""Planning benchmarks: D* Lite incremental replans vs A* from scratch, the MPPI rate, and a
zone closed and reopened for a discharge (a fresh search against D* Lite's repair).

Run from the repository root::

    python -m bench.bench_planning [--replans 30] [--mppi-iters 300] [--json out.json]

Everything runs on one core: BLAS threads are capped before numpy loads and the
process is pinned to a single CPU where the OS allows.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # must precede the numpy import to take effect

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402

import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from robot_agent.planning.astar import Cell, astar  # noqa: E402
from robot_agent.planning.dstar_lite import DStarLite  # noqa: E402
from robot_agent.planning.mppi import MPPI, MPPIConfig  # noqa: E402
from robot_agent.planning.navigator import FRESH_SEARCH_CELLS, Navigator  # noqa: E402
from robot_agent.planning.obstacle_layer import ObstacleLayer  # noqa: E402
from robot_agent.planning.occupancy import OccupancyGrid  # noqa: E402
from robot_agent.planning.zone_cells import ZoneCells  # noqa: E402
from shared.facility import load_facility  # noqa: E402

ROWS, COLS, RES = 300, 400, 0.1  # a 40 m x 30 m floor


@dataclass
class ReplanResult:
    replans: int
    changed_cells_median: float
    dstar_initial_s: float
    dstar_replan_median_s: float
    astar_median_s: float
    speedup: float


@dataclass
class MPPIResult:
    samples: int
    steps: int
    iterations: int
    median_s: float
    p90_s: float
    rate_hz: float


@dataclass
class ZoneClosureResult:
    cases: int
    changed_cells_median: float
    close_median_s: float
    close_max_s: float
    reopen_median_s: float
    reopen_max_s: float
    repair_close_median_s: float
    repair_close_max_s: float
    repair_reopen_median_s: float
    repair_reopen_max_s: float
    speedup_close_max: float
    speedup_reopen_max: float


def warehouse(seed: int = 0) -> npt.NDArray[np.bool_]:
    """Shelf rows with cross aisles plus scattered machines, walled in."""
    rng = np.random.default_rng(seed)
    grid = np.zeros((ROWS, COLS), dtype=bool)
    grid[[0, -1], :] = grid[:, [0, -1]] = True
    for r in range(30, ROWS - 30, 40):
        for c in range(20, COLS - 60, 90):
            grid[r : r + 12, c : c + 70] = True  # a 7 m x 1.2 m shelf
    for _ in range(40):
        r, c = rng.integers(5, ROWS - 15), rng.integers(5, COLS - 15)
        grid[r : r + rng.integers(3, 10), c : c + rng.integers(3, 10)] = True
    return grid


def bench_replan(replans: int, seed: int = 0) -> ReplanResult:
    """An obstacle appears on the path a metre ahead of the robot, every step.

    The previous obstacle is cleared at the same time (it walked off), so each
    replan sees ~10-20 changed cells next to the robot. D* Lite's time covers
    update_start + update_cells + path(); A*'s covers a full search and path.
    """
    grid = warehouse(seed)
    start, goal = (5, 5), (ROWS - 6, COLS - 6)
    t0 = time.perf_counter()
    planner = DStarLite(grid, start, goal, RES)
    path = planner.path()
    initial = time.perf_counter() - t0

    dstar_times, astar_times, changed_counts = [], [], []
    previous: list[Cell] = []
    for _ in range(replans):
        if len(path) < 20:
            break
        robot = path[4]
        r, c = path[12]
        blob = [(r + dr, c + dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (r + dr, c + dc) != goal]
        changed = {cell: False for cell in previous if grid[cell]}
        changed.update({cell: True for cell in blob if not grid[cell]})
        for cell, occupied in changed.items():
            grid[cell] = occupied
        previous = blob
        changed_counts.append(len(changed))

        t0 = time.perf_counter()
        planner.update_start(robot)
        planner.update_cells(changed)
        path = planner.path()
        dstar_times.append(time.perf_counter() - t0)

        t0 = time.perf_counter()
        _, reference = astar(grid, robot, goal, RES)
        astar_times.append(time.perf_counter() - t0)
        if not math.isclose(planner.path_cost(), reference, rel_tol=1e-9):
            raise AssertionError(f"D* Lite cost {planner.path_cost()} != A* cost {reference}")

    d, a = statistics.median(dstar_times), statistics.median(astar_times)
    return ReplanResult(len(dstar_times), statistics.median(changed_counts), initial, d, a, a / d)


def bench_mppi(iterations: int, seed: int = 0) -> MPPIResult:
    """Closed-loop MPPI along an A* path through the warehouse, default config."""
    occupied = warehouse(seed)
    costmap = OccupancyGrid(occupied, RES)
    start, goal = (1.0, 1.0), (38.5, 28.5)
    inflated = costmap.inflated(0.45).data
    cells, _ = astar(inflated, costmap.world_to_cell(*start), costmap.world_to_cell(*goal), RES)
    path = costmap.cells_to_world(cells)
    controller = MPPI(MPPIConfig(seed=seed))
    cfg = controller.config
    state, velocity = np.array([*start, 0.0]), (0.0, 0.0, 0.0)
    times = []
    for i in range(iterations + 10):
        t0 = time.perf_counter()
        velocity, _ = controller.compute(state, velocity, path, goal, costmap)
        if i >= 10:  # the first calls build caches and warm the sequence
            times.append(time.perf_counter() - t0)
        vx, vy, wz = velocity
        c, s = math.cos(state[2]), math.sin(state[2])
        state = state + cfg.model_dt * np.array([vx * c - vy * s, vx * s + vy * c, wz])
    median = statistics.median(times)
    p90 = float(np.percentile(times, 90))
    return MPPIResult(cfg.batch_size, cfg.time_steps, len(times), median, p90, 1.0 / median)


ZONES = ("production_floor", "chemical_storage", "electrical_room")
GOALS = ((52.0, 19.0), (10.0, 30.0), (5.0, 5.0))
"""From the dock bay (46, 15): a short walk, across the plant, and into the closed floor's far corner."""


def bench_zone_closure() -> ZoneClosureResult:
    """The agent's navigator on the default plant: each zone closed for a discharge and reopened,
    for each goal; the time of the obstacle layer, the search and the next route, with the
    navigator's fresh search for large changes and, as the baseline, D* Lite's repair alone."""
    close, reopen, changed = _close_and_reopen(FRESH_SEARCH_CELLS)
    repair_close, repair_reopen, _ = _close_and_reopen(math.inf)
    med = statistics.median
    return ZoneClosureResult(len(close), med(changed), med(close), max(close), med(reopen), max(reopen),
                             med(repair_close), max(repair_close), med(repair_reopen), max(repair_reopen),
                             max(repair_close) / max(close), max(repair_reopen) / max(reopen))


def _close_and_reopen(fresh_search_cells: float) -> tuple[list[float], list[float], list[int]]:
    """Seconds to close each zone, seconds to reopen it, and the cells that changed, per case."""
    facility = load_facility("default")
    static = OccupancyGrid.from_polygons(*facility.bounds, facility.obstacle_footprints(), 0.1)
    zones = ZoneCells(static)
    start = (46.0, 15.0, 0.0)
    close, reopen, changed_counts = [], [], []
    for zone in ZONES:
        cells = zones.cells([z for z in facility.zones if z.id == zone])
        for goal in GOALS:
            nav = Navigator(ObstacleLayer(static, 0.45), MPPI(MPPIConfig()), fresh_search_cells=fresh_search_cells)
            nav.set_goal(goal, start[:2])
            nav.step(start, (0.0, 0.0, 0.0))
            for mask, out in ((cells, close), (None, reopen)):
                t0 = time.perf_counter()
                changed = nav.layer.keep_out(mask)
                nav.map_changed(changed)
                nav.step(start, (0.0, 0.0, 0.0))
                out.append(time.perf_counter() - t0)
            changed_counts.append(len(changed))
    return close, reopen, changed_counts


def markdown(replan: ReplanResult, mppi: MPPIResult, zone: ZoneClosureResult, peak_rss_mib: float) -> str:
    lines = [
        f"| D* Lite vs A* ({COLS}x{ROWS} grid, {RES} m cells) | value |",
        "|---|---|",
        f"| replans | {replan.replans} |",
        f"| changed cells per replan (median) | {replan.changed_cells_median:g} |",
        f"| D* Lite initial plan | {replan.dstar_initial_s * 1e3:.1f} ms |",
        f"| D* Lite incremental replan (median) | {replan.dstar_replan_median_s * 1e3:.2f} ms |",
        f"| A* from scratch (median) | {replan.astar_median_s * 1e3:.1f} ms |",
        f"| speed-up (A* / D* Lite) | {replan.speedup:.0f}x |",
        "",
        f"| MPPI ({mppi.samples} samples x {mppi.steps} steps, all critics, 1 core) | value |",
        "|---|---|",
        f"| iterations | {mppi.iterations} |",
        f"| compute() median | {mppi.median_s * 1e3:.2f} ms |",
        f"| compute() p90 | {mppi.p90_s * 1e3:.2f} ms |",
        f"| rate (1 / median) | {mppi.rate_hz:.0f} Hz |",
        "",
        f"| zone closed and reopened ({zone.cases} zone x goal cases, default plant) | navigator | D* Lite repair only |",
        "|---|---|---|",
        f"| changed cells (median) | {zone.changed_cells_median:g} | |",
        f"| close: layer + search + route, median / max | {zone.close_median_s * 1e3:.0f} / {zone.close_max_s * 1e3:.0f} ms"
        f" | {zone.repair_close_median_s * 1e3:.0f} / {zone.repair_close_max_s * 1e3:.0f} ms |",
        f"| reopen, median / max | {zone.reopen_median_s * 1e3:.0f} / {zone.reopen_max_s * 1e3:.0f} ms"
        f" | {zone.repair_reopen_median_s * 1e3:.0f} / {zone.repair_reopen_max_s * 1e3:.0f} ms |",
        f"| worst case, repair / navigator | close {zone.speedup_close_max:.1f}x, reopen {zone.speedup_reopen_max:.1f}x | |",
        "",
        f"Peak RSS: {peak_rss_mib:.0f} MiB",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replans", type=int, default=30, help="incremental replans to time")
    parser.add_argument("--mppi-iters", type=int, default=300, help="MPPI iterations to time")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON here")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    replan = bench_replan(args.replans)
    mppi = bench_mppi(args.mppi_iters)
    zone = bench_zone_closure()
    peak_rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(markdown(replan, mppi, zone, peak_rss_mib))
    if args.json:
        payload = {
            "replan": asdict(replan),
            "mppi": asdict(mppi),
            "zone_closure": asdict(zone),
            "peak_rss_mib": peak_rss_mib,
            "python": platform.python_version(),
            "numpy": np.__version__,
        }
        with open(args.json, "w") as f:
            json.dump(payload, f, indent=2)


if __name__ == "__main__":
    main()
