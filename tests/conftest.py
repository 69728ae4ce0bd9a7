"""Test-wide settings."""

import os

# MuJoCo picks its GL backend on first import: render offscreen through EGL everywhere.
os.environ.setdefault("MUJOCO_GL", "egl")
