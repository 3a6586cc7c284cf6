"""Safe playback: limits, per-tick change, slow start, one sync write per tick, safe state on
interrupt and faults, dry run and mirror mode - on the virtual bus through its pty (pyserial path)."""
from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

from kinboot.core.robotmodel import RAD_PER_UNIT
from kinboot.hardware.dynamixel import ERR_OVERLOAD, OverloadError, ServoTimeout
from kinboot.hardware.dynamixel_robot import DynamixelRobot
from kinboot.hardware.virtualbus import VirtualBus
from kinboot.robot.interface import MirrorRobot, Robot
from kinboot.sim import SimRobot
from kinboot.transfer.playback import (
    PlaybackAdjustedWarning,
    PlaybackError,
    PlaybackInterrupted,
    PlaybackLimits,
    StartPoseNotReached,
    TrackingError,
    mirror_play,
    motion_from_targets,
    play,
    prepare_motion,
    safe_stop,
)
from kinboot.transfer.playback.motion import PreparedMotionError

RATE = 20.0
OPTS = {"timeout": 0.1}  # generous reply timeout: the tests must not fail on a busy machine
ELBOW, KNEE, ANKLE = 4, 12, 16  # r_elbow, r_knee, r_ankle_roll



def still(model, n: int) -> np.ndarray:
    return np.repeat(model.initial_pose[None], n, axis=0)


def jumpy_motion(model) -> np.ndarray:
    """A smooth elbow swing, a 0.6 rad elbow step at frame 3 and an ankle excursion beyond its limit."""
    q = still(model, 12)
    q[:, 5] += 0.3 * np.sin(np.linspace(0, np.pi, 12))  # l_elbow: smooth, untouched
    q[3:, ELBOW] += 0.6
    q[1:8, ANKLE] = model.upper[ANKLE] + 0.4
    return q


def eventually(cond, limit=2.0):
    t_end = time.monotonic() + limit
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError("condition not reached")
        time.sleep(0.002)


def assert_safe_hold(model, vb, hold_speed, skip=()):
    """Every servo (but ``skip``) has torque on, moves slowly and holds where it is."""
    hold_raw = int(model.speed_to_raw(hold_speed))
    servos = [vb.servo(s) for s in model.servo_ids if s not in skip]
    eventually(lambda: all(s.get("moving_speed") == hold_raw for s in servos))
    assert all(s.torque_on for s in servos)
    eventually(lambda: all(abs(s.get("goal_position") - vb.present_positions()[s.id]) <= 3 for s in servos))


# --------------------------------------------------------------------------- preparation (no bus)
def test_prepare_clamps_and_rate_limits_and_reports(model):
    q = jumpy_motion(model)
    lim = PlaybackLimits(max_speed=3.0, limit_margin=0.02)
    with pytest.warns(PlaybackAdjustedWarning, match="r_ankle_roll"):
        prep = prepare_motion(q, model, lim, RATE)
    lo, hi = lim.bounds(model)
    step = 3.0 / RATE
    f = prep.frames
    assert np.all(f >= lo - 1e-12) and np.all(f <= hi + 1e-12)
    assert np.abs(np.diff(f, axis=0)).max() <= step + 1e-12
    r = prep.report
    assert r["clamped"]["r_ankle_roll"] == {"frames": 7, "first_frame": 1, "last_frame": 7, "max_excess_rad": 0.42}
    assert r["rate_limited"]["r_elbow"] == {"frames": 3, "first_frame": 3, "last_frame": 5,
                                            "max_lag_rad": pytest.approx(0.6 - step)}
    assert r["appended_frames"] == 2  # the ankle needs 6 ticks to come back from its limit
    assert "l_elbow" not in r["rate_limited"] and "l_elbow" not in r["clamped"]
    np.testing.assert_array_equal(f[: q.shape[0], 5], q[:, 5])  # a joint within its limits is untouched
    assert f[-1, ELBOW] == pytest.approx(q[-1, ELBOW])  # caught up: ends in the final pose
    assert r["changed"] and r["n_frames"] == f.shape[0] == q.shape[0] + r["appended_frames"]
    assert "clamped: r_ankle_roll in 7 frame(s)" in prep.describe()


