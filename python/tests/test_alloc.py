"""The cycle allocates nothing on the heap: a loop of `cycle` and `sample(t, out_q, out_qdot)`
run under an LD_PRELOAD shim that counts glibc allocations (Rust's and numpy's go through
it; Python's small objects, the Command included, come from its own pools)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import example

HERE = Path(__file__).resolve().parent

CHILD = r"""
import ctypes, json, sys
import numpy as np
import secmpc

allocs = ctypes.c_ulong.in_dll(ctypes.CDLL(None), "secmpc_allocs")
program = secmpc.compile(sys.argv[1])
ctrl = secmpc.Controller(program)
q, qdot, objects = program.home.copy(), np.zeros(7), program.initial_poses
t, phases, counts = 0.0, set(), {}

def loop(cycles, control=False):
    global t
    before = allocs.value
    for _ in range(cycles):
        cmd = ctrl.cycle(t, q, qdot, objects)
        phases.add(cmd.phase)
        if control:
            program.joints  # a Rust Vec of 7 Strings, made per call
        t += 0.03
        cmd.sample(t, q, qdot)
    return allocs.value - before

loop(10)                                  # the first cycles may allocate (warm-up)
counts["cycles"] = loop(240)              # through all four phases to done
counts["control"] = loop(50, True)        # negative control: Rust allocations are counted
counts["phases"] = len(phases)
print(json.dumps(counts))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="an LD_PRELOAD shim over glibc")
def test_cycle_and_sample_into_arrays_do_not_allocate(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for the allocation-counting shim")
    shim = tmp_path / "count_malloc.so"
    subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(shim), str(HERE / "alloc" / "count_malloc.c")], check=True)
    env = dict(os.environ, LD_PRELOAD=str(shim))
    out = subprocess.run(
        [sys.executable, "-c", CHILD, example("reach.seq")], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    counts = json.loads(out.stdout)
    assert counts["phases"] == 4, "the loop went through every phase"
    assert counts["control"] >= 50 * 8, f"the counter sees Rust's allocations: {counts}"
    # Python's own allocator may grow a pool once in a while; the bindings and runtime none.
    assert counts["cycles"] <= 2, f"{counts['cycles']} heap allocations in 240 cycles"
