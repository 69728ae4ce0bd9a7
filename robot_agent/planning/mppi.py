"""MPPI local planner for an omnidirectional base, after Nav2's MPPI controller.

Each :meth:`MPPI.compute` samples ``batch_size`` noisy copies of the current
control sequence, rolls them out through the kinematic model, scores them with
the critics below and returns the softmin-weighted average sequence's first
command. Everything is vectorized over (time, sample) arrays of float32 laid out
as (T, K) so per-step slices are contiguous; the only Python loop is the
T-step acceleration clamp, which is inherently sequential.

State is (x, y, yaw) in the world frame; controls are body-frame (vx, vy, wz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.ndimage import distance_transform_edt

from robot_agent.planning.occupancy import OccupancyGrid

F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class MPPIConfig:
    """MPPI parameters. Sampling defaults are Nav2's; limits are the Unitree G1's."""

    batch_size: int = 1000
    """Number of sampled control sequences per iteration."""
    time_steps: int = 56
    """Horizon length in model steps."""
    model_dt: float = 0.05
    """Model step [s]. Warm start shifts by one step, so call compute() at this period."""
    temperature: float = 0.3
    """Softmin temperature lambda: smaller trusts the lowest-cost samples more."""
    gamma: float = 0.015
    """Weight of the information-theoretic control cost gamma / sigma^2 * u . eps."""
    vx_std: float = 0.2
    """Sampling noise std of forward velocity [m/s]."""
    vy_std: float = 0.2
    """Sampling noise std of lateral velocity [m/s]."""
    wz_std: float = 0.4
    """Sampling noise std of yaw rate [rad/s]."""
    vx_min: float = -0.5
    """Lowest forward velocity (walking backwards) [m/s]."""
    vx_max: float = 1.0
    """Highest forward velocity [m/s]."""
    vy_max: float = 0.4
    """Lateral velocity bound, symmetric [m/s]."""
    wz_max: float = 1.0
    """Yaw-rate bound, symmetric [rad/s]."""
    linear_accel_max: float = 1.0
    """Acceleration bound on vx and vy [m/s^2]."""
    angular_accel_max: float = 2.0
    """Acceleration bound on wz [rad/s^2]."""
    max_speed: float = 1.0
    """Planar speed hypot(vx, vy) above which the constraint critic charges [m/s]."""
    robot_radius: float = 0.3
    """Radius of the circular footprint [m]; closer to an obstacle is a collision."""
    safety_margin: float = 0.2
    """Band beyond the footprint in which the obstacle critic charges [m]."""
    collision_cost: float = 1.0e4
    """Cost of a trajectory that touches an obstacle or leaves the map at any step."""
    obstacle_weight: float = 20.0
    """Weight of the squared intrusion into the safety margin, averaged over the horizon."""
    path_follow_weight: float = 5.0
    """Weight of the mean distance [m] from the trajectory to the reference path."""
    path_progress_weight: float = 10.0
    """Weight of the path length [m] the trajectory's end falls short of one horizon's travel."""
    path_angle_weight: float = 2.0
    """Weight of 1 - cos(heading error to the local path direction), averaged over the horizon."""
    goal_weight: float = 10.0
    """Weight of the distance [m] from the trajectory's end to the goal."""
    goal_activation_distance: float = 1.0
    """Within this distance of the goal [m] the goal critic replaces progress and angle."""
    constraint_weight: float = 4.0
    """Weight of the mean planar speed above max_speed [m/s]."""
    smoothness_weight: float = 0.5
    """Weight of the mean squared control change, in units of the per-step acceleration limit."""
    path_field_resolution: float = 0.05
    """Cell size [m] of the local distance-to-path field."""
    seed: int | None = None
    """Seed for np.random.default_rng; None draws fresh entropy."""


# --- critics: each maps rollout arrays to a per-sample cost of shape (K,) ---


def collision_critic(clearance: F32, robot_radius: float) -> F32:
    """1 for samples whose footprint hits an obstacle at any step, else 0."""
    return np.any(clearance < robot_radius, axis=0).astype(np.float32)


