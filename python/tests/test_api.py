"""The Python API: programs, diagnostics, the controller's settings and its command."""

import json
import sys
import threading

import numpy as np
import pytest

import secmpc
from conftest import ROOT, example


def test_program_describes_the_robot_objects_and_phases(reach):
    assert reach.joints == [f"panda.joint{i}" for i in range(1, 8)]
    assert isinstance(reach.home, np.ndarray) and reach.home.dtype == np.float64
    np.testing.assert_allclose(reach.home, [0, -0.785, 0, -2.356, 0, 1.571, 0.785])
    assert reach.objects == ["t1", "t2", "t3", "t4"]
    assert reach.phases == ["reach.reach", "reach#2.reach", "reach#3.reach", "reach#4.reach"]
    pos, quat = reach.initial_poses["t2"]
    np.testing.assert_allclose(pos, [0.4, -0.3, 0.3])
    np.testing.assert_allclose(quat, [1, 0, 0, 0])
    assert sorted(reach.initial_poses) == sorted(reach.objects)


def test_program_json_round_trip_drives_the_same_controller(reach):
    text = reach.to_json()
    again = secmpc.Program.from_json(text)
    assert again.to_json() == text
    home, rest = reach.home, np.zeros(7)
    a = secmpc.Controller(reach).cycle(0.0, home, rest, reach.initial_poses)
    b = secmpc.Controller(again).cycle(0.0, home, rest, reach.initial_poses)
    np.testing.assert_array_equal(a.path[1], b.path[1])


def test_program_from_bad_json_is_a_value_error(reach):
    with pytest.raises(ValueError, match="malformed JSON"):
        secmpc.Program.from_json("{")
    broken = json.loads(reach.to_json())
    broken["objects"][0]["frame"] = 10_000
    with pytest.raises(ValueError):
        secmpc.Program.from_json(json.dumps(broken))


def test_compile_reads_a_compiled_json_program(reach, tmp_path):
    path = tmp_path / "reach.json"
    path.write_text(reach.to_json())
    assert secmpc.compile(path).to_json() == reach.to_json()
    path.write_text("[]")
    with pytest.raises(secmpc.CompileError) as e:
        secmpc.compile(path)
    assert e.value.diagnostics == []


def test_check_is_clean_for_an_example():
    assert secmpc.check(example("reach.seq")) == []


def test_diagnostics_match_the_cli_json(cli):
    bad = "tests/diagnostics/dimension-mismatch.seq"
    diags = secmpc.check(str(ROOT / bad))
    expected = [json.loads(line) for line in cli("check", "--format", "json", bad).stdout.splitlines()]
    assert len(diags) == len(expected) >= 1
    for d, e in zip(diags, expected):
        assert (d.severity, d.code, d.message) == (e["severity"], e["code"], e["message"])
        assert (d.line, d.column, d.end_line, d.end_column) == (e["line"], e["column"], e["end_line"], e["end_column"])
        assert d.file.endswith(bad) and d.help == e["help"]
    assert diags[0].line == 5 and diags[0].column == 14, "1-based, at `pos(bot.body)`"
    assert str(diags[0]).endswith("5:14: error[dimension-mismatch]: " + diags[0].message)


def test_compile_error_carries_the_diagnostics():
    path = str(ROOT / "tests/diagnostics/dimension-mismatch.seq")
    with pytest.raises(secmpc.CompileError) as e:
        secmpc.compile(path)
    assert [d.code for d in e.value.diagnostics] == ["dimension-mismatch"]
    assert "dimension-mismatch.seq:5:14" in str(e.value)


def test_a_missing_file_is_a_diagnostic_and_a_compile_error(tmp_path):
    missing = str(tmp_path / "nope.seq")
    assert [d.severity for d in secmpc.check(missing)] == ["error"]
    with pytest.raises(secmpc.CompileError):
        secmpc.compile(missing)


def test_controller_settings_are_keywords(reach):
    secmpc.Controller(reach, cycle_budget=0.05, stall_time=0.15, passage_samples=0, waypoint_max_iterations=10)
    with pytest.raises(TypeError, match="unexpected keyword argument `stal_cycles`"):
        secmpc.Controller(reach, stal_cycles=5)
    with pytest.raises(ValueError, match="feasibility_tol"):
        secmpc.Controller(reach, feasibility_tol=0.0)
    secmpc.Controller(reach, warm_iterations=1)
    with pytest.raises(ValueError, match="warm_iterations"):
        secmpc.Controller(reach, warm_iterations=0)
    secmpc.Controller(reach, short_path_warm_iterations=2)
    with pytest.raises(ValueError, match="short_path_warm_iterations"):
        secmpc.Controller(reach, short_path_warm_iterations=0)
    secmpc.Controller(reach, still_distance=0.01, still_angle=0.0)
    with pytest.raises(ValueError, match="still_distance"):
        secmpc.Controller(reach, still_distance=-0.001)
    secmpc.Controller(reach, reopen_after=1.0)
    with pytest.raises(ValueError, match="reopen_after"):
        secmpc.Controller(reach, reopen_after=-1.0)
    for budget in (-1.0, 0.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="cycle_budget"):
            secmpc.Controller(reach, cycle_budget=budget)


