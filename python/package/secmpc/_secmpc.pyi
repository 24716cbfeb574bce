"""Type stubs of the native module ``secmpc._secmpc`` (re-exported by ``secmpc``).

Units are SI: seconds, metres, radians; quaternions are (w, x, y, z).
"""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = ["Command", "CompileError", "Controller", "Diagnostic", "Program", "__version__", "check", "compile", "run", "timing"]
__version__: str

_FloatArray = npt.NDArray[np.float64]
_ArrayLike = Union[_FloatArray, Sequence[float]]
_Pose = Tuple[_ArrayLike, _ArrayLike]
_PathLike = Union[str, "os.PathLike[str]"]

@final
class Diagnostic:
    """One finding of the front end, as ``secmpc check --format json`` reports it.

    ``line``/``column`` are 1-based (columns count characters) and mark the start of the
    primary span, ``end_line``/``end_column`` its end."""

    severity: str
    """``"error"`` or ``"warning"``."""
    code: str
    """A stable kebab-case code, e.g. ``"unknown-name"``."""
    message: str
    file: str
    """The file as named in diagnostics (the path given, or ``std/<module>.seq``)."""
    line: int
    column: int
    end_line: int
    end_column: int
    help: Optional[str]
    """How to fix it, if known."""

class CompileError(Exception):
    """A ``.seq`` file that does not compile; ``str(e)`` is the rendered report."""

    diagnostics: List[Diagnostic]
    """The diagnostics (empty for an unreadable or invalid ``.json`` program)."""

def check(path: _PathLike) -> List[Diagnostic]:
    """The diagnostics of a ``.seq`` file (empty when clean); an unreadable file is one too."""

def compile(path: _PathLike) -> Program:
    """Compiles a ``.seq`` file (with the embedded standard library) or loads a ``.json``
    program. Raises ``CompileError`` on errors; warnings alone do not raise."""

@final
class Program:
    """A compiled program: the robot's joints, the objects, the phases of the skeleton."""

    @property
    def joints(self) -> List[str]:
        """The configuration's joint names, in the order of ``q``, ``qdot`` and ``home``."""
    @property
    def home(self) -> _FloatArray:
        """The home configuration [rad or m per joint], shape (joints,)."""
    @property
    def objects(self) -> List[str]:
        """The object names, in program order."""
    @property
    def initial_poses(self) -> Dict[str, Tuple[_FloatArray, _FloatArray]]:
        """``{name: (position [m] shape (3,), quaternion (w, x, y, z) shape (4,))}`` in the
        world frame."""
    @property
    def phases(self) -> List[str]:
        """The phase names (``label.phase``), in order."""
    def to_json(self) -> str:
        """The program as pretty JSON (what ``secmpc compile`` writes)."""
    @staticmethod
    def from_json(text: str) -> Program:
        """Reads a program written by ``to_json``; raises ``ValueError`` if it is malformed
        or inconsistent."""

@final
class Controller:
    """The SECMPC controller of one program; call ``cycle`` once per control period
    (and ``observe`` with the states measured in between, if the host measures faster).

    ``cycle_budget``: optional wall-time budget of one cycle [s]. Other settings by name:
    ``feasibility_tol``, ``stall_time``, ``stall_factor``, ``passage_samples``,
    ``max_warnings``, ``first_cycle_iterations``, ``warm_iterations``, ``waypoint_max_iterations``,
    ``short_path_max_iterations``, ``short_path_warm_iterations``, the noise band of a still object's held pose
    ``still_distance`` [m] and ``still_angle`` [rad], and the phase rules ``stuck_factor``, ``stuck_min``,
    ``infeasible_patience``, ``hold_after``, ``max_attempts``, ``reopen_after``. ``ValueError`` for an invalid setting or program,
    ``TypeError`` for an unknown keyword."""

    def __new__(cls, program: Program, cycle_budget: Optional[float] = None, **settings: float) -> Controller: ...
    @property
    def program(self) -> Program:
        """The program this controller runs."""
    @property
    def plan_stale(self) -> bool:
        """Whether a state observed since the last cycle (``observe``) has shown the plan
        missing the current waypoint: its objects have moved so that the configuration the
        plan goes to violates the waypoint by more than its tolerance beyond what it did at the
        last cycle (a target that jumped). A host may cycle at once then instead of at its next
        tick; the next cycle resets it."""
    def cycle(
        self,
        time: float,
        q: _ArrayLike,
        qdot: _ArrayLike,
        objects: Optional[Mapping[str, Optional[_Pose]]] = None,
    ) -> Command:
        """One control cycle at ``time`` [s] (non-decreasing) with joint positions ``q``
        [rad or m] and velocities ``qdot`` [rad/s or m/s] in ``program.joints`` order, and
        ``objects``: name -> (position [m], quaternion (w, x, y, z)) in the world frame, or
        None / left out when not seen (every object must be seen in the first cycle).

        Raises ``ValueError`` with the runtime's message for a wrong length, a non-finite
        value, an unknown object or a time that goes backwards; the controller is then
        unchanged. Releases the GIL while the controller runs."""
    def observe(
        self,
        time: float,
        q: _ArrayLike,
        qdot: _ArrayLike,
        objects: Optional[Mapping[str, Optional[_Pose]]] = None,
    ) -> bool:
        """Shows the controller a state measured between two cycles (call it at the host's
        own rate, e.g. every plant step): if the current phase's waypoint holds on it where the
        phase logic allows a check, the next cycle progresses even if the waypoint has moved on
        by then. Arguments as for ``cycle``; ``time`` must not be older than the last cycle.
        Returns whether the waypoint has been met since the last cycle. Raises ``ValueError``
        as ``cycle`` does; the controller is then unchanged."""