def test_prepare_leaves_a_safe_motion_alone_and_rejects_bad_input(model):
    q = still(model, 5)
    q[:, ELBOW] += np.linspace(0, 0.2, 5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        prep = prepare_motion(q, model, rate_hz=RATE)
    np.testing.assert_array_equal(prep.frames, q)
    assert not prep.changed and prep.describe() == "unchanged"
    # per-joint speed limits
    per = PlaybackLimits(max_speed=tuple([3.0] * 4 + [0.4] + [3.0] * 13))
    with pytest.warns(PlaybackAdjustedWarning):
        slow = prepare_motion(q, model, per, RATE)
    assert np.abs(np.diff(slow.frames[:, ELBOW])).max() == pytest.approx(0.02)
    bad = q.copy()
    bad[2, KNEE] = np.nan
    with pytest.raises(ValueError, match="frame 2, joint r_knee"):
        prepare_motion(bad, model)
    with pytest.raises(ValueError, match=r"\(T, 18\)"):
        prepare_motion(q[:, :5], model)
    with pytest.raises(ValueError, match="max_speed"):
        PlaybackLimits(max_speed=-1.0)
    with pytest.raises(ValueError, match="18 values"):
        PlaybackLimits(max_speed=(1.0, 2.0)).step_limit(RATE, 18)


def test_play_rejects_a_prepared_motion_that_was_edited(model):
    prep = prepare_motion(still(model, 4), model, rate_hz=RATE)
    sim = SimRobot(model)
    try:
        with pytest.raises(ValueError, match="prepared for 20 Hz"):
            play(sim, prep, rate_hz=50.0)
        prep.frames[2, KNEE] = model.upper[KNEE] + 1.0
        with pytest.raises(ValueError, match="break their limits"):
            play(sim, prep)
    finally:
        sim.close()


@pytest.mark.parametrize("edit, words", [
    (lambda p: p.frames.__setitem__((30, KNEE), np.nan), "non-finite angle \\(nan\\) at frame 30, joint r_knee"),
    (lambda p: p.frames.__setitem__((3, ELBOW), np.inf), "non-finite angle \\(inf\\) at frame 3, joint r_elbow"),
    (lambda p: setattr(p, "frames", p.frames[:, :17]), r"frames have shape \(40, 17\), expected \(T >= 1, 18\)"),
    (lambda p: setattr(p, "frames", p.frames[:0]), r"frames have shape \(0, 18\)"),
    (lambda p: setattr(p, "rate_hz", float("nan")), "rate_hz nan is not a rate > 0"),
    (lambda p: p.frames.__setitem__((5, ELBOW), p.frames[5, ELBOW] + 0.2),
     "r_elbow moves 0.2000 rad from frame 4 to 5"),
])
def test_play_checks_a_prepared_motion_before_the_first_tick(model, edit, words):
    prep = prepare_motion(still(model, 40), model, rate_hz=RATE)
    edit(prep)
    sim = SimRobot(model)
    sent = []
    sim.command_positions = lambda *a, **k: sent.append(a)  # type: ignore[method-assign]
    sim.set_torque = lambda *a, **k: sent.append(a)  # type: ignore[method-assign]
    try:
        with pytest.raises(PreparedMotionError, match=words):
            play(sim, prep)
        assert sent == []  # nothing reached the robot
    finally:
        sim.close()


def test_motion_from_targets(model):
    a = model.initial_pose
    b = a.copy()
    b[ELBOW] += 0.5
    q = motion_from_targets(np.stack([a, b, b]), [0.0, 0.5, 1.0], rate_hz=RATE)
    assert q.shape == (21, 18)
    np.testing.assert_allclose(q[0], a)
    np.testing.assert_allclose(q[10], b)
    np.testing.assert_allclose(q[20], b)
    assert np.all(np.diff(q[:11, ELBOW]) >= 0) and q[5, ELBOW] == pytest.approx(a[ELBOW] + 0.25)
    with pytest.raises(ValueError, match="start at 0"):
        motion_from_targets(np.stack([a, b]), [0.1, 0.5])


# --------------------------------------------------------------------------- dry run: limits and per-tick change
@pytest.fixture(scope="module")
def dry(model):
    """``play(dry_run=True)`` on a robot whose (virtual) servos sit off the initial pose."""
    start = model.initial_pose.copy()
    start[ELBOW] += 0.1
    raw = model.to_raw(start)
    with VirtualBus(model, positions=dict(zip(model.servo_ids, raw))) as vb_robot:
        with DynamixelRobot(model, vb_robot.device, **OPTS) as robot:
            before = dict(vb_robot.instruction_counts)
            lim = PlaybackLimits(max_speed=3.0, start_speed=1.0)
            with pytest.warns(PlaybackAdjustedWarning):
                res = play(robot, jumpy_motion(model), RATE, lim, dry_run=True)
            after = dict(vb_robot.instruction_counts)
    return res, lim, start, before, after


def test_dry_run_sends_nothing_to_the_robot_and_starts_from_its_posture(model, dry):
    res, lim, start, before, after = dry
    assert after.get("SYNC_WRITE", 0) == before.get("SYNC_WRITE", 0) == 0
    assert after.get("WRITE", 0) == before.get("WRITE", 0) == 0
    np.testing.assert_allclose(res.start_q, start, atol=RAD_PER_UNIT)
    assert res.servos is not None and res.servos.goal_raw.shape == (res.n_ticks, 18)
    assert res.stop_reason == "complete" and res.n_ticks == res.prepared.n_frames
    assert res.servos.final["torque"].all()
    # the virtual servos end at the final frame
    np.testing.assert_array_equal(res.servos.final["goal_raw"], model.to_raw(res.prepared.frames[-1]))
    s = res.summary()
    print("dry run:", {k: s[k] for k in ("ticks", "achieved_rate_hz", "period_error_p99_ms", "late_ticks",
                                         "tick_work_median_ms", "max_tracking_error_rad", "start_move_s")})


def test_commands_never_leave_the_joint_limits(model, dry):
    res, lim, *_ = dry
    lo, hi = lim.bounds(model)
    goals = np.vstack([res.servos.start_goal_raw, res.servos.goal_raw])
    q_goal = model.from_raw(goals)
    half = RAD_PER_UNIT / 2 + 1e-9
    assert np.all(q_goal >= lo - half) and np.all(q_goal <= hi + half)
    # the ankle did go to its (clamped) limit, so the clamp was exercised on the servo
    assert q_goal[:, ANKLE].max() == pytest.approx(hi[ANKLE], abs=half)


def test_no_goal_jumps_more_than_the_per_tick_limit(model, dry):
    res, lim, *_ = dry
    step = lim.step_limit(RATE, 18)
    q_goal = model.from_raw(res.servos.goal_raw)
    jumps = np.abs(np.diff(q_goal, axis=0))
    assert np.all(jumps <= step + RAD_PER_UNIT + 1e-9), jumps.max()
    # the 0.6 rad elbow step was spread over ticks at the limit, not sent at once
    elbow = q_goal[:, ELBOW]
    assert np.sum(np.abs(np.diff(elbow)) > step[ELBOW] / 2) >= 4
    # and every per-tick speed register is at most the max speed
    assert res.servos.speed_raw.max() <= int(model.speed_to_raw(lim.max_speed)) + 1
    print(f"largest goal change per tick {jumps.max():.4f} rad (limit {step.max():.4f} rad)")


# --------------------------------------------------------------------------- slow start and one sync write per tick
@pytest.fixture(scope="module")
def far_start(model):
    """Play from a posture 0.4 rad away from frame 0; record instruction counts and registers per tick."""
    with VirtualBus(model) as vb, DynamixelRobot(model, vb.device, **OPTS) as robot:
        q = still(model, 8)
        q[:, ELBOW] += 0.4 + np.linspace(0, 0.2, 8)
        q[:, KNEE] += 0.3
        lim = PlaybackLimits(start_speed=1.0, start_tolerance=0.03)
        log = {"start_speed": [], "start_q": [], "counts": [], "goal": []}

        def on_start(t, qq):
            log["start_speed"].append([vb.servo(s).get("moving_speed") for s in model.servo_ids])
            log["start_q"].append(qq)

        def on_tick(k, t, qq):
            log["counts"].append(dict(vb.instruction_counts))
            log["goal"].append([vb.servo(s).get("goal_position") for s in model.servo_ids])

        counts0 = dict(vb.instruction_counts)
        res = play(robot, q, RATE, lim, on_tick=on_tick, on_start=on_start)
    return res, lim, q, log, counts0


def test_slow_start_moves_at_the_start_speed_and_waits_for_the_tolerance(model, far_start):
    res, lim, q, log, _ = far_start
    speeds = np.array(log["start_speed"])
    assert speeds.max() <= int(model.speed_to_raw(lim.start_speed))  # small moving-speed registers
    assert speeds[0, ELBOW] == int(model.speed_to_raw(lim.start_speed))  # the farthest joint sets the pace
    # joints arrive together: the knee (0.3 of 0.4 rad) moves at 3/4 of the start speed
    assert speeds[0, KNEE] == pytest.approx(0.75 * speeds[0, ELBOW], abs=1)
    off = np.abs(np.array(log["start_q"]) - q[0]).max(axis=1)
    assert np.all(off[:-1] > lim.start_tolerance) and off[-1] <= lim.start_tolerance
    assert len(off) >= 3  # several samples of the approach, not a jump
    # frame 1 was only sent at tick 0, after the approach ended within the tolerance
    assert np.abs(res.q[0] - q[0]).max() <= lim.start_tolerance
    np.testing.assert_array_equal(log["goal"][0], model.to_raw(q[1]))
    print(f"start move: {len(off)} samples, {res.start_move_s:.2f} s for 0.4 rad at {lim.start_speed} rad/s")


def test_one_sync_write_per_tick(model, far_start):
    res, _, q, log, counts0 = far_start
    sync = np.array([c.get("SYNC_WRITE", 0) for c in log["counts"]])
    reads = np.array([c.get("READ", 0) for c in log["counts"]])
    writes = np.array([c.get("WRITE", 0) for c in log["counts"]])
    assert res.n_ticks == len(q) == len(sync)
    np.testing.assert_array_equal(np.diff(sync), [1] * (len(q) - 2) + [0])  # the last tick only samples
    assert np.all(np.diff(reads) >= 18)  # a position read per servo per tick (more if one was retried)
    assert np.all(writes == writes[0])  # no acknowledged writes while streaming
    # per-tick goals are the frames, in order
    np.testing.assert_array_equal(np.array(log["goal"])[:-1], model.to_raw(q[1:]))
    print(f"{len(q)} ticks: {sync[-1] - sync[0] + 1} sync writes, {reads[-1] - reads[0] + 18} reads "
          f"(18 per tick, plus retries)")


# --------------------------------------------------------------------------- interrupts and faults
def swing(model, n=10) -> np.ndarray:
    q = still(model, n)
    q[:, ELBOW] += np.linspace(0, 1.2, n)  # 2.7 rad/s: still moving when stopped
    q[:, KNEE] += np.linspace(0, 0.6, n)
    return q


@pytest.fixture()
def vb(model):
    with VirtualBus(model) as v:
        yield v


def test_interrupt_leaves_the_servos_holding_and_names_the_tick(model, vb):
    robot = DynamixelRobot(model, vb.device, **OPTS)

    def on_tick(k, t, q):
        if k == 4:
            raise KeyboardInterrupt

    try:
        with pytest.raises(PlaybackInterrupted) as ei:
            play(robot, swing(model), RATE, on_tick=on_tick)
        e = ei.value
        assert isinstance(e, KeyboardInterrupt)
        assert e.tick == 4 and e.phase == "play" and e.time_s == pytest.approx(0.2)
        assert "interrupted at tick 4 (t=0.20" in str(e) and "safe stop: safe torque policy 'hold'" in str(e)
        assert e.result.n_ticks == 5 and e.result.stop_reason == "interrupt"
        assert_safe_hold(model, vb, robot.hold_speed)
        held = model.from_raw([vb.servo(s).get("goal_position") for s in model.servo_ids])
        assert held[KNEE] < swing(model)[-1, KNEE] - 0.1  # stopped mid-way, not at the end
    finally:
        robot.close()


def test_interrupt_with_torque_off_policy(model, vb):
    with DynamixelRobot(model, vb.device, safe_torque="off", **OPTS) as robot:
        with pytest.raises(PlaybackInterrupted, match="torque off on all joints"):
            play(robot, swing(model), RATE, on_tick=lambda k, t, q: (_ for _ in ()).throw(KeyboardInterrupt)
                 if k == 3 else None)
        eventually(lambda: not any(s.torque_on for s in vb.servos))


def test_servo_error_bits_mid_playback(model, vb):
    sid = model.servo_ids[ELBOW]

    def on_tick(k, t, q):
        if k == 3:
            vb.set_error_bits(sid, ERR_OVERLOAD)

    with DynamixelRobot(model, vb.device, **OPTS) as robot:
        with pytest.raises(PlaybackError) as ei:
            play(robot, swing(model), RATE, on_tick=on_tick)
        e = ei.value
        assert isinstance(e.__cause__, OverloadError)
        assert e.servo_id == sid and e.tick == 4
        assert f"at servo {sid} (r_elbow) at tick 4 (t=0.20" in str(e)
        assert not vb.servo(sid).torque_on  # the overloaded servo's alarm shutdown
        assert_safe_hold(model, vb, robot.hold_speed, skip=(sid,))


def test_lost_replies_mid_playback_leave_the_servos_holding(model, vb):
    sid = model.servo_ids[KNEE]

    def on_tick(k, t, q):
        if k == 2:
            vb.drop_replies(sid, 10)

    with DynamixelRobot(model, vb.device, timeout=0.05, retries=1) as robot:
        with pytest.raises(PlaybackError) as ei:
            play(robot, swing(model), RATE, on_tick=on_tick)
        e = ei.value
        assert isinstance(e.__cause__, ServoTimeout) and e.servo_id == sid and e.tick == 3
        print("error message:", e)
        assert "(r_knee) at tick 3" in str(e)
        assert_safe_hold(model, vb, robot.hold_speed)


def test_pulled_cable_mid_playback_stops_with_a_clear_error(model, vb):
    def on_tick(k, t, q):
        if k == 2:
            vb.pull_cable()

    robot = DynamixelRobot(model, vb.device, timeout=0.04, retries=1)
    with pytest.raises(PlaybackError) as ei:
        play(robot, swing(model), RATE, on_tick=on_tick)
    e = ei.value
    assert isinstance(e.__cause__, ServoTimeout) and e.servo_id == model.servo_ids[0] and e.tick == 3
    assert "ServoTimeout" in str(e) and "at tick 3 (t=0.15" in str(e) and "safe stop" in str(e)
    assert e.result.n_ticks == 3
    assert vb.wait_idle()  # what was sent while the cable was out is lost
    sync = vb.instruction_counts["SYNC_WRITE"]
    vb.plug_cable()
    robot.close()  # the policy again, now that the cable is back: the robot holds
    assert_safe_hold(model, vb, robot.hold_speed)
    assert vb.instruction_counts["SYNC_WRITE"] == sync + 1  # only the hold of close: playback had ended


def test_start_pose_out_of_reach_raises_in_the_start_phase(model, vb):
    vb.servo(model.servo_ids[KNEE]).speed_scale = 0.01  # a servo that can hardly move
    q = still(model, 4)
    q[:, KNEE] += 0.5
    with DynamixelRobot(model, vb.device, **OPTS) as robot:
        with pytest.raises(PlaybackError) as ei:
            play(robot, q, RATE, PlaybackLimits(start_speed=1.0, start_timeout=0.3))
        e = ei.value
        assert isinstance(e.__cause__, StartPoseNotReached) and e.phase == "start" and e.tick is None
        assert "move to the start pose" in str(e) and "r_knee by 0.4" in str(e)
        assert e.result.n_ticks == 0
        assert_safe_hold(model, vb, robot.hold_speed)


def test_tracking_error_limit_aborts(model):
    sim = SimRobot(model)
    try:
        q = still(model, 10)
        q[:, ELBOW] += np.linspace(0, 1.3, 10)
        sim.hand_hold(model.initial_pose[[ELBOW]], joints=["r_elbow"], force=50.0)  # something blocks the elbow
        with pytest.raises(PlaybackError, match="r_elbow is .* rad from its frame") as ei:
            play(sim, q, RATE, PlaybackLimits(max_tracking_error=0.2))
        assert ei.value.tick in (2, 3, 4)  # 0.14 rad per tick: caught within a tick or two of 0.2 rad
        assert isinstance(ei.value.__cause__, TrackingError)
        assert "holding the present position" in ei.value.safe_stop
    finally:
        sim.close()


class Spy(Robot):
    """Forwards to ``inner`` and records every command (goal, speed)."""

    def __init__(self, inner: Robot):
        self.inner, self.model, self.sent = inner, inner.model, []

    def now(self):
        return self.inner.now()

    def wait_until(self, t):
        self.inner.wait_until(t)

    def _read_positions(self):
        return self.inner.read_positions()

    def _command_positions(self, idx, q, speed):
        self.sent.append((np.array(q), None if speed is None else np.array(speed)))
        self.inner.command_positions(q, joints=[self.joint_names[i] for i in idx], speed=speed)

    def _set_torque(self, idx, enabled):
        self.inner.set_torque(enabled, [self.joint_names[i] for i in idx])


def test_on_tick_false_stops_and_holds(model):
    sim = SimRobot(model)
    try:
        spy = Spy(sim)
        res = play(spy, swing(model), RATE, on_tick=lambda k, t, q: k != 3)
        assert res.stop_reason == "stopped" and res.n_ticks == 4
        assert len(spy.sent) == 1 + 4 + 1  # start move, one per tick, the hold
        goal, speed = spy.sent[-1]  # the hold: where it is, at the slow hold speed
        np.testing.assert_allclose(speed, PlaybackLimits().hold_speed)
        np.testing.assert_allclose(goal, res.q[-1], atol=0.05)
    finally:
        sim.close()


def test_safe_stop_on_a_mirror_robot_stops_both(model, vb):
    sim = SimRobot(model)
    with DynamixelRobot(model, vb.device, **OPTS) as real:
        real.set_torque(True)
        done = safe_stop(MirrorRobot(real, sim))
        assert done.startswith("primary: safe torque policy 'hold'") and "secondary: holding" in done
    sim.close()


# --------------------------------------------------------------------------- mirror mode
def test_mirror_play_drives_sim_and_virtual_bus_together(model, vb):
    sim = SimRobot(model)
    q = still(model, 12)
    q[:, ELBOW] += 0.5 * np.sin(np.linspace(0, np.pi, 12))
    q[:, 5] -= 0.5 * np.sin(np.linspace(0, np.pi, 12))
    try:
        with DynamixelRobot(model, vb.device, **OPTS) as real:
            goals = []
            elbow = vb.servo(model.servo_ids[ELBOW])
            out = mirror_play(sim, real, q, RATE, on_tick=lambda k, t, qq: goals.append(elbow.get("goal_position")))
        assert out.real_q.shape == out.sim_q.shape == (12, 18) and out.t.shape == (12,)
        assert np.array(goals)[:-1].tolist() == model.to_raw(q[1:])[:, ELBOW].tolist()  # the bus got every frame
        for trace in (out.real_q, out.sim_q):  # both followed the swing
            assert trace[6, ELBOW] - trace[0, ELBOW] > 0.3
            assert np.abs(trace[:, ELBOW] - q[:, ELBOW]).max() < 0.35
        gap = out.gap()
        assert gap.shape == (18,) and np.all(np.isfinite(gap))
        print(f"mirror: elbow gap sim vs virtual bus {gap[ELBOW]:.3f} rad, max over joints {gap.max():.3f} rad")
    finally:
        sim.close()


def test_heading_is_the_yaw_whatever_the_pitch_even_lying():
    """A robot lying on its back or face-down (90 deg of pitch) still has the heading it will face when up;
    the forward axis alone is vertical there and its yaw would be arbitrary (it flipped by 180 deg between
    engines)."""
    import math

    import pybullet as pb

    from kinboot.transfer.roboplus import heading

    for yaw in (0.0, 0.7, -2.0, 3.0):
        for pitch in (0.0, 0.4, -math.pi / 2, math.pi / 2, -1.2):
            q = np.array(pb.getQuaternionFromEuler((0.0, pitch, yaw)))
            assert heading(q) == pytest.approx(yaw, abs=1e-9)
        tipped = np.array(pb.getQuaternionFromEuler((0.0, -math.pi / 2 + 1e-4, yaw)))  # just off vertical
        assert heading(tipped) == pytest.approx(yaw, abs=1e-6)
        for roll, pitch in ((0.02, -math.pi / 2), (-0.05, math.pi / 2)):  # lying, rolled a little to one side
            rolled = np.array(pb.getQuaternionFromEuler((roll, pitch, yaw)))
            d = (heading(rolled) - yaw + math.pi) % (2 * math.pi) - math.pi
            assert abs(d) <= abs(roll) + 1e-9, (yaw, roll, pitch, heading(rolled))