def test_first_command(reach):
    ctrl = secmpc.Controller(reach)
    cmd = ctrl.cycle(0.0, reach.home, np.zeros(7), reach.initial_poses)
    assert ctrl.program.phases == reach.phases
    assert (cmd.done, cmd.phase, cmd.phase_index, cmd.time) == (False, "reach.reach", 0, 0.0)
    assert cmd.time_to_go > 0 and cmd.events == [] and cmd.warnings == [] and not cmd.holding
    stats = cmd.stats
    assert set(stats) == {"waypoints", "timing", "short_path", "cycle_us"}
    for problem in ("waypoints", "timing", "short_path"):
        s = stats[problem]
        assert s["status"] == "converged" and s["iterations"] >= 0 and s["us"] > 0
        assert s["us"] <= stats["cycle_us"]
    times, path = cmd.path
    assert times.shape == (len(times),) and path.shape == (len(times), 7) and len(times) > 2
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    np.testing.assert_allclose(path[0], reach.home, atol=1e-9)


def test_sample_into_arrays_equals_sample(reach):
    cmd = secmpc.Controller(reach).cycle(0.0, reach.home, np.zeros(7), reach.initial_poses)
    times, path = cmd.path
    q, qdot = cmd.sample(times[1])
    np.testing.assert_allclose(q, path[1], atol=1e-12)
    out_q, out_qdot = np.full(7, np.nan), np.full(7, np.nan)
    assert cmd.sample(0.123, out_q, out_qdot) is None
    q, qdot = cmd.sample(0.123)
    np.testing.assert_array_equal(out_q, q)
    np.testing.assert_array_equal(out_qdot, qdot)
    assert np.any(qdot != 0)
    q, qdot = cmd.sample(times[-1] + 10)
    np.testing.assert_array_equal(q, path[-1])
    np.testing.assert_array_equal(qdot, np.zeros(7))


@pytest.mark.parametrize(
    "out_q, out_qdot, error",
    [
        (np.zeros(6), np.zeros(7), ValueError),
        (np.zeros((7, 1)), np.zeros(7), TypeError),
        (np.zeros(14)[::2], np.zeros(7), ValueError),
        (np.zeros(7, dtype=np.float32), np.zeros(7), TypeError),
        ("same", "same", ValueError),
        ("overlap", "overlap", ValueError),
        (np.zeros(7), None, TypeError),
    ],
)
def test_bad_output_arrays_are_rejected(reach, out_q, out_qdot, error):
    cmd = secmpc.Controller(reach).cycle(0.0, reach.home, np.zeros(7), reach.initial_poses)
    if isinstance(out_q, str) and out_q == "same":
        out_q = out_qdot = np.zeros(7)
    elif isinstance(out_q, str):
        buffer = np.zeros(10)
        out_q, out_qdot = buffer[:7], buffer[3:]
    with pytest.raises(error):
        cmd.sample(0.1, out_q, out_qdot)


def test_sample_rejects_read_only_arrays(reach):
    cmd = secmpc.Controller(reach).cycle(0.0, reach.home, np.zeros(7), reach.initial_poses)
    frozen = np.zeros(7)
    frozen.setflags(write=False)
    with pytest.raises(ValueError, match="writeable"):
        cmd.sample(0.1, frozen, np.zeros(7))


def test_a_superseded_command_keeps_its_values_but_not_its_path(reach):
    ctrl = secmpc.Controller(reach)
    first = ctrl.cycle(0.0, reach.home, np.zeros(7), reach.initial_poses)
    time_to_go = first.time_to_go
    ctrl.cycle(0.03, reach.home, np.zeros(7), reach.initial_poses)
    assert first.time_to_go == time_to_go and first.phase == "reach.reach" and first.stats["cycle_us"] > 0
    with pytest.raises(RuntimeError, match="replaced"):
        first.sample(0.01)
    with pytest.raises(RuntimeError, match="replaced"):
        first.path


def test_inputs_may_be_lists_and_objects_may_be_left_out(reach):
    ctrl = secmpc.Controller(reach)
    poses = {n: (list(p), list(r)) for n, (p, r) in reach.initial_poses.items()}
    ctrl.cycle(0.0, list(reach.home), [0.0] * 7, poses)
    cmd = ctrl.cycle(0.03, tuple(reach.home), np.zeros(7), {"t1": None})
    assert any("`t2` not seen" in w for w in cmd.warnings), cmd.warnings
    cmd = ctrl.cycle(0.06, reach.home, np.zeros(7))
    assert len(cmd.warnings) == 4