@final
class Command:
    """What one cycle commands. Everything but ``path`` and ``sample`` is a value; those two
    read the controller's latest short path and raise ``RuntimeError`` after its next
    cycle."""

    @property
    def done(self) -> bool:
        """All phases are done: the final waypoint is held."""
    @property
    def phase(self) -> str:
        """The current phase's name."""
    @property
    def phase_index(self) -> int:
        """The current phase's index in ``program.phases`` (``program.phases[cmd.phase_index]
        == cmd.phase``; in a repeating skeleton it starts over every lap)."""
    @property
    def time(self) -> float:
        """The observation's time [s]."""
    @property
    def time_to_go(self) -> float:
        """Expected time until the last planned waypoint is reached [s]."""
    @property
    def holding(self) -> bool:
        """No usable plan: finishing the last short path, then holding."""
    @property
    def gave_up(self) -> Optional[str]:
        """Why the controller gave up on the current phase and holds (stuck, and backtracking
        did not help, e.g. a target out of reach), or ``None``."""
    @property
    def events(self) -> List[Tuple[str, List[str]]]:
        """Events of the phases completed this cycle: ``[(name, [frame names])]``, e.g.
        ``[("close", ["panda.tcp"])]``."""
    @property
    def warnings(self) -> List[str]:
        """This cycle's warnings, each naming phase, constraint and source location."""
    @property
    def stats(self) -> Dict[str, Any]:
        """``{"waypoints" | "timing" | "short_path": {"status", "iterations",
        "outer_iterations", "evaluations", "max_violation", "us"} or None, "cycle_us"}``;
        times in µs."""
    @property
    def path(self) -> Tuple[_FloatArray, _FloatArray]:
        """The short path: ``(times [s] shape (steps,), positions shape (steps, joints))``,
        absolute times."""
    def sample(
        self, t: float, out_q: Optional[_FloatArray] = None, out_qdot: Optional[_FloatArray] = None
    ) -> Optional[Tuple[_FloatArray, _FloatArray]]:
        """The short path at absolute time ``t`` [s]: new ``(q, qdot)``, or written into two
        distinct writeable contiguous float64 arrays ``out_q``, ``out_qdot`` (returns None,
        allocates nothing)."""

def run(
    path: _PathLike,
    scenario: Optional[str] = None,
    seed: int = 0,
    duration: Optional[float] = None,
    trials: int = 1,
    *,
    cycle: float = 0.03,
    laps: int = 2,
    **plant: float,
) -> Any:
    """Runs a program against the built-in plant, as ``secmpc run FILE --json``: the same
    summary as a dict (``success``, ``time_s`` [s], ``phases``, ``events``, ``cycle_us``, ...).
    ``duration`` and ``cycle`` in s; other keywords are plant settings by name
    (``delay=0.02``). With ``trials=N > 1``: a list of N summaries, seeds ``seed..seed+N-1``."""

def timing(
    x0: Sequence[float],
    v0: Sequence[float],
    waypoints: Sequence[Sequence[float]],
    alpha: float,
    vmax: Optional[Union[float, Sequence[float]]] = None,
    amax: Optional[Union[float, Sequence[float]]] = None,
    tau_max: Optional[float] = None,
    stops: Optional[Sequence[int]] = None,
    first_velocity: Optional[Sequence[float]] = None,
    first_at: Optional[float] = None,
) -> Dict[str, Any]:
    """Solves one timing problem from a cold start, as ``secmpc timing --json``: ``tau`` [s],
    ``v``, ``total`` [s], ``iterations``, ``status``, ``capped`` (the first segment timed on
    ``tau_max`` [s], default 100, whose optimum is longer; or ``None``), ``solve_us`` [µs].
    ``stops``: the 0-based indices of waypoints passed at rest. ``first_velocity`` with
    ``first_at``: the first waypoint moves at that velocity per second of a later arrival and
    is at ``waypoints[0]`` for the arrival ``first_at`` [s]; ``intercept`` is where it is met
    (``None`` when fixed). ``ValueError`` with the CLI's message for bad input."""
