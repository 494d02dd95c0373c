"""sim: the MuJoCo Pepper world and the robot interface.

``sim`` is the only package that steps MuJoCo. Controllers see the robot only through
:class:`core.robot.RobotInterface`; ground truth lives in a separate evaluation-only
object so that no controller can read it by accident.
"""