def point2d_done_at(observe: bool):
    """point2d at 0.1 s cycles, with the passage check off: (the first plan's time to go, the
    time done is reported, re-targets). With `observe`, the host shows the controller every
    1 ms state in between."""
    program = secmpc.compile(example("point2d.seq"))
    ctrl = secmpc.Controller(program, passage_samples=0)
    q, qdot, t, planned, retargets = program.home.copy(), np.zeros(2), 0.0, None, 0
    while t < 20:
        cmd = ctrl.cycle(t, q, qdot)
        planned = cmd.time_to_go if planned is None else planned
        retargets += sum("re-targeting" in w for w in cmd.warnings)
        if cmd.done:
            return planned, t, retargets
        for k in range(1, 101):
            cmd.sample(t + 0.001 * k, q, qdot)
            if observe:
                ctrl.observe(t + 0.001 * k, q, qdot)
        t = round(t + 0.1, 9)
    raise AssertionError("not done after 20 s")


def test_states_observed_between_cycles_progress_the_next_cycle():
    """point2d passes its first waypoint at about 0.9 m/s, between two 0.1 s cycles. Seen at
    the cycles only (no passage check), it is missed and re-targeted; shown every 1 ms state,
    `observe` meets it and the task ends when the first plan said."""
    planned, done, retargets = point2d_done_at(observe=True)
    assert retargets == 0 and abs(done - planned) <= 0.1 + 1e-9, (planned, done, retargets)
    planned, done, retargets = point2d_done_at(observe=False)
    assert retargets >= 1 and done > planned + 0.1, (planned, done, retargets)


def test_a_jumped_target_makes_the_plan_stale_until_the_next_cycle(reach):
    """`plan_stale` tells a host that observes between cycles when to cycle early: the
    current target has jumped beyond the tolerance; 1 mm of noise on it, or a later target
    moved, does not count, and a cycle resets it."""
    ctrl = secmpc.Controller(reach)
    q, qdot = reach.home.copy(), np.zeros(7)
    poses = {n: (p.copy(), r.copy()) for n, (p, r) in reach.initial_poses.items()}
    ctrl.cycle(0.0, q, qdot, poses)
    assert not ctrl.plan_stale
    poses["t1"][0][0] += 0.001
    poses["t4"][0][2] += 0.1
    ctrl.observe(0.01, q, qdot, poses)
    assert not ctrl.plan_stale
    poses["t1"][0][1] -= 0.1
    ctrl.observe(0.02, q, qdot, poses)
    assert ctrl.plan_stale
    ctrl.cycle(0.03, q, qdot, poses)
    assert not ctrl.plan_stale
    ctrl.observe(0.04, q, qdot, poses)
    assert not ctrl.plan_stale


def test_reaching_the_grasp_emits_close(pick_place, tracker):
    """Events name their frames. (Without forward kinematics this host cannot carry the box,
    so it stops at the grasp; the MuJoCo example runs the whole task.)"""
    robot = tracker(pick_place)
    events = []
    while robot.time < 30 and not events:
        cmd = robot.step(0.05)
        events = [(cmd.phase, name, frames) for name, frames in cmd.events]
    # Reaching the grasp waypoint closes the gripper; the command is already in the next phase.
    assert events == [("place.lift", "close", ["panda.tcp"])]


def test_cycles_run_in_parallel_threads(reach, tracker):
    """Two controllers in two threads give what each gives alone (the GIL is released in
    `cycle`, so the threads really overlap)."""

    def run(out):
        robot = tracker(reach)
        out.extend(robot.step(0.1).time_to_go for _ in range(30))

    alone = []
    run(alone)
    results = [[], []]
    threads = [threading.Thread(target=run, args=(r,)) for r in results]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results[0] == alone and results[1] == alone


def main_thread_progress(work):
    """Iterations the main thread makes while another thread runs `work()`. With a 50 ms
    switch interval and work of a few ms, work that holds the GIL leaves the main thread no
    bytecode between `started` and `done`: 0."""
    state = {"started": False, "done": False}

    def worker():
        state["started"] = True
        work()
        state["done"] = True

    interval = sys.getswitchinterval()
    sys.setswitchinterval(0.05)
    try:
        thread, count = threading.Thread(target=worker), 0
        thread.start()
        while not state["done"]:
            if state["started"]:
                count += 1
        thread.join()
    finally:
        sys.setswitchinterval(interval)
    return count


def test_cycle_releases_the_gil(pick_place):
    # Ten cold first cycles (about 1 ms each here, a warm one is 20 µs): ten chances for the
    # main thread to be scheduled while the worker is inside one.
    ctrls = [secmpc.Controller(pick_place) for _ in range(10)]
    home, rest, poses = pick_place.home, np.zeros(7), pick_place.initial_poses
    assert main_thread_progress(lambda: [c.cycle(0.0, home, rest, poses) for c in ctrls]) > 0


def test_gil_probe_sees_a_call_that_holds_the_gil(pick_place):
    """Negative control: `Program.from_json` keeps the GIL, and the probe sees no progress."""
    text = pick_place.to_json()
    assert main_thread_progress(lambda: [secmpc.Program.from_json(text) for _ in range(5)]) == 0
