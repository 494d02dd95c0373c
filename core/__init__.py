"""core: the bottom layer every package may import, and which imports none of them.

========================= ==================================================================
:mod:`core.errors`        the project's exception base and ``ConfigError`` (each package
                          derives its own error from the base)
:mod:`core.frames`        ``aMb`` pose math and the frame table (numpy only, no Pinocchio)
:mod:`core.camera`        pinhole camera intrinsics (ViSP's ``vpCameraParameters``)
:mod:`core.robot`         :class:`~core.robot.RobotInterface`, the seam between controllers
                          and a robot (MuJoCo or a real Pepper), and its frame types
:mod:`core.model`         the kinematic-model protocol the laws are typed against, and the
                          names of the robot's frames and joints
========================= ==================================================================

Only numpy (and the standard library) is imported here.
"""
