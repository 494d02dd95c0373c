"""``--rerun``: a Rerun recording of the run (``recording.rrd``; view it with ``rerun FILE``).

Everything is on the ``sim_time`` timeline (``rr.set_time("sim_time", duration=t)``, t the
simulation time in seconds). Entities:

* ``camera/bottom``: the bottom camera image, with what the trackers reported on that image
  drawn (:func:`pepper_task.video.annotated_camera`, as in ``camera.gif``), JPEG-compressed,
  once per new camera frame;
* ``world/true/{base,camera_bottom,box,hand,person}``: the simulator's TRUE poses
  (:class:`sim.ground_truth.GroundTruth`: recorded for evaluation, never used for control);
* ``world/estimated/base`` (the robot's odometry), ``.../base/camera_bottom`` (the
  controller's own, miscalibrated kinematic model), and under it ``box``, ``hand``,
  ``person``: the trackers' ESTIMATES ``cMo``, ``cMh``, ``cMp`` from the blackboard (each
  from its exposure, placed under the camera's pose now: a latency of 0.05-0.1 s), cleared
  while a tracker reports none or its newest is older than :data:`FRESH`;
* ``errors/<series>``: the task errors (:data:`pepper_task.recorder.ERROR_KEYS`, [m], [rad]);
* ``commands/base/{vx,vy,wz}`` and ``commands/joints/<joint>``: the velocity commands in
  force (after clipping) [m/s, rad/s];
* ``tree/<root>/<child>/...``: every tree node's status per tick as a scalar
  (:data:`STATUS_CODE`: 0 INVALID, 1 RUNNING, 2 SUCCESS, 3 FAILURE).

The scalar series are kept in memory and sent as columns at the end (``rr.send_columns``),
which costs a fraction of logging them one by one; poses and images are logged as they come.
The file is streamed to ``recording.partial.rrd`` and renamed by :meth:`RerunLog.finish`
after ``report.json`` is written.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours import keys
from behaviours.common import read
from core.model import BASE_FRAME, CAMERA_FRAME
from core.robot import observed_camera_frame, observed_joint_positions

RECORDING_NAME = "recording.rrd"
PARTIAL_NAME = "recording.partial.rrd"
TIMELINE = "sim_time"
STATUS_CODE = {Status.INVALID: 0, Status.RUNNING: 1, Status.SUCCESS: 2, Status.FAILURE: 3}
TRUE_FRAMES = {"base": "b", "camera_bottom": "c", "box": "o", "hand": "h", "person": "p"}
#: estimate -> blackboard keys of its pose in the bottom camera, status, and exposure stamp
ESTIMATES = {
    "box": (keys.BOX_CMO, keys.BOX_STATUS, keys.BOX_STAMP),
    "hand": (keys.HAND_CMH, keys.HAND_STATUS, keys.HAND_STAMP),
    "person": (keys.PERSON_CMP, keys.PERSON_STATUS, keys.PERSON_STAMP),
}
CURRENT = ("tracking", "visible")  # the statuses under which a pose is reported
FRESH = 0.5  # [s] an estimate from an older exposure is not drawn (its tracker stopped)


def rerun_missing() -> str:
    """Why ``--rerun`` cannot work here (one line), or "" when rerun-sdk is importable."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        return "--rerun needs rerun-sdk: pip install -e '.[rerun]' (or pip install rerun-sdk)"
    return ""


def node_paths(root: Any) -> dict[int, str]:
    """``id(node)`` -> entity path ``tree/<root>/<child>/...`` of every node (names escaped;
    a name repeated among siblings gets ``#k``)."""
    import rerun as rr

    paths = {id(root): f"tree/{rr.escape_entity_path_part(root.name)}"}
    stack = [root]
    while stack:
        node = stack.pop()
        seen: dict[str, int] = defaultdict(int)
        for child in getattr(node, "children", []):
            part = rr.escape_entity_path_part(child.name)
            seen[part] += 1
            suffix = "" if seen[part] == 1 else f"#{seen[part]}"
            paths[id(child)] = f"{paths[id(node)]}/{part}{suffix}"
            stack.append(child)
    return paths


def _pose(rr: Any, M: np.ndarray, axis: float) -> list[Any]:
    return [rr.Transform3D(translation=M[:3, 3], mat3x3=M[:3, :3]), rr.TransformAxes3D(axis)]


