"""`secmpc.run()` and `secmpc.timing()` return what `secmpc run --json` and `secmpc timing
--json` print (wall-clock fields aside)."""

import json

import pytest

import secmpc
from conftest import example

# Wall-clock measurements: present in both, equal in neither.
CLOCKS = {"run": ["cycle_us"], "timing": ["solve_us"]}


def without(summary, keys):
    return {k: v for k, v in summary.items() if k not in keys}


def cli_json(cli, *args):
    out = cli(*args)
    assert out.returncode in (0, 3), out.stderr
    return json.loads(out.stdout)


@pytest.mark.parametrize(
    "file, kwargs, flags",
    [
        ("reach.seq", {}, []),
        ("pick_place.seq", {}, []),
        (
            "pick_place.seq",
            dict(scenario="stolen", seed=3, delay=0.02, sensing_noise=0.002),
            ["--scenario", "stolen", "--seed", "3", "--plant", "delay=0.02", "--plant", "sensing_noise=0.002"],
        ),
        ("reach.seq", dict(scenario="target_moved", duration=2.0, cycle=0.05), ["--scenario", "target_moved", "--duration", "2", "--cycle", "0.05"]),
        ("gates.seq", dict(laps=1), ["--laps", "1"]),
    ],
)
def test_run_equals_the_cli_json(cli, file, kwargs, flags):
    path = example(file)
    ours = secmpc.run(path, **kwargs)
    theirs = cli_json(cli, "run", path, "--json", "--quiet", *flags)
    assert set(ours) == set(theirs)
    assert without(ours, CLOCKS["run"]) == without(theirs, CLOCKS["run"])
    assert set(ours["cycle_us"]) == {"median", "p99", "max"} and ours["cycle_us"]["median"] > 0


def test_run_trials_are_consecutive_seeds(cli):
    path = example("pick_place.seq")
    trials = secmpc.run(path, seed=5, trials=2, sensing_noise=0.003)
    assert isinstance(trials, list) and len(trials) == 2
    for seed, ours in zip((5, 6), trials):
        theirs = cli_json(cli, "run", path, "--json", "--quiet", "--seed", str(seed), "--plant", "sensing_noise=0.003")
        assert without(ours, CLOCKS["run"]) == without(theirs, CLOCKS["run"])


@pytest.mark.parametrize(
    "problem",
    [
        dict(x0=[0.0], v0=[0.0], waypoints=[[1.0]], alpha=1.0),
        dict(x0=[0.0, 1.0], v0=[0.5, 0.0], waypoints=[[1.0, 1.0], [2.0, 0.0], [0.0, 0.5]], alpha=0.3),
        dict(x0=[0.0, 0.0], v0=[0.0, 0.0], waypoints=[[1.0, -1.0], [0.5, 2.0]], alpha=2.0, vmax=0.8, amax=[1.0, 3.0]),
        dict(x0=[0.0], v0=[0.2], waypoints=[[1.0], [2.0], [1.5]], alpha=1.0, stops=[1]),
        dict(x0=[0.0, 0.0], v0=[0.0, 0.0], waypoints=[[1.3, 0.2], [0.0, 1.0]], alpha=1.0, first_velocity=[0.3, -0.1], first_at=1.0),
    ],
)
def test_timing_equals_the_cli_json(cli, tmp_path, problem):
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(problem))
    ours = secmpc.timing(**problem)
    theirs = cli_json(cli, "timing", str(path), "--json")
    assert set(ours) == set(theirs)
    assert without(ours, CLOCKS["timing"]) == without(theirs, CLOCKS["timing"])
    assert ours["status"] == "converged" and ours["solve_us"] > 0


def test_timing_rejects_what_the_cli_rejects(cli, tmp_path):
    problem = dict(x0=[0.0, 0.0], v0=[0.0], waypoints=[[1.0, 1.0]], alpha=1.0)
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(problem))
    out = cli("timing", str(path), "--json")
    assert out.returncode == 1
    with pytest.raises(ValueError) as e:
        secmpc.timing(**problem)
    assert out.stderr.strip().endswith(str(e.value))
