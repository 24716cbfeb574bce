"""Cost of a Python-driven control cycle against the Rust cycle.

The protocol of `cargo bench --bench controller`: examples/reach.seq, perfect tracking, the
task run to completion again and again (a fresh controller each time; building it is not
timed) until N cycles are measured, the cold first cycle of each run included. Every cycle
is timed twice: around `ctrl.cycle(...)` in Python (`perf_counter_ns`), and inside the runtime
(`cmd.stats["cycle_us"]`, the controller's own wall time). Their difference is what the
bindings add: reading the arrays and the objects' dict, releasing and re-taking the GIL,
making the Command. `cmd.sample(t, q, qdot)` into the robot's arrays is timed too.

    python python/bench/cycle.py [--cycles 500]

Prints a Markdown table (µs).
"""

import argparse
import time
from pathlib import Path

import numpy as np

import secmpc

ROOT = Path(__file__).resolve().parents[2]


def percentile(sorted_values, p):
    return sorted_values[round((len(sorted_values) - 1) * p)]


def measure(program, cycle, count):
    objects = program.initial_poses
    python_us, rust_us, overhead_us, sample_us, runs = [], [], [], [], 0
    cmd = None
    while len(python_us) < count:
        # A command keeps its controller alive: drop the last run's now, or its controller
        # would be freed inside the first timed cycle of this run.
        del cmd
        ctrl = secmpc.Controller(program)
        q, qdot = program.home.copy(), np.zeros(len(program.joints))
        runs += 1
        for k in range(1000):
            t = k * cycle
            start = time.perf_counter_ns()
            cmd = ctrl.cycle(t, q, qdot, objects)
            elapsed = (time.perf_counter_ns() - start) / 1e3
            inner = cmd.stats["cycle_us"]
            python_us.append(elapsed)
            rust_us.append(inner)
            overhead_us.append(elapsed - inner)
            start = time.perf_counter_ns()
            cmd.sample(t + cycle, q, qdot)
            sample_us.append((time.perf_counter_ns() - start) / 1e3)
            if cmd.done or len(python_us) >= count:
                break
    return [sorted(x) for x in (python_us, rust_us, overhead_us, sample_us)], runs


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=500)
    args = parser.parse_args()
    program = secmpc.compile(ROOT / "examples" / "reach.seq")
    measure(program, 0.1, 50)  # warm up caches and the allocator
    print("| task | cycles | runs | Python `ctrl.cycle` median / p99 | runtime's own cycle median / p99 | "
          "binding overhead median / p99 | `cmd.sample(t, q, qdot)` median |")
    print("|---|---|---|---|---|---|---|")
    for cycle in (0.1, 0.03):
        (py, rust, overhead, sample), runs = measure(program, cycle, args.cycles)
        row = lambda xs: f"{percentile(xs, 0.5):.1f} / {percentile(xs, 0.99):.1f} µs"
        print(f"| examples/reach.seq @ {cycle} s | {len(py)} | {runs} | {row(py)} | {row(rust)} | {row(overhead)} | "
              f"{percentile(sample, 0.5):.2f} µs |")


if __name__ == "__main__":
    main()
