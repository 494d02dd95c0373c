"""Every NAOqi call the backend makes, against the simulated robot (sim/naoqi_services.py):
argument order and units, over a real qi connection on 127.0.0.1."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from naoqi_helpers import served, wait_until

from pepper_task.naoqi import images
from sim.world import INTRINSICS

# libqi in a pytest process of its own (make test: `pytest -m qi`): a worker that had run
# other tests segfaulted in libqi when a peer died, while these tests alone pass
pytestmark = pytest.mark.qi


@pytest.fixture(scope="module")
def world():
    with served(seed=0) as s:
        yield s


def test_autonomous_life_disabled_rests_and_wake_up_stiffens(world) -> None:
    life, motion = world.service("ALAutonomousLife"), world.service("ALMotion")
    assert life.getState() == "solitary"
    life.setState("disabled")
    assert life.getState() == "disabled"
    assert not motion.robotIsWakeUp()
    assert motion.getStiffnesses("Body") == [0.0] * 17
    motion.wakeUp()
    assert motion.robotIsWakeUp()
    assert motion.getStiffnesses("RArm") == [1.0] * 6
    with pytest.raises(RuntimeError, match="unknown state"):
        life.setState("asleep")


def test_set_stiffnesses_per_chain_and_angles_ignored_without(world) -> None:
    motion = world.service("ALMotion")
    motion.setStiffnesses(["RArm", "Head"], 0.0)
    assert motion.getStiffnesses(["RElbowYaw", "HeadPitch", "LElbowYaw"]) == [0.0, 0.0, 1.0]
    q0 = motion.getAngles("RElbowYaw", False)[0]
    motion.setAngles("RElbowYaw", q0 + 0.3, 1.0)
    time.sleep(0.2)
    assert motion.getAngles("RElbowYaw", False)[0] == pytest.approx(q0, abs=1e-6)
    motion.setStiffnesses(["Head", "LArm", "RArm"], 1.0)  # the backend's call
    assert motion.getStiffnesses("Body")[:2] == [1.0, 1.0]


def test_breath_idle_posture_and_arm_swing_switches(world) -> None:
    motion = world.service("ALMotion")
    motion.setBreathEnabled("Body", False)
    motion.setIdlePostureEnabled("Body", False)
    motion.setMoveArmsEnabled(True, False)  # (left, right)
    m = world.sim.motion
    assert (m.breath, m.idle_posture, m.move_arms) == (False, False, (True, False))
    motion.setMoveArmsEnabled(False, False)
    assert m.move_arms == (False, False)
    with pytest.raises(RuntimeError, match="unknown joint or chain 'Torso'"):
        motion.setBreathEnabled("Torso", False)


def test_basic_awareness_moves_the_head_until_disabled(world) -> None:
    awareness, motion = world.service("ALBasicAwareness"), world.service("ALMotion")
    world.service("ALAutonomousLife").setState("solitary")
    awareness.setEnabled(True)
    assert awareness.isEnabled()
    # the simulated awareness turns HeadYaw to +-0.35 rad at 10 % of 7.34 rad/s
    wait_until(lambda: abs(motion.getAngles("HeadYaw", True)[0]) > 0.3, timeout=8.0)
    awareness.setEnabled(False)
    assert not awareness.isEnabled()
    time.sleep(1.0)  # the look in progress ends (0.7 rad at 0.73 rad/s)
    yaw = motion.getAngles("HeadYaw", True)[0]
    time.sleep(3.5)  # longer than the look-around period
    assert motion.getAngles("HeadYaw", True)[0] == pytest.approx(yaw, abs=1e-3)
    motion.setAngles("HeadYaw", 0.0, 1.0)


def test_get_limits_order_and_units(world) -> None:
    motion = world.service("ALMotion")
    lo, hi, vmax = world.sim.runtime.robot.joint_limits(["RShoulderPitch", "RHand"])
    for i, name in enumerate(("RShoulderPitch", "RHand")):
        (limits,) = motion.getLimits(name)
        assert len(limits) == 4  # min [rad], max [rad], max velocity [rad/s], max torque
        np.testing.assert_allclose(limits[:3], [lo[i], hi[i], vmax[i]], rtol=1e-6)
    assert motion.getLimits("RShoulderPitch")[0][:3] == pytest.approx(
        [-2.0857, 2.0857, 7.34], abs=1e-3
    )
    assert len(motion.getLimits("RArm")) == 6


def test_get_angles_sensors_and_commands_in_the_names_order(world) -> None:
    motion = world.service("ALMotion")
    names = ["RElbowRoll", "HeadPitch", "KneePitch", "RShoulderPitch"]
    with world.sim.runtime.lock:
        measured = world.sim.runtime.robot.joint_positions(names)
        robot, act = world.sim.runtime.robot, world.sim.motion._act
        commanded = [
            robot.joint_targets([n])[0] if n in act else measured[i] for i, n in enumerate(names)
        ]
    np.testing.assert_allclose(motion.getAngles(names, True), measured, atol=1e-3)
    np.testing.assert_allclose(motion.getAngles(names, False), commanded, atol=1e-3)
    assert len(motion.getAngles("Body", True)) == 17


def _commanded_at(world, joint: str) -> tuple[float, float]:
    """(commanded angle [rad], simulated time [s]) read together."""
    with world.sim.runtime.lock:
        rt = world.sim.runtime
        return float(rt.robot.joint_targets([joint])[0]), rt.world.time


def test_set_angles_moves_at_fraction_of_max_speed_without_blocking(world) -> None:
    motion = world.service("ALMotion")
    q0 = motion.getAngles("RElbowYaw", False)[0]
    goal = q0 + 0.5
    t0 = time.monotonic()
    motion.setAngles(["RElbowYaw"], [goal], 0.1)  # 0.1 x 7.34 rad/s = 0.734 rad/s
    assert time.monotonic() - t0 < 0.1  # non-blocking: 0.68 s of motion follows
    time.sleep(0.15)
    qa, ta = _commanded_at(world, "RElbowYaw")
    time.sleep(0.3)
    qb, tb = _commanded_at(world, "RElbowYaw")
    assert (qb - qa) / (tb - ta) == pytest.approx(0.734, rel=0.02)  # [rad/s] in sim time
    wait_until(lambda: abs(motion.getAngles("RElbowYaw", True)[0] - goal) < 5e-3, timeout=5.0)
    # a new call replaces the target at once; angles are clipped to the joint's limits
    motion.setAngles("RElbowYaw", 10.0, 1.0)
    wait_until(lambda: motion.getAngles("RElbowYaw", False)[0] > 2.08, timeout=3.0)
    assert motion.getAngles("RElbowYaw", False)[0] == pytest.approx(2.0857, abs=1e-3)
    motion.setAngles("RElbowYaw", q0, 1.0)
    with pytest.raises(RuntimeError, match="fractionMaxSpeed"):
        motion.setAngles("RElbowYaw", q0, 1.5)


def _near(got: object, want: tuple[float, ...], tol: float) -> bool:
    return bool(np.allclose(np.asarray(got, dtype=float), want, rtol=0.0, atol=tol))


def test_move_is_in_the_robot_frame_in_si_units_and_keeps_going(world) -> None:
    motion = world.service("ALMotion")
    x0, y0, yaw0 = motion.getRobotPosition(True)
    motion.move(0.2, 0.0, 0.0)  # 0.2 m/s forward
    # the base accelerates on the simulated clock, which slips behind the wall clock when the
    # machine cannot keep real time: wait for the velocity, not for a wall-clock second
    wait_until(lambda: _near(motion.getRobotVelocity(), (0.2, 0.0, 0.0), 0.02), timeout=3.0)
    time.sleep(0.3)  # and it holds it
    vx, vy, wz = motion.getRobotVelocity()
    assert (vx, vy, wz) == pytest.approx((0.2, 0.0, 0.0), abs=0.02)
    assert motion.moveIsActive()
    x1, y1, _ = motion.getRobotPosition(True)
    heading = math.atan2(y1 - y0, x1 - x0)  # FRAME_ROBOT x is the robot's heading in the world
    assert math.remainder(heading - yaw0, 2 * math.pi) == pytest.approx(0.0, abs=0.05)
    motion.move(0.0, 0.1, 0.5)  # replaces the previous move: sideways and turning
    wait_until(lambda: _near(motion.getRobotVelocity(), (0.0, 0.1, 0.5), 0.03), timeout=3.0)
    time.sleep(0.3)
    assert motion.getRobotVelocity() == pytest.approx([0.0, 0.1, 0.5], abs=0.03)
    assert motion.moveIsActive()
    motion.stopMove()
    assert not motion.moveIsActive()
    wait_until(lambda: np.allclose(motion.getRobotVelocity(), 0.0, atol=1e-3), timeout=2.0)


def test_get_robot_position_is_the_odometry_with_theta_wrapped(world) -> None:
    motion = world.service("ALMotion")

    def odometry() -> np.ndarray:
        with world.sim.runtime.lock:
            x, y, yaw = world.sim.runtime.robot.base_odometry()
        return np.array([x, y, math.atan2(math.sin(yaw), math.cos(yaw))])

    before = odometry()
    got = np.array(motion.getRobotPosition(True))  # [m, m, rad]
    after = odometry()  # (the base may still be settling: got lies between the two reads)
    assert np.all(got >= np.minimum(before, after) - 1e-5), (before, got, after)
    assert np.all(got <= np.maximum(before, after) + 1e-5), (before, got, after)
    assert -math.pi <= got[2] <= math.pi


def test_subscribe_get_image_remote_and_unsubscribe(world) -> None:
    video = world.service("ALVideoDevice")
    bottom = video.subscribeCamera("t", images.K_BOTTOM_CAMERA, images.K_QVGA, images.K_RGB, 15)
    depth = video.subscribeCamera("t", images.K_DEPTH_CAMERA, images.K_QVGA, images.K_DEPTH, 10)
    assert (bottom, depth) == ("t", "t_2")
    assert set(video.getSubscribers()) >= {"t", "t_2"}
    video.getImageRemote(bottom)  # the first frame of a camera builds its renderer
    time.sleep(0.3)  # (which stalls the simulation thread meanwhile)
    img = video.getImageRemote(bottom)
    now = time.time()
    assert list(img[:4]) == [320, 240, 3, images.K_RGB] and img[7] == images.K_BOTTOM_CAMERA
    stamp = img[4] + 1e-6 * img[5]
    assert 0.0 < now - stamp < 0.5  # the robot's wall clock, after the 50 ms latency
    assert video.releaseImage(bottom)
    rt = world.sim.runtime
    for _ in range(20):  # until the frame served is the simulator's newest
        d = video.getImageRemote(depth)
        metres, stamp, seq = rt.on_sim_thread(lambda: rt.world.latest("CameraDepth"))
        if rt.exposure_wall_time("CameraDepth", seq, stamp) == pytest.approx(
            d[4] + 1e-6 * d[5], abs=1e-6
        ):
            break
    assert list(d[:4]) == [320, 240, 2, images.K_DEPTH]
    mm = np.frombuffer(bytes(d[6]), "<u2").reshape(240, 320)
    # the simulator's 160x120 measurements [m] as millimetres, each served as a 2x2 block
    native = mm[::2, ::2]
    np.testing.assert_array_equal(native, np.rint(metres.astype(np.float64) * 1000.0))
    assert (native > 0).mean() > 0.2 and native.max() <= 6000  # 0.4-6 m, else 0
    np.testing.assert_array_equal(mm[1::2, 1::2], native)
    assert native.shape == (INTRINSICS["CameraDepth"].height, INTRINSICS["CameraDepth"].width)
    assert video.unsubscribe(bottom) and video.unsubscribe(depth)
    assert not video.unsubscribe(depth)
    with pytest.raises(RuntimeError, match="unknown handle"):
        video.getImageRemote(bottom)
    with pytest.raises(RuntimeError, match="colour space 11 not offered by camera 2"):
        video.subscribeCamera("x", images.K_DEPTH_CAMERA, images.K_QVGA, images.K_RGB, 10)


def test_image_content_is_the_simulators_frame(world) -> None:
    video = world.service("ALVideoDevice")
    handle = video.subscribeCamera("c", images.K_TOP_CAMERA, images.K_QVGA, images.K_BGR, 15)
    rt = world.sim.runtime
    for _ in range(20):  # until a frame is served and read back before the next arrives
        got = images.decode(video.getImageRemote(handle))
        image, stamp, seq = rt.on_sim_thread(lambda: rt.world.latest("CameraTop"))
        if rt.exposure_wall_time("CameraTop", seq, stamp) == pytest.approx(got.stamp, abs=1e-6):
            break
    else:
        raise AssertionError("never read the served frame back")
    np.testing.assert_array_equal(got.image, image)  # BGR on the wire, RGB decoded
    assert got.camera == images.K_TOP_CAMERA
    video.unsubscribe(handle)
