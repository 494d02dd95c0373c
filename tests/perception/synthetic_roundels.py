"""The synthetic hand-plate renderer for the tests (it lives in :mod:`perception.synthetic`)."""

from perception.synthetic import (
    RenderOptions,
    in_view,
    look_at_plate,
    plate_corners_h,
    render_plate,
    sample_pose,
)

__all__ = [
    "RenderOptions",
    "in_view",
    "look_at_plate",
    "plate_corners_h",
    "render_plate",
    "sample_pose",
]
