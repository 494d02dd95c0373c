"""Test scene for the box tracker (the implementation lives with the benchmark, which
needs it too): the textured box on a grey table, a thesis-intrinsics camera, a scalable light
and a hand-like occluder, rendered by MuJoCo."""

from pepper_task.bench.box_tracker import (  # noqa: F401
    TABLE_TOP,
    BoxScene,
    look_at,
    orbit_pose,
    scene_xml,
    sequence,
)
