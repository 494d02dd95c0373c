"""Shared test set-up: headless GL before anything imports mujoco."""

from pepper_task.gl import configure_headless_gl

configure_headless_gl()
