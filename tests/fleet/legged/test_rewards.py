"""Reward terms on hand-made states."""

from __future__ import annotations

import numpy as np

from fleet.legged import rewards as R


def test_tracking_is_max_at_zero_error() -> None:
    cmd = np.array([[0.5, 0.1, 0.3], [0.5, 0.1, 0.3]])
    v = np.array([[0.5, 0.1, 0.0], [0.0, 0.1, 0.0]])
    w = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.8]])
    lin, ang = R.track_lin_vel_xy(v, cmd), R.track_ang_vel_z(w, cmd)
    np.testing.assert_allclose([lin[0], ang[0]], 1.0)
    np.testing.assert_allclose(lin[1], np.exp(-0.25 / 0.25))
    np.testing.assert_allclose(ang[1], np.exp(-0.25 / 0.25))


def test_upright() -> None:
    g = np.array([[0, 0, -1.0], [1, 0, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(R.upright(g), [1.0, 0.5, 0.0])
    np.testing.assert_allclose(R.flat_orientation(g), [0, 1, 0])


def test_penalties_vanish_at_rest() -> None:
    z3, z12 = np.zeros((1, 3)), np.zeros((1, 12))
    for value in (R.lin_vel_z(z3), R.ang_vel_xy(z3), R.torques(z12), R.dof_acc(z12), R.action_rate(z12, z12),
                  R.hip_pos(z12), R.base_height(np.array([0.78]))):
        np.testing.assert_allclose(value, 0.0)
    np.testing.assert_allclose(R.torques(np.full((1, 12), 2.0)), 48.0)


def test_feet_terms() -> None:
    vel = np.array([[[1.0, 0.0], [0.0, 2.0]]])
    np.testing.assert_allclose(R.feet_slip(vel, np.array([[True, False]])), 1.0)
    np.testing.assert_allclose(R.feet_slip(vel, np.array([[True, True]])), 5.0)
    np.testing.assert_allclose(R.feet_height(np.array([[0.0, 0.08]]), np.array([[0.0, 0.08]])), 1.0)
    assert R.feet_height(np.array([[0.0, 0.0]]), np.array([[0.0, 0.08]]))[0] < 0.1
    np.testing.assert_allclose(R.gait_contact(np.array([[True, False]]), np.array([[True, True]])), 0.5)


def test_alive_and_termination() -> None:
    np.testing.assert_allclose(R.alive(3), 1.0)
    np.testing.assert_allclose(R.termination(np.array([True, False])), [1.0, 0.0])
    assert set(R.DEFAULT_SCALES) <= {n for n in dir(R) if not n.startswith("_")}