def obstacle_critic(clearance: F32, robot_radius: float, safety_margin: float) -> F32:
    """Mean squared intrusion into the safety margin, 1 at the footprint's edge."""
    intrusion = np.maximum(robot_radius + safety_margin - clearance, 0.0) / safety_margin
    return np.mean(intrusion * intrusion, axis=0)


def path_follow_critic(path_distance: F32) -> F32:
    """Mean distance [m] of the trajectory from the reference path."""
    return np.mean(path_distance, axis=0)


def path_progress_critic(arc_end: F32, target_arc: float) -> F32:
    """Path length [m] by which the end's nearest path point falls short of the target.

    Measured along the path rather than straight to a carrot, so a detour
    around an obstacle is not punished for leading away from the carrot.
    """
    return np.maximum(np.float32(target_arc) - arc_end, 0.0)


def goal_critic(x_end: F32, y_end: F32, goal: tuple[float, float]) -> F32:
    """Distance [m] from the trajectory's end to the goal."""
    return np.hypot(x_end - goal[0], y_end - goal[1])


def path_angle_critic(cos_yaw: F32, sin_yaw: F32, tangent_cos: F32, tangent_sin: F32) -> F32:
    """Mean of 1 - cos(angle between heading and the nearest path direction).

    A humanoid walks best facing where it goes; sideways steps are for dodging.
    """
    return np.mean(1.0 - (cos_yaw * tangent_cos + sin_yaw * tangent_sin), axis=0)


def constraint_critic(vx: F32, vy: F32, max_speed: float) -> F32:
    """Mean planar speed above max_speed [m/s]; the box limits are enforced by clipping."""
    return np.mean(np.maximum(np.hypot(vx, vy) - max_speed, 0.0), axis=0)


def smoothness_critic(v: F32, v0: F32, step_limit: F32) -> F32:
    """Mean squared control change per step, each axis scaled by its per-step limit.

    Args:
        v: (3, T, K) sampled controls.
        v0: (3,) current velocity, the control before step 0.
        step_limit: (3,) acceleration limit times model_dt.
    """
    dv = np.diff(v, axis=1, prepend=np.broadcast_to(v0[:, None, None], (3, 1, v.shape[2])))
    dv /= step_limit[:, None, None]
    return np.mean(np.sum(dv * dv, axis=0), axis=0)


