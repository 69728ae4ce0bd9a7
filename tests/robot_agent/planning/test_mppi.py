from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from robot_agent.planning import mppi
from robot_agent.planning.astar import astar
from robot_agent.planning.mppi import MPPI, MPPIConfig
from robot_agent.planning.occupancy import OccupancyGrid

ROBOT_RADIUS = 0.3


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def corridor() -> OccupancyGrid:
    """A 12 m x 4 m walled corridor with three staggered obstacles forcing a slalom."""
    polys = [
        _box(0.0, 0.0, 12.0, 0.1),
        _box(0.0, 3.9, 12.0, 4.0),
        _box(3.0, 0.0, 3.6, 2.2),
        _box(6.0, 1.8, 6.6, 4.0),
        _box(8.6, 1.5, 9.2, 2.5),
    ]
    return OccupancyGrid.from_polygons(0.0, 0.0, 12.0, 4.0, polys, 0.05)


def clearance(grid: OccupancyGrid, x: float, y: float) -> float:
    """Exact distance from (x, y) to the nearest occupied cell square."""
    occupied = np.argwhere(grid.data)
    lo = occupied[:, ::-1] * grid.resolution + np.asarray(grid.origin)
    nearest = np.clip([x, y], lo, lo + grid.resolution)
    return float(np.min(np.hypot(nearest[:, 0] - x, nearest[:, 1] - y)))


def step_model(state: np.ndarray, command: tuple[float, float, float], dt: float) -> np.ndarray:
    """The plant: the omnidirectional model MPPI assumes, one Euler step."""
    vx, vy, wz = command
    c, s = math.cos(state[2]), math.sin(state[2])
    return state + dt * np.array([vx * c - vy * s, vx * s + vy * c, wz])


def plan_path(grid: OccupancyGrid, start: tuple[float, float], goal: tuple[float, float]) -> np.ndarray:
    inflated = grid.inflated(ROBOT_RADIUS + 0.15)
    cells, cost = astar(inflated.data, grid.world_to_cell(*start), grid.world_to_cell(*goal), grid.resolution)
    assert math.isfinite(cost)
    path = grid.cells_to_world(cells)
    path[-1] = goal
    return path


def test_closed_loop_corridor_reaches_goal_without_touching_obstacles() -> None:
    grid = corridor()
    start, goal = (1.0, 1.0), (11.0, 2.0)
    path = plan_path(grid, start, goal)
    controller = MPPI(MPPIConfig(seed=0, robot_radius=ROBOT_RADIUS))
    dt = controller.config.model_dt
    state, velocity = np.array([*start, 0.0]), (0.0, 0.0, 0.0)
    for _ in range(600):
        velocity, trajectory = controller.compute(state, velocity, path, goal, grid)
        assert trajectory.shape == (56, 3)
        state = step_model(state, velocity, dt)
        assert clearance(grid, state[0], state[1]) > ROBOT_RADIUS
        if math.hypot(state[0] - goal[0], state[1] - goal[1]) < 0.1:
            break
    else:
        pytest.fail(f"did not reach the goal; stopped at {state}")


def test_commands_respect_velocity_and_acceleration_limits() -> None:
    grid = corridor()
    path = plan_path(grid, (1.0, 1.0), (11.0, 2.0))
    cfg = MPPIConfig(seed=1)
    controller = MPPI(cfg)
    state, velocity = np.array([1.0, 1.0, 0.0]), np.zeros(3)
    limits = np.array([cfg.linear_accel_max, cfg.linear_accel_max, cfg.angular_accel_max]) * cfg.model_dt
    for _ in range(60):
        command, _ = controller.compute(state, velocity, path, (11.0, 2.0), grid)
        command = np.array(command)
        assert cfg.vx_min - 1e-6 <= command[0] <= cfg.vx_max + 1e-6
        assert abs(command[1]) <= cfg.vy_max + 1e-6 and abs(command[2]) <= cfg.wz_max + 1e-6
        assert np.all(np.abs(command - velocity) <= limits + 1e-5)
        state, velocity = step_model(state, tuple(command), cfg.model_dt), command


def test_trajectory_is_the_rollout_of_the_command_sequence() -> None:
    grid = OccupancyGrid(np.zeros((80, 80), dtype=bool), 0.05)
    path = np.array([[1.0, 2.0], [3.8, 2.0]])
    controller = MPPI(MPPIConfig(seed=2))
    state = np.array([1.0, 2.0, 0.3])
    for _ in range(10):  # let the warm start build up speed
        (vx, vy, wz), trajectory = controller.compute(state, (0.0, 0.0, 0.0), path, (3.8, 2.0), grid)
    dt = controller.config.model_dt
    first = step_model(state, (vx, vy, wz), dt)
    np.testing.assert_allclose(trajectory[0], first, atol=1e-5)
    assert trajectory.dtype == np.float32
    assert trajectory[-1, 0] > trajectory[0, 0]  # it heads down the path


