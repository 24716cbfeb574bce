"""Bad observations raise a clear exception and leave the controller exactly as it was: the
next good cycle commands what a controller that never saw the bad input commands."""

import numpy as np
import pytest

import secmpc
from conftest import example

NAN = float("nan")


def good_cycles(program, ctrl, count, dt=0.05):
    """`count` good cycles of a robot resting at home, at t = 0, dt, …; the last command."""
    for k in range(count):
        cmd = ctrl.cycle(k * dt, program.home, np.zeros(7), program.initial_poses)
    return cmd


def snapshot(cmd):
    """Everything a command says, its path included."""
    times, path = cmd.path
    return (cmd.phase_index, cmd.done, cmd.time_to_go, cmd.events, cmd.warnings, times.tolist(), path.tolist())


def with_pose(program, name, pose):
    objects = dict(program.initial_poses)
    objects[name] = pose
    return objects


# case -> (the bad arguments of the cycle, the exception, its message).
CASES = {
    "q too short": (dict(q=np.zeros(6)), ValueError, "joint positions: expected 7 values, got 6"),
    "qdot too long": (dict(qdot=np.zeros(8)), ValueError, "joint velocities: expected 7 values, got 8"),
    "NaN in q": (dict(q=np.array([0, NAN, 0, -2, 0, 1.5, 0.7])), ValueError, "joint positions contains a value that is not finite"),
    "inf in qdot": (dict(qdot=np.array([0, 0, float("inf"), 0, 0, 0, 0])), ValueError, "joint velocities contains a value that is not finite"),
    "NaN time": (dict(time=NAN), ValueError, "the observation time is not finite"),
    "time backwards": (dict(time=0.05), ValueError, "observation time 0.05 is before the last one, 0.1"),
    "unknown object": (dict(objects={"t9": None}), ValueError, "unknown object 't9' (objects: t1, t2, t3, t4)"),
    "position of 2": (dict(objects="t1:short"), ValueError, "object `t1` position: expected 3 values, got 2"),
    "position array of 4": (dict(objects="t1:long"), ValueError, "object `t1` position: expected 3 values, got 4"),
    "quaternion array of 3": (dict(objects="t2:quat3"), ValueError, "object `t2` quaternion (w, x, y, z): expected 4 values, got 3"),
    "NaN quaternion": (dict(objects="t2:nan"), ValueError, "object poses contains a value that is not finite"),
    "zero quaternion": (dict(objects="t3:zero"), ValueError, "object poses contains a value that is not finite"),
    "pose not a pair": (dict(objects="t4:list"), TypeError, "expected (position, quaternion) or None"),
    "q of strings": (dict(q=["a"] * 7), TypeError, ""),
    "q a matrix": (dict(q=np.zeros((7, 1))), TypeError, ""),
}

