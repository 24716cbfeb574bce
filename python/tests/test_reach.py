"""examples/reach.seq in a perfect-tracking Python loop, to `done`."""

import numpy as np
import pytest


@pytest.mark.parametrize("dt", [0.1, 0.03])
def test_reach_runs_to_done_through_every_phase_in_order(reach, tracker, dt):
    robot = tracker(reach)
    phases, cycles = [], 0
    while robot.time < 30.0:
        cmd = robot.step(dt)
        cycles += 1
        if not phases or phases[-1] != cmd.phase:
            phases.append(cmd.phase)
        assert cmd.warnings == [], cmd.warnings
        if cmd.done:
            break
    assert cmd.done, f"not done after {robot.time:.2f} s in phase {cmd.phase}"
    assert phases == reach.phases
    assert cmd.phase_index == len(reach.phases) - 1 and cmd.time_to_go == 0.0
    assert 2.0 < robot.time < 15.0
    # Done means holding the last waypoint at rest.
    q_end, qdot_end = cmd.sample(robot.time + 1.0)
    np.testing.assert_allclose(q_end, robot.q, atol=1e-6)
    np.testing.assert_allclose(qdot_end, 0.0, atol=1e-9)


def test_the_plan_shrinks_as_the_robot_follows_it(reach, tracker):
    """On a perfect-tracking robot the expected time to go falls by about one cycle per cycle."""
    robot = tracker(reach)
    first = robot.step(0.1).time_to_go
    second = robot.step(0.1).time_to_go
    assert first > 1.0
    assert abs((first - second) - 0.1) < 0.05, (first, second)


def test_a_target_out_of_reach_is_given_up_and_named(reach, tracker):
    """The last target moved 2 m away: the near phases run, then the controller holds and
    says why (``cmd.gave_up``); the phase rules are keyword settings."""
    robot = tracker(reach, infeasible_patience=0.5, max_attempts=1)
    pos, quat = robot.objects["t4"]
    robot.objects["t4"] = (pos + np.array([2.0, 0.0, 0.0]), quat)
    reached, cmd = set(), None
    while robot.time < 20.0:
        cmd = robot.step(0.05)
        reached.add(cmd.phase)
        if cmd.gave_up is not None:
            break
    assert cmd is not None and cmd.gave_up is not None, f"never gave up; phase {cmd.phase}"
    assert "feasible" in cmd.gave_up
    assert cmd.phase == "reach#4.reach" and cmd.holding
    assert reached == set(reach.phases)