class RerunLog:
    """The recording of one run (module doc), a listener of
    :class:`pepper_task.recorder.Recorder`: ``(root, t, stage, errors)`` after each tick."""

    def __init__(self, out: Path, setup: Any) -> None:
        import py_trees
        import rerun as rr

        from servo.kinematics import KinematicModel

        self.rr, self.out, self.setup = rr, out, setup
        self.rec = rr.RecordingStream("pepper_task", make_default=False)
        self.rec.save(out / PARTIAL_NAME)
        # a copy of the controller's model: its FK here never disturbs the controller's own
        self.model = KinematicModel(setup.model.calibration)
        self.paths = node_paths(setup.root)
        self.series: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self.bb = py_trees.blackboard.Client(name="rerun_log")
        for key in (k for ks in ESTIMATES.values() for k in ks):
            self.bb.register_key(key, access=py_trees.common.Access.READ)
        self._seq = -1
        self.error = ""
        rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=self.rec)

    def _scalar(self, path: str, t: float, value: float) -> None:
        if math.isfinite(value):
            times, values = self.series[path]
            times.append(t)
            values.append(float(value))

    def __call__(self, root: Any, t: float, stage: str, errors: dict[str, float]) -> None:
        if self.error:
            return
        try:
            self.rr.set_time(TIMELINE, duration=t, recording=self.rec)
            self._log_camera(t, stage)
            self._log_poses()
            for name, value in errors.items():
                self._scalar(f"errors/{name}", t, value)
            joints, base = self.setup.robot.commands()
            for name, value in zip(("vx", "vy", "wz"), base):
                self._scalar(f"commands/base/{name}", t, value)
            for name, value in joints.items():
                self._scalar(f"commands/joints/{name}", t, value)
            for node in root.iterate():
                self._scalar(self.paths[id(node)], t, STATUS_CODE[node.status])
        except Exception as exc:  # a broken recording must not stop the mission
            self.error = f"{type(exc).__name__}: {exc}"

    def _log_camera(self, t: float, stage: str) -> None:
        from pepper_task.video import annotated_camera

        frame = observed_camera_frame(self.setup.robot, "CameraBottom")
        if frame is None or frame.seq == self._seq:
            return
        self._seq = frame.seq
        image = annotated_camera(frame, self.setup.mission, f"t={t:5.1f}s {stage}")
        rr = self.rr
        rr.log("camera/bottom", rr.Image(image).compress(jpeg_quality=85), recording=self.rec)

    def _log_poses(self) -> None:
        rr, rec, setup = self.rr, self.rec, self.setup
        for name, letter in TRUE_FRAMES.items():
            rr.log(f"world/true/{name}", *_pose(rr, setup.truth.wM(letter), 0.1), recording=rec)
        x, y, yaw = setup.robot.base_odometry()
        c, s = math.cos(yaw), math.sin(yaw)
        wMb = np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
        rr.log("world/estimated/base", *_pose(rr, wMb, 0.15), recording=rec)
        robot = setup.robot
        q = self.model.q_from(dict(zip(robot.joint_names(), observed_joint_positions(robot))))
        bMc = self.model.relative_pose(BASE_FRAME, CAMERA_FRAME, q)
        camera = "world/estimated/base/camera_bottom"
        rr.log(camera, *_pose(rr, bMc, 0.15), recording=rec)
        for name, (pose, status, stamp) in ESTIMATES.items():
            cM = read(self.bb, pose)
            fresh = robot.time - float(read(self.bb, stamp)) <= FRESH
            if cM is None or read(self.bb, status) not in CURRENT or not fresh:
                rr.log(f"{camera}/{name}", rr.Clear(recursive=False), recording=rec)
            else:
                rr.log(f"{camera}/{name}", *_pose(rr, np.asarray(cM), 0.15), recording=rec)

    def finish(self) -> dict[str, Any]:
        """Send the scalar series, close the file and name it ``recording.rrd``; what the
        report says about it."""
        rr = self.rr
        try:
            for path, (times, values) in self.series.items():
                rr.send_columns(
                    path,
                    indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                    columns=rr.Scalars.columns(scalars=values),
                    recording=self.rec,
                )
            self.rec.flush()
            self.rec.disconnect()
            (self.out / PARTIAL_NAME).replace(self.out / RECORDING_NAME)
        except Exception as exc:
            self.error = self.error or f"{type(exc).__name__}: {exc}"
        if self.error:
            return {"recording_error": self.error}
        return {"recording": RECORDING_NAME}
