"""Test-wide set-up: MuJoCo renders headless through EGL on these machines (Mesa)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