def test_same_seed_same_commands() -> None:
    grid = corridor()
    path = plan_path(grid, (1.0, 1.0), (11.0, 2.0))
    runs = []
    for _ in range(2):
        controller = MPPI(MPPIConfig(seed=42, batch_size=200))
        state, velocity = np.array([1.0, 1.0, 0.0]), (0.0, 0.0, 0.0)
        commands = []
        for _ in range(5):
            velocity, _ = controller.compute(state, velocity, path, (11.0, 2.0), grid)
            state = step_model(state, velocity, 0.05)
            commands.append(velocity)
        runs.append(commands)
    assert runs[0] == runs[1]


def test_reset_forgets_the_warm_start() -> None:
    grid = corridor()
    path = plan_path(grid, (1.0, 1.0), (11.0, 2.0))
    controller = MPPI(MPPIConfig(seed=3))
    state, velocity = np.array([1.0, 1.0, 0.0]), (0.0, 0.0, 0.0)
    for _ in range(30):  # get up to speed
        velocity, _ = controller.compute(state, velocity, path, (11.0, 2.0), grid)
        state = step_model(state, velocity, 0.05)
    forgetful = copy.deepcopy(controller)
    forgetful.reset()
    _, warm = controller.compute(state, (0.0, 0.0, 0.0), path, (11.0, 2.0), grid)
    _, cold = forgetful.compute(state, (0.0, 0.0, 0.0), path, (11.0, 2.0), grid)
    # From standstill, the cold start explores around zero and plans a shorter rollout.
    travelled = lambda traj: math.hypot(*(traj[-1, :2] - state[:2]))  # noqa: E731
    assert travelled(cold) < travelled(warm)


def test_map_edge_counts_as_an_obstacle() -> None:
    """With the path running off an empty map, the robot stops short of the edge."""
    grid = OccupancyGrid(np.zeros((80, 80), dtype=bool), 0.05)  # 4 m x 4 m
    path = np.array([[2.0, 2.0], [9.0, 2.0]])
    controller = MPPI(MPPIConfig(seed=4))
    state, velocity = np.array([2.0, 2.0, 0.0]), (0.0, 0.0, 0.0)
    for _ in range(200):
        velocity, _ = controller.compute(state, velocity, path, (9.0, 2.0), grid)
        state = step_model(state, velocity, 0.05)
        assert state[0] + ROBOT_RADIUS < 4.0
    assert state[0] > 2.5  # it did drive towards the edge


def test_far_from_the_path_it_heads_for_the_goal() -> None:
    grid = OccupancyGrid(np.zeros((120, 120), dtype=bool), 0.05)
    path = np.array([[5.0, 5.0], [5.5, 5.5]])  # out of reach of the horizon
    controller = MPPI(MPPIConfig(seed=5))
    state, velocity = np.array([0.5, 0.5, 0.0]), (0.0, 0.0, 0.0)
    for _ in range(60):
        velocity, _ = controller.compute(state, velocity, path, (5.5, 5.5), grid)
        state = step_model(state, velocity, 0.05)
    assert math.hypot(state[0] - 5.5, state[1] - 5.5) < math.hypot(5.0, 5.0) - 1.0


# --- critics on hand-made rollouts ---


def test_collision_and_obstacle_critics() -> None:
    clearance_tk = np.array([[1.0, 0.45, 0.35], [1.0, 0.5, 0.25]], dtype=np.float32)  # (T=2, K=3)
    np.testing.assert_array_equal(mppi.collision_critic(clearance_tk, 0.3), [0.0, 0.0, 1.0])
    cost = mppi.obstacle_critic(clearance_tk, 0.3, 0.2)
    np.testing.assert_allclose(cost, [0.0, (0.25**2 + 0.0) / 2, (0.75**2 + 1.25**2) / 2], rtol=1e-5)


def test_path_critics() -> None:
    distance = np.array([[0.0, 1.0], [0.2, 3.0]], np.float32)
    np.testing.assert_allclose(mppi.path_follow_critic(distance), [0.1, 2.0])
    arc_end = np.array([1.0, 2.5, 3.0], np.float32)
    np.testing.assert_allclose(mppi.path_progress_critic(arc_end, 2.5), [1.5, 0, 0])
    yaw = np.array([[0.0, math.pi / 2, math.pi]], dtype=np.float32)
    ones, zeros = np.ones_like(yaw), np.zeros_like(yaw)
    heading_error = mppi.path_angle_critic(np.cos(yaw), np.sin(yaw), ones, zeros)
    np.testing.assert_allclose(heading_error, [0, 1, 2], atol=1e-6)


def test_goal_constraint_and_smoothness_critics() -> None:
    x_end, y_end = np.array([3.0, 0.0], np.float32), np.array([4.0, 0.0], np.float32)
    np.testing.assert_allclose(mppi.goal_critic(x_end, y_end, (0.0, 0.0)), [5.0, 0.0])
    vx, vy = np.array([[0.6, 1.2]], np.float32), np.array([[0.8, 0.0]], np.float32)
    np.testing.assert_allclose(mppi.constraint_critic(vx, vy, 1.0), [0.0, 0.2], atol=1e-6)
    v = np.zeros((3, 4, 2), np.float32)
    v[0, :, 1] = [0.05, 0.1, 0.1, 0.1]  # sample 1 accelerates for two steps at the limit
    cost = mppi.smoothness_critic(v, np.zeros(3, np.float32), np.full(3, 0.05, np.float32))
    np.testing.assert_allclose(cost, [0.0, 0.5], rtol=1e-5)
