"""Shared fixtures: the repository's examples and the `secmpc` command-line tool."""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import secmpc

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def example(name: str) -> str:
    """The path of `examples/<name>` as a string."""
    return str(EXAMPLES / name)


@pytest.fixture(scope="session")
def cli():
    """Runs `secmpc ARGS...` and returns the completed process (stdout as text).

    The binary is `$SECMPC_BIN`, else `target/release/secmpc`, else `cargo run --release`."""
    binary = os.environ.get("SECMPC_BIN") or str(ROOT / "target" / "release" / "secmpc")
    if os.path.exists(binary):
        command = [binary]
    elif shutil.which("cargo"):
        command = ["cargo", "run", "--release", "--quiet", "--"]
    else:
        pytest.skip("no secmpc binary and no cargo to build one")

    def call(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(command + list(args), cwd=ROOT, capture_output=True, text=True, timeout=600)

    return call


@pytest.fixture(scope="session")
def reach() -> secmpc.Program:
    return secmpc.compile(example("reach.seq"))


@pytest.fixture(scope="session")
def pick_place() -> secmpc.Program:
    return secmpc.compile(example("pick_place.seq"))


class Tracker:
    """A perfectly tracking robot: after every cycle it moves exactly along the command's short
    path, and every object stays at its initial pose."""

    def __init__(self, program: secmpc.Program, **settings):
        self.ctrl = secmpc.Controller(program, **settings)
        self.q = program.home.copy()
        self.qdot = np.zeros(len(program.joints))
        self.objects = dict(program.initial_poses)
        self.time = 0.0

    def step(self, dt: float) -> secmpc.Command:
        """One cycle at the current time, then follows its command for `dt` [s]."""
        cmd = self.ctrl.cycle(self.time, self.q, self.qdot, self.objects)
        self.time += dt
        cmd.sample(self.time, self.q, self.qdot)
        return cmd


@pytest.fixture
def tracker():
    return Tracker
