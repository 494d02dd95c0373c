"""NaoqiRobot (pepper_task/naoqi/robot.py) against the simulated robot over qi: velocity
control on the angle interface, the base, the clock and the frames, and the two ways a
connection ends (the robot vanishes, the client vanishes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from naoqi_helpers import PEPPER_TASK, served, start_naoqi_sim, stop_naoqi_sim, wait_until

from pepper_task.naoqi.robot import NaoqiRobot, NaoqiSettings, import_qi
from sim.world import INTRINSICS

# libqi in a pytest process of its own (make test: `pytest -m qi`): a worker that had run
# other tests segfaulted in libqi when a peer died, while these tests alone pass
pytestmark = pytest.mark.qi

#: [s] wall time for the base to come to rest after a stop: it decelerates on the simulated
#: clock, which slips behind the wall clock on a machine that cannot keep real time
#: (sim.naoqi_services.SimRuntime.slip_s)
AT_REST_WITHIN_S = 2.0


@pytest.fixture(scope="module")
def world():
    with served(seed=1, start=False) as s:
        yield s


@pytest.fixture(scope="module")
def robot(world):
    r = NaoqiRobot(world.url, NaoqiSettings(watchdog=False)).connect()
    yield r
    r.close()


def test_connect_prepares_the_robot(world, robot) -> None:
    motion = world.service("ALMotion")
    assert world.service("ALAutonomousLife").getState() == "disabled"
    assert not world.service("ALBasicAwareness").isEnabled()
    assert motion.robotIsWakeUp()  # woken after autonomous life's rest
    m = world.sim.motion
    assert (m.breath, m.idle_posture, m.move_arms) == (False, False, (False, False))
    assert len(world.service("ALVideoDevice").getSubscribers()) == 3


def test_joint_state_and_limits_are_the_simulators(world, robot) -> None:
    names = ["RShoulderPitch", "HeadYaw", "KneePitch"]
    lo, hi, vmax = robot.joint_limits(names)
    slo, shi, svmax = world.sim.runtime.robot.joint_limits(names)
    np.testing.assert_allclose(np.stack([lo, hi, vmax]), np.stack([slo, shi, svmax]), rtol=1e-6)
    robot.advance()
    with world.sim.runtime.lock:
        q = world.sim.runtime.robot.joint_positions(names)
    np.testing.assert_allclose(robot.joint_positions(names), q, atol=2e-3)  # a period apart


def test_joint_velocity_realised_by_set_angles(world, robot) -> None:
    v = -0.4  # [rad/s]
    robot.advance()
    q0, target0 = robot.joint_positions(["RShoulderPitch"])[0], robot._target["RShoulderPitch"]
    sent0, late0 = robot._last_send, robot.overruns
    sim = world.server["sim"].runtime.world
    sim0 = sim.time  # [s] the simulated clock at sent0
    robot.set_joint_velocities({"RShoulderPitch": v})
    calls = _Recorder(robot.motion)
    robot.motion = calls
    try:
        robot.advance()
    finally:
        robot.motion = calls.service
    # one setAngles(names, angles [rad], fractionMaxSpeed = 1.5 |v| / vmax) a period
    (names, angles, fraction), *_ = [a for m, a in calls.calls if m == "setAngles"]
    vmax = robot.joint_limits(["RShoulderPitch"])[2][0]
    assert names == ["RShoulderPitch"] and fraction == pytest.approx(1.5 * abs(v) / vmax)
    assert 2 * v * robot.control_dt <= angles[0] - target0 < 0  # q* + v dt (dt: real, <= 2)
    for _ in range(29):
        robot.advance()
    target = robot._target["RShoulderPitch"]
    if robot.overruns == late0:  # no period was late by more than one (they would be cut)
        # the target integrates v over the real time between the commands
        assert target - target0 == pytest.approx(v * (robot._last_send - sent0), rel=1e-9)
    moved = robot.joint_positions(["RShoulderPitch"])[0] - q0
    # the target integrates the wall clock, the joint moves on the simulated one, which falls
    # behind when the machine cannot keep real time (sim.naoqi_services.SimRuntime slips)
    behind = max(0.0, (robot._last_send - sent0) - (sim.time - sim0))
    # the joint trails its target by at most about a period, and what the simulation lagged
    assert moved == pytest.approx(target - target0, abs=abs(v) * (2 * robot.control_dt + behind))
    assert abs(moved) > 25 * abs(v) * robot.control_dt
    robot.stop()
    q_stop, held = robot.joint_positions(["RShoulderPitch"])[0], robot._target["RShoulderPitch"]
    for _ in range(10):
        robot.advance()
    # stopped at once: the joint halts at the target of the stop, which the last snapshot
    # trailed by less than two periods of motion
    assert abs(held - q_stop) <= abs(v) * 2 * robot.control_dt
    assert robot.joint_positions(["RShoulderPitch"])[0] == pytest.approx(held, abs=2e-3)
    assert robot.is_stopped()


class _Recorder:
    """Forwards calls to a qi service and records (method, args)."""

    def __init__(self, service: object) -> None:
        self.service = service
        self.calls: list[tuple[str, tuple]] = []

    def __getattr__(self, method: str):
        def call(*args, **kwargs):
            self.calls.append((method, args))
            return getattr(self.service, method)(*args, **kwargs)

        return call


def test_base_twist_through_move_and_stop_move(world, robot) -> None:
    yaw0 = robot.base_odometry()[2]
    robot.set_base_velocity(0.0, 0.0, 0.6)
    calls = _Recorder(robot.motion)
    robot.motion = calls
    try:
        robot.advance()
        robot.advance()
    finally:
        robot.motion = calls.service
    # move(vx [m/s], vy [m/s], wz [rad/s]) re-sent every period
    assert [a for m, a in calls.calls if m == "move"] == [(0.0, 0.0, 0.6)] * 2
    with world.sim.runtime.lock:
        t_moving = world.sim.runtime.world.time  # the first move() has arrived by now
    for _ in range(28):
        robot.advance()
    with world.sim.runtime.lock:
        t_read = world.sim.runtime.world.time
    turned = robot.base_odometry()[2] - yaw0
    # 0.6 rad/s over the simulated time of the move, less its 0.2 s ramp (3 rad/s^2) and lag
    assert turned == pytest.approx(0.6 * (t_read - t_moving), abs=0.6 * 0.25)
    assert world.service("ALMotion").moveIsActive()
    robot.set_base_velocity(0.0, 0.0, 0.0)
    robot.advance()
    assert not world.service("ALMotion").moveIsActive()  # stopMove() when the twist is zero
    for _ in range(10):
        robot.advance()
    yaw = robot.base_odometry()[2]
    robot.advance()
    assert robot.base_odometry()[2] == pytest.approx(yaw, abs=1e-3)  # the base settling


def test_frames_are_stamped_on_the_robot_clock(world, robot) -> None:
    robot.advance()
    frame = robot.camera_frame("CameraBottom")
    assert frame.image.shape == (240, 320, 3) and frame.intrinsics == INTRINSICS["CameraBottom"]
    assert 0.0 < robot.time - frame.stamp < 0.4  # exposure 50-120 ms ago, on this clock
    assert robot.camera_frame("CameraBottom") is frame  # once a period
    seqs = []
    for _ in range(10):
        robot.advance()
        seqs.append(robot.camera_frame("CameraBottom").seq)
    assert seqs == sorted(seqs) and seqs[-1] - seqs[0] >= 4  # 15 fps at 20 Hz
    depth = robot.depth_frame()
    assert depth.depth.shape == (120, 160) and depth.intrinsics == INTRINSICS["CameraDepth"]
    assert np.nanmax(depth.depth) <= 6.0 and depth.depth.dtype == np.float32


def test_hand_is_one_set_angles_with_naoqi_convention(world, robot) -> None:
    motion = world.service("ALMotion")
    robot.set_hand(1.0)  # closed: RHand 0 in NAOqi's convention
    robot.advance()
    wait_until(lambda: motion.getAngles("RHand", False)[0] < 1e-3, timeout=2.0)
    robot.set_hand(0.0)
    robot.advance()
    wait_until(lambda: motion.getAngles("RHand", False)[0] > 0.999, timeout=2.0)


LOST_DRIVER = textwrap.dedent(
    """
    import json, sys, time
    from pepper_task.naoqi.robot import NaoqiRobot, NaoqiSettings, RobotConnectionLost
    robot = NaoqiRobot(sys.argv[1], NaoqiSettings(watchdog=False)).connect()
    robot.advance()
    print("connected", flush=True)
    sys.stdin.readline()  # the server has been killed
    t0, message = time.monotonic(), ""
    try:
        for _ in range(100):
            robot.advance()
    except RobotConnectionLost as exc:
        message = str(exc)
    elapsed = time.monotonic() - t0
    robot.stop()  # never raises once the connection is gone
    robot.close()
    print(json.dumps({"elapsed": elapsed, "message": message, "dt": robot.control_dt,
                      "lost": bool(robot.connection_lost)}), flush=True)
    """
)


def test_stopped_server_is_a_lost_connection_within_a_second(tmp_path: Path) -> None:
    # the client in a process of its own, with one qi session: libqi has segfaulted in its
    # own thread when a peer died under a process that held other sessions (this module's
    # served world and its client)
    proc, url = start_naoqi_sim(seed=2)
    driver = subprocess.Popen(
        [sys.executable, "-c", LOST_DRIVER, url],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert driver.stdin is not None and driver.stdout is not None
        assert driver.stdout.readline().strip() == "connected"
        proc.kill()  # kill -9: the socket closes
        driver.stdin.write("killed\n")
        driver.stdin.flush()
        out, _ = driver.communicate(timeout=30)
        assert driver.returncode == 0
        got = json.loads(out.strip().splitlines()[-1])
        assert got["message"].startswith("lost connection to the robot")
        assert got["elapsed"] < 1.0 + got["dt"]
        assert got["lost"]
    finally:
        if driver.poll() is None:
            driver.kill()
        stop_naoqi_sim(proc)


DRIVER = textwrap.dedent(
    """
    import sys
    from pepper_task.naoqi.robot import NaoqiRobot, NaoqiSettings
    robot = NaoqiRobot(sys.argv[1], NaoqiSettings(watchdog=sys.argv[2] == "1")).connect()
    robot.set_base_velocity(-0.1, 0.0, 0.4)  # backwards, away from the table, turning
    robot.set_joint_velocities({"RShoulderPitch": -0.3})
    for k in range(400):
        robot.advance()
        if k == 20:
            print("driving", flush=True)
    """
)


def _drive_then_kill(url: str, watchdog: bool) -> None:
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER, url, "1" if watchdog else "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert driver.stdout is not None
    assert driver.stdout.readline().strip() == "driving"
    os.kill(driver.pid, signal.SIGKILL)  # the client vanishes: no stop, no close
    driver.wait(timeout=10)


@pytest.mark.parametrize("watchdog", [True, False], ids=["watchdog", "naoqi_alone"])
def test_killed_client_base_and_arm(world, watchdog: bool) -> None:
    motion = world.service("ALMotion")
    _drive_then_kill(world.url, watchdog)
    t_kill = time.monotonic()
    if not watchdog:
        # NAOqi's own behaviour, reproduced: the last move goes on; the joints do not
        time.sleep(1.5)
        assert motion.getRobotVelocity() == pytest.approx([-0.1, 0.0, 0.4], abs=0.03)
        q = motion.getAngles("RShoulderPitch", True)[0]
        time.sleep(0.3)
        assert motion.getAngles("RShoulderPitch", True)[0] == pytest.approx(q, abs=1e-3)
        motion.stopMove()
        return
    # the watchdog: stopMove() as the pipe closes; at rest after the base's deceleration
    stopped = wait_until(lambda: not motion.moveIsActive(), timeout=1.0)
    assert stopped < 0.5  # the bound on the stop command, measured
    rest = AT_REST_WITHIN_S
    wait_until(lambda: np.allclose(motion.getRobotVelocity(), 0.0, atol=5e-3), timeout=rest)
    assert time.monotonic() - t_kill < rest
    # the arm: its last target was at most one period ahead
    q = motion.getAngles("RShoulderPitch", True)[0]
    time.sleep(0.3)
    assert motion.getAngles("RShoulderPitch", True)[0] == pytest.approx(q, abs=1e-3)


def test_server_killed_mid_run_client_exits_1_with_the_reason(tmp_path: Path) -> None:
    proc, url = start_naoqi_sim(seed=0)
    out = tmp_path / "run"
    try:
        client = subprocess.Popen(
            [*PEPPER_TASK, "run", "--robot", url, "--seed", "0", "--no-gif", "--no-video",
             "--quiet", "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        ticks = out / "ticks.jsonl"
        wait_until(lambda: ticks.exists() and ticks.read_text().count("\n") > 40, timeout=60.0)
        proc.kill()
        t0 = time.monotonic()
        code = client.wait(timeout=30)
        assert time.monotonic() - t0 < 5.0
        assert code == 1
        report = json.loads((out / "report.json").read_text())
        assert not report["success"] and report["ground_truth"] is False
        assert report["failure_reason"].startswith("lost connection to the robot")
        assert report["connection_lost"]
        assert report["sim_time_s"] >= 2.0  # about 40 ticks ran on the robot's clock
    finally:
        stop_naoqi_sim(proc)


def test_mission_client_killed_mid_run_the_robot_stops(tmp_path: Path) -> None:
    proc, url = start_naoqi_sim(seed=4)
    watcher = None
    try:
        client = subprocess.Popen(
            [*PEPPER_TASK, "run", "--robot", url, "--seed", "4", "--no-gif", "--no-video",
             "--quiet", "--out", str(tmp_path / "run")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        qi = import_qi()
        watcher = qi.Session()
        watcher.connect(url)
        motion = watcher.service("ALMotion")
        wait_until(motion.moveIsActive, timeout=60.0, period=0.01)  # the mission drives the base
        os.kill(client.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        client.wait(timeout=10)
        assert wait_until(lambda: not motion.moveIsActive(), timeout=1.0) < 0.5
        rest = AT_REST_WITHIN_S
        wait_until(lambda: np.allclose(motion.getRobotVelocity(), 0.0, atol=5e-3), timeout=rest)
        assert time.monotonic() - t_kill < rest
    finally:
        if watcher is not None:
            watcher.close()
        stop_naoqi_sim(proc)