class MPPI:
    """Model Predictive Path Integral controller with Nav2-style critics.

    Keep one instance per robot: it carries the warm-start control sequence
    and the random generator between calls.
    """

    def __init__(self, config: MPPIConfig | None = None) -> None:
        """Creates the controller.

        Args:
            config: Parameters; defaults to :class:`MPPIConfig`.
        """
        self.config = cfg = config or MPPIConfig()
        self._rng = np.random.default_rng(cfg.seed)
        self._u = np.zeros((3, cfg.time_steps), dtype=np.float32)
        self._std = np.array([cfg.vx_std, cfg.vy_std, cfg.wz_std], dtype=np.float32)
        self._vmin = np.array([cfg.vx_min, -cfg.vy_max, -cfg.wz_max], dtype=np.float32)
        self._vmax = np.array([cfg.vx_max, cfg.vy_max, cfg.wz_max], dtype=np.float32)
        accel = [cfg.linear_accel_max, cfg.linear_accel_max, cfg.angular_accel_max]
        self._step_limit = np.array(accel, dtype=np.float32) * np.float32(cfg.model_dt)
        speed = math.hypot(max(cfg.vx_max, -cfg.vx_min), cfg.vy_max)
        self._reach = cfg.time_steps * cfg.model_dt * speed
        self._lookahead = cfg.time_steps * cfg.model_dt * cfg.vx_max
        # The costmap's distance field walled in by _walled(), rebuilt when the
        # costmap hands out a different field array (it caches one per map state).
        self._field_src: npt.NDArray[np.float32] | None = None
        self._field_padded: F32 = np.zeros((1, 1), dtype=np.float32)

    def reset(self) -> None:
        """Forgets the warm-start sequence, e.g. after a new goal or a long stop."""
        self._u[:] = 0.0

    def compute(
        self,
        state: npt.ArrayLike,
        current_velocity: npt.ArrayLike,
        path: npt.NDArray[np.floating],
        goal: tuple[float, float],
        costmap: OccupancyGrid,
    ) -> tuple[tuple[float, float, float], F32]:
        """Runs one MPPI iteration.

        Args:
            state: Robot pose (x, y, yaw) in the world frame.
            current_velocity: Measured body-frame (vx, vy, wz); clipped to the limits.
            path: (M, 2) reference path in world (x, y), start to goal. Where none
                of it is within reach (or it has no length), only the goal
                critic steers.
            goal: World (x, y) of the goal.
            costmap: Obstacles; its distance field gives the clearance.

        Returns:
            The command (vx, vy, wz) to apply now, and the (T, 3) world (x, y, yaw)
            states of the optimal sequence's rollout.
        """
        cfg = self.config
        x0, y0, yaw0 = (float(s) for s in np.asarray(state, dtype=np.float64))
        v0 = np.clip(np.asarray(current_velocity, dtype=np.float32), self._vmin, self._vmax)

        v = self._sample(v0)
        x, y, cos_yaw, sin_yaw = self._rollout(v, x0, y0, yaw0)
        vx, vy = v[0], v[1]

        clearance = self._clearance(costmap, x, y)
        costs = cfg.collision_cost * collision_critic(clearance, cfg.robot_radius)
        costs += cfg.obstacle_weight * obstacle_critic(clearance, cfg.robot_radius, cfg.safety_margin)
        path_xy = np.asarray(path, dtype=np.float64)
        local = _PathField.around(path_xy, x0, y0, self._reach, self._lookahead, cfg.path_field_resolution)
        near_goal = math.hypot(goal[0] - x0, goal[1] - y0) < cfg.goal_activation_distance
        if local is not None:
            cells = local.cell_index(x, y)
            costs += cfg.path_follow_weight * path_follow_critic(local.distance.take(cells))
            if not near_goal:
                arc_end = local.arc.take(cells[-1])
                costs += cfg.path_progress_weight * path_progress_critic(arc_end, local.target_arc)
                tangent_cos, tangent_sin = local.tangent_cos.take(cells), local.tangent_sin.take(cells)
                costs += cfg.path_angle_weight * path_angle_critic(cos_yaw, sin_yaw, tangent_cos, tangent_sin)
        if near_goal or local is None:
            costs += cfg.goal_weight * goal_critic(x[-1], y[-1], goal)
        costs += cfg.constraint_weight * constraint_critic(vx, vy, cfg.max_speed)
        costs += cfg.smoothness_weight * smoothness_critic(v, v0, self._step_limit)
        # Control cost of MPPI's importance sampling: gamma/sigma^2 * sum_t u_t . eps_t,
        # with eps the noise left after clipping.
        u_scaled = (cfg.gamma / (self._std * self._std))[:, None] * self._u
        costs += np.einsum("it,itk->k", u_scaled, v - self._u[:, :, None])

        # Softmin weights exp(-(S - min S) / lambda); shifting by the min avoids underflow.
        weights = np.exp((costs.min() - costs) / np.float32(cfg.temperature))
        weights /= weights.sum()
        u = v @ weights  # (3, T); a convex combination of feasible sequences is feasible
        trajectory = self._integrate(u, x0, y0, yaw0)
        self._u = np.concatenate([u[:, 1:], u[:, -1:]], axis=1)  # warm start for the next period
        return (float(u[0, 0]), float(u[1, 0]), float(u[2, 0])), trajectory

    def _sample(self, v0: F32) -> F32:
        """(3, T, K) noisy controls obeying the velocity box and acceleration limits."""
        cfg = self.config
        noise = self._rng.standard_normal((3, cfg.time_steps, cfg.batch_size), dtype=np.float32)
        noise *= self._std[:, None, None]
        v = noise + self._u[:, :, None]
        np.clip(v, self._vmin[:, None, None], self._vmax[:, None, None], out=v)
        # Acceleration clamp is sequential in time; the box holds afterwards because
        # each step moves from an in-box velocity towards an in-box sample.
        dv = self._step_limit[:, None]
        prev = np.broadcast_to(v0[:, None], (3, cfg.batch_size))
        for t in range(cfg.time_steps):
            step = v[:, t]
            np.clip(step, prev - dv, prev + dv, out=step)
            prev = step
        return v

    def _rollout(self, v: F32, x0: float, y0: float, yaw0: float) -> tuple[F32, F32, F32, F32]:
        """Integrates the omnidirectional model with Euler steps.

        Returns:
            (T, K) x and y after each step, and cos/sin of the heading held during each step.
        """
        dt = np.float32(self.config.model_dt)
        vx, vy, wz = v
        yaw = np.empty_like(wz)
        yaw[0] = yaw0
        np.cumsum(wz[:-1], axis=0, out=yaw[1:])
        yaw[1:] *= dt
        yaw[1:] += np.float32(yaw0)
        cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
        x = np.cumsum(vx * cos_yaw - vy * sin_yaw, axis=0)
        x *= dt
        x += np.float32(x0)
        y = np.cumsum(vx * sin_yaw + vy * cos_yaw, axis=0)
        y *= dt
        y += np.float32(y0)
        return x, y, cos_yaw, sin_yaw

    def _integrate(self, u: F32, x0: float, y0: float, yaw0: float) -> F32:
        """(T, 3) rollout of a single control sequence, same model as :meth:`_rollout`."""
        x, y, _, _ = self._rollout(u[:, :, None], x0, y0, yaw0)
        yaw_end = np.float32(yaw0) + np.cumsum(u[2]) * np.float32(self.config.model_dt)
        return np.column_stack([x[:, 0], y[:, 0], yaw_end]).astype(np.float32)

    def _clearance(self, costmap: OccupancyGrid, x: F32, y: F32) -> F32:
        """Conservative distance [m] from each sampled position to the nearest obstacle."""
        field = costmap.distance_field()
        if field is not self._field_src:
            self._field_src = field
            self._field_padded = _walled(field, costmap.resolution)
        res = costmap.resolution
        rows, cols = self._field_padded.shape
        inv = np.float32(1.0 / res)
        # Fractional cell coordinates in the padded field, whose cell 0 is one ring outside.
        fc = (x - np.float32(costmap.origin[0] - res)) * inv
        fr = (y - np.float32(costmap.origin[1] - res)) * inv
        c = np.clip(fc, 0, cols - 1).astype(np.intp)
        r = np.clip(fr, 0, rows - 1).astype(np.intp)
        d = self._field_padded.take(r * cols + c)
        # The field is centre-to-centre. A lower bound on the distance from the point to
        # the nearest obstacle square subtracts the point's offset from its cell centre
        # and the square's half diagonal.
        offset = np.hypot(fc - c - np.float32(0.5), fr - r - np.float32(0.5))
        offset += np.float32(math.sqrt(0.5))
        return d - offset * np.float32(res)