POSES = {
    "short": ([0.5, 0.2], [1, 0, 0, 0]),
    "long": (np.array([0.5, 0.2, 0.4, 0.0]), np.array([1.0, 0, 0, 0])),
    "quat3": (np.array([0.4, -0.3, 0.3]), np.array([1.0, 0, 0])),
    "nan": ([0.4, -0.3, 0.3], [NAN, 0, 0, 0]),
    "zero": ([0.6, 0.0, 0.55], [0, 0, 0, 0]),
    "list": [[0.3, 0.3, 0.5], [1, 0, 0, 0]],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_observation_raises_and_leaves_the_controller_unchanged(reach, case):
    bad, exception, message = CASES[case]
    ctrl, fresh = secmpc.Controller(reach), secmpc.Controller(reach)
    good_cycles(reach, ctrl, 3)
    good_cycles(reach, fresh, 3)
    args = dict(time=0.1 + 1e-9, q=reach.home, qdot=np.zeros(7), objects=reach.initial_poses)
    args.update(bad)
    if isinstance(args["objects"], str):
        name, kind = args["objects"].split(":")
        args["objects"] = with_pose(reach, name, POSES[kind])
    with pytest.raises(exception) as e:
        ctrl.cycle(args["time"], args["q"], args["qdot"], args["objects"])
    assert message in str(e.value)
    with pytest.raises(exception) as e:
        ctrl.observe(args["time"], args["q"], args["qdot"], args["objects"])
    assert message in str(e.value)
    after = ctrl.cycle(0.15, reach.home, np.zeros(7), reach.initial_poses)
    expected = fresh.cycle(0.15, reach.home, np.zeros(7), reach.initial_poses)
    assert snapshot(after) == snapshot(expected)


def test_the_comparison_sees_a_changed_state(reach):
    """Negative control: one extra *good* cycle with a moved target changes the next command,
    so the test above would notice a bad input that leaked into the state."""
    ctrl, fresh = secmpc.Controller(reach), secmpc.Controller(reach)
    good_cycles(reach, ctrl, 3)
    good_cycles(reach, fresh, 3)
    moved = with_pose(reach, "t1", ([0.45, 0.25, 0.35], [1, 0, 0, 0]))
    ctrl.cycle(0.1 + 1e-9, reach.home, np.zeros(7), moved)
    after = ctrl.cycle(0.15, reach.home, np.zeros(7), reach.initial_poses)
    expected = fresh.cycle(0.15, reach.home, np.zeros(7), reach.initial_poses)
    assert snapshot(after) != snapshot(expected)


def test_the_first_cycle_needs_every_object(reach):
    ctrl = secmpc.Controller(reach)
    objects = dict(reach.initial_poses)
    objects["t3"] = None
    with pytest.raises(ValueError, match=r"object #2 has never been seen \(`t3`"):
        ctrl.cycle(0.0, reach.home, np.zeros(7), objects)
    ctrl.cycle(0.0, reach.home, np.zeros(7), reach.initial_poses)


def test_bad_run_and_timing_arguments(tmp_path):
    reach = example("reach.seq")
    with pytest.raises(secmpc.CompileError):
        secmpc.run(tmp_path)  # a directory, not a program
    with pytest.raises(ValueError, match="trials"):
        secmpc.run(reach, trials=0)
    with pytest.raises(ValueError, match="no scenario `nope`"):
        secmpc.run(reach, scenario="nope")
    with pytest.raises(ValueError, match="plant setting `warp`"):
        secmpc.run(reach, warp=9.0)
    with pytest.raises(ValueError, match="cycle and duration must be positive"):
        secmpc.run(reach, duration=-1.0)
    with pytest.raises(ValueError, match="`x0\\[0\\]` is not finite"):
        secmpc.timing([NAN], [0], [[1]], 1.0)
    with pytest.raises(ValueError, match="`waypoints\\[1\\]` has 1 entries, `x0` has 2"):
        secmpc.timing([0, 0], [0, 0], [[1, 1], [1]], 1.0)
    with pytest.raises(ValueError, match="`vmax` has 2 entries"):
        secmpc.timing([0], [0], [[1]], 1.0, vmax=[1, 2])
    with pytest.raises(ValueError, match="`amax` must be > 0"):
        secmpc.timing([0], [0], [[1]], 1.0, amax=0)
    with pytest.raises(ValueError, match="`stops\\[0\\]` is 2: there is no such waypoint"):
        secmpc.timing([0], [0], [[1], [2]], 1.0, stops=[2])
    with pytest.raises(ValueError, match="`stops\\[0\\]` must be a waypoint index"):
        secmpc.timing([0], [0], [[1]], 1.0, stops=[-1])
    with pytest.raises(ValueError, match="go together"):
        secmpc.timing([0], [0], [[1]], 1.0, first_velocity=[0.1])
    with pytest.raises(ValueError, match="`first_velocity` has 2 entries"):
        secmpc.timing([0], [0], [[1]], 1.0, first_velocity=[0.1, 0.2], first_at=1.0)
    with pytest.raises(ValueError, match="`first_at` must be"):
        secmpc.timing([0], [0], [[1]], 1.0, first_velocity=[0.1], first_at=float("nan"))

