"""secmpc: Sequence-of-Constraints MPC from Python.

Compile a ``.seq`` skeleton, build a controller, and call it once per control period::

    import secmpc
    prog = secmpc.compile("examples/reach.seq")
    ctrl = secmpc.Controller(prog)
    q, qdot = prog.home, 0 * prog.home
    objects = dict(prog.initial_poses)
    cmd = ctrl.cycle(0.0, q, qdot, objects)
    q, qdot = cmd.sample(0.03)

Units are SI: seconds, metres, radians; quaternions are (w, x, y, z).
"""

from ._secmpc import (
    Command,
    CompileError,
    Controller,
    Diagnostic,
    Program,
    __version__,
    check,
    compile,
    run,
    timing,
)

__all__ = [
    "Command",
    "CompileError",
    "Controller",
    "Diagnostic",
    "Program",
    "__version__",
    "check",
    "compile",
    "run",
    "timing",
]