@dataclass(frozen=True)
class _PathField:
    """Nearest-path-point fields on a square window around the robot.

    Sampled trajectories look up, by integer indexing, the distance to the
    path, the arc length of the nearest path point and the path direction
    there. Only the stretch of path within reach is rasterized, so a later pass
    of the path close to the robot does not pull it off course.
    """

    origin: tuple[float, float]
    resolution: float
    size: int
    distance: F32
    """Flattened (size * size) metres to the nearest path sample."""
    arc: F32
    """Flattened arc length [m] of that sample from the path's start."""
    tangent_cos: F32
    """Flattened x component of the unit path direction at that sample."""
    tangent_sin: F32
    """Flattened y component of the unit path direction at that sample."""
    target_arc: float
    """Arc length the progress critic aims for: the robot's projection plus the lookahead."""

    @classmethod
    def around(
        cls, path: npt.NDArray[np.float64], x0: float, y0: float, reach: float, lookahead: float, res: float
    ) -> _PathField | None:
        """Builds the fields around (x0, y0); None when no path segment falls inside."""
        path = path.reshape(-1, 2)
        seg = np.diff(path, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        keep = seg_len > 1e-9  # repeated waypoints have no direction
        seg, seg_len, seg_start = seg[keep], seg_len[keep], path[:-1][keep]
        if not len(seg):
            return None
        arc = np.concatenate([[0.0], np.cumsum(seg_len)])
        vertices = np.vstack([seg_start, path[-1:]])

        # Project the robot onto the nearest segment.
        t = np.clip(np.einsum("ij,ij->i", [x0, y0] - seg_start, seg) / (seg_len * seg_len), 0.0, 1.0)
        proj = seg_start + t[:, None] * seg
        j = int(np.argmin(np.hypot(proj[:, 0] - x0, proj[:, 1] - y0)))
        s0 = arc[j] + t[j] * seg_len[j]

        # Samples every half cell along the stretch that trajectories can reach.
        s = np.arange(max(s0 - reach, 0.0), min(s0 + 2.0 * reach, arc[-1]) + res / 4, res / 2)
        px, py = np.interp(s, arc, vertices[:, 0]), np.interp(s, arc, vertices[:, 1])
        n = int(math.ceil(2.0 * (reach + res) / res))
        ox, oy = x0 - n * res / 2, y0 - n * res / 2
        cols, rows = np.floor((px - ox) / res).astype(np.intp), np.floor((py - oy) / res).astype(np.intp)
        inside = (cols >= 0) & (cols < n) & (rows >= 0) & (rows < n)
        if not inside.any():
            return None
        sample_of_cell = np.full((n, n), -1, dtype=np.intp)  # any sample in the cell will do
        sample_of_cell[rows[inside], cols[inside]] = np.flatnonzero(inside)
        distance, (near_r, near_c) = distance_transform_edt(sample_of_cell < 0, return_indices=True)
        nearest = sample_of_cell[near_r, near_c].ravel()
        direction = seg[np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1)]
        direction /= np.hypot(direction[:, 0], direction[:, 1])[:, None]
        return cls(
            origin=(ox, oy),
            resolution=res,
            size=n,
            distance=(distance.ravel() * res).astype(np.float32),
            arc=s[nearest].astype(np.float32),
            tangent_cos=direction[nearest, 0].astype(np.float32),
            tangent_sin=direction[nearest, 1].astype(np.float32),
            target_arc=float(min(s0 + lookahead, arc[-1])),
        )

    def cell_index(self, x: F32, y: F32) -> npt.NDArray[np.intp]:
        """Flat window index of world points, clamped to the window's border."""
        inv = np.float32(1.0 / self.resolution)
        c = np.clip((x - np.float32(self.origin[0])) * inv, 0, self.size - 1).astype(np.intp)
        r = np.clip((y - np.float32(self.origin[1])) * inv, 0, self.size - 1).astype(np.intp)
        return r * self.size + c


def _walled(field: F32, resolution: float) -> F32:
    """The distance field with a ring of zero-distance cells around it.

    Off-map samples then read clearance 0 (a collision) after a mere index clip,
    and inside, the clearance is also bounded by the distance to the ring, so
    the footprint, not just the centre, stays on the map: its edge is a wall.
    """
    rows, cols = field.shape[0] + 2, field.shape[1] + 2
    r, c = np.arange(rows)[:, None], np.arange(cols)[None, :]
    to_ring = np.minimum(np.minimum(r, rows - 1 - r), np.minimum(c, cols - 1 - c)).astype(np.float32)
    return np.minimum(np.pad(field, 1), to_ring * np.float32(resolution))
