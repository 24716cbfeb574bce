//! Longer explanations of the diagnostic codes, with an example of each: `secmpc explain CODE`.
//!
//! Every code that `Diagnostic::error` or `Diagnostic::warning` is called with in the front
//! end has an entry (a test in `tests/diagnostics.rs` checks both ways).

/// One code's explanation: what it means, and a program that triggers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Explanation {
    pub code: &'static str,
    /// What the diagnostic means and how to fix it.
    pub text: &'static str,
    /// A short `.seq` program that triggers it.
    pub example: &'static str,
}

impl Explanation {
    /// The text `secmpc explain` prints.
    pub fn render(&self) -> String {
        let example: String = self.example.lines().map(|l| format!("    {l}\n")).collect();
        format!("{}\n\n{}\n\nExample:\n\n{example}", self.code, self.text.trim())
    }
}

/// The explanation of a code, if it is one.
pub fn explain(code: &str) -> Option<&'static Explanation> {
    EXPLANATIONS.iter().find(|e| e.code == code)
}

macro_rules! explanations {
    ($($code:literal => $text:literal, $example:literal;)*) => {
        /// Every code's explanation, in alphabetical order.
        pub const EXPLANATIONS: &[Explanation] = &[$(Explanation { code: $code, text: $text, example: $example }),*];
    };
}

explanations! {
    "attach-to-self" => "An object cannot be attached to itself, or to a frame that is fixed on it: the grasp \
would define the object's pose by its own pose. Attach it to the robot's tool frame instead.",
        "object red shape box(0.1, 0.1, 0.1) at (1, 0, 0.05)\nphase a { mode red attached to red ... }";
    "bad-event-parameter" => "A host event (`event NAME(...)`) names the frames it concerns, so every parameter must \
be written `name: frame`, without a default.",
        "event beep(volume = 3)   // write `event beep(source: frame)`";
    "bad-mesh" => "A collision mesh of a URDF cannot be used: its file is missing (a relative path is read from \
the URDF's folder; `package://NAME/...` from the package path — `--package-path DIR`, `SECMPC_PACKAGE_PATH`, \
`ROS_PACKAGE_PATH` — or a folder NAME above the URDF), unreadable, larger than 64 MiB or 1 048 576 vertices, not \
an STL, OBJ or DAE file, or flat (its convex hull has no volume). The message names the link, the line of its \
`<collision>` and the file.",
        "robot r = urdf(\"arm.urdf\")   // <mesh filename=\"package://arm/meshes/link1.stl\"/>, not on the path";
    "bad-urdf" => "The robot's URDF file was read but could not be understood: it is not well-formed XML, or a joint \
or link is missing something the compiler needs (a joint's parent or child link, an axis of length zero, a joint \
loop), or a limit is invalid (a negative `<limit acceleration>`). The message names the element and its line.",
        "robot r = urdf(\"broken.urdf\")";
    "cyclic-definition" => "A top-level definition depends on itself, directly or through others: a frame placed on \
itself, or a `let` that uses its own name. Globals may be used before they are declared, but the chain must end.",
        "frame a on b at (0, 0, 1)\nframe b on a at (0, 0, 1)";
    "dimension-mismatch" => "The two sides of a constraint have different types, e.g. a vec3 and a vec2. Compare \
values of the same type: take `xy(..)` of a vec3, or write a vec3 literal.",
        "waypoint pos(bot.body) == (0, 0)   // bot is point(3): pos is a vec3";
    "dof-in-repeat" => "A `dof` cannot be declared inside `repeat { }` without a count: every pass of the endless \
repeat would share the one decision variable. Declare it before the repeat, or give a count (`repeat 3 { }`), \
which declares one per pass.",
        "repeat {\n  dof d: scalar\n  phase a { waypoint pos(bot.body).x == d }\n}";
    "duplicate-argument" => "The same parameter is given twice in one call, by name or by position and name.",
        "reach(tool: bot.body, tool: bot.body, target: t)";
    "duplicate-clause" => "A declaration or constraint repeats a clause (`at`, `shape`, `home`, `limits`, `scale`, \
`tol`) that it may have once.",
        "object red shape box(0.1, 0.1, 0.1) at (0, 0, 0) at (1, 0, 0)";
    "duplicate-mode" => "A phase gives one object two modes (`attached to`, `slides`, `released`). An object is in \
one mode at a time; keep one.",
        "phase a {\n  mode red slides\n  mode red released\n}";
    "duplicate-name" => "A name is defined twice in the same namespace: two globals, two locals in one scope, two \
phases of one block, two scenarios, a label used twice, or a built-in name (`world`, `pi`, `close`, `open`, \
`none`) redefined. Rename one.",
        "object red shape box(0.1, 0.1, 0.1) at (0, 0, 0)\nobject red shape box(0.1, 0.1, 0.1) at (1, 0, 0)";
    "duplicate-option" => "An option is set twice in `options { }` (or in two option blocks). Keep one value.",
        "options {\n  alpha = 1\n  alpha = 2\n}";
    "duplicate-restart" => "A phase has two `restart` statements. A phase backtracks to one place; keep one.",
        "phase a {\n  waypoint pos(bot.body).x == 1\n  restart a\n  restart a\n}";
    "duplicate-skeleton" => "A program has one skeleton; this file has a second one. Merge them, or turn one into \
a macro and call it.",
        "skeleton { phase a { ... } }\nskeleton { phase b { ... } }";
    "empty-repeat" => "`repeat { }` has no phases to repeat (its body is empty, or holds only `let`s and `running` \
constraints).",
        "skeleton {\n  repeat {\n  }\n}";
    "event-arity" => "An `emit` names a different number of frames than its event kind takes: `close` and `open` \
take the gripper, a declared event the frames of its declaration.",
        "event beep(source: frame, towards: frame)\nphase reach { emit beep(bot.body) }";
    "extra-argument" => "A call passes more positional arguments than the macro, shape or function has parameters.",
        "reach(bot.body, t, 3)   // reach takes tool and target";
    "import-cycle" => "Files import each other in a cycle, so neither can be loaded first. The help lists the chain; \
move what both need into a third file that imports neither.",
        "// a.seq\nimport \"b.seq\"\n// b.seq\nimport \"a.seq\"";
    "internal" => "The compiler produced a program that its own validation rejects. This is a bug in secmpc, not in \
your program: please report it with the file that triggers it.",
        "// no program should trigger this";
    "invalid-bounds" => "A DOF's bounds are empty (a lower bound above the upper one), or given for a `pose` DOF, \
which cannot have bounds.",
        "dof d: scalar in [1, 0]";
    "invalid-init" => "A DOF's initial value uses another DOF. Initial values are fixed before the solve: use \
constants, `let`s of constants, and positions of frames.",
        "dof a: scalar\ndof b: scalar = a";
    "invalid-random" => "A random scenario value that cannot be drawn: `uniform(LO, HI)` needs LO <= HI and \
`normal(MEAN, STD)` needs STD >= 0 (componentwise for vectors), both take exactly two positional arguments, and \
the arguments must be constants of the argument's type (numbers for a time or a speed, vec3s for a position or a \
velocity). The random components of one vector, `(uniform(..), 0.1, normal(..))`, must all be uniform or all \
normal. A time, delay or duration whose lower bound is negative is `invalid-value`.",
        "scenario s {\n  at uniform(3, 1) shove(panda, speed: 0.5)\n}";
    "invalid-utf8" => "The file is not UTF-8 text. The diagnostic points at the first byte that is not; re-save the \
file as UTF-8.",
        "let x = 1 <byte 0xff>";
    "invalid-value" => "A value is outside what it may be: an option outside its domain, a home position outside the \
joint limits, joint limits with lower >= upper, an acceleration limit (`max_acceleration`) that is not > 0, a negative trigger time, a `repeat` count that is not a whole \
number from 1 to 100, a point robot with other than 1, 2 or 3 dimensions. The message says what is allowed.",
        "options {\n  horizon = -1\n}";
    "misplaced-repeat" => "`repeat { }` without a count repeats forever, so it must be the last statement of the \
skeleton (and not inside another endless repeat). Give a count, or move it to the end.",
        "skeleton {\n  repeat { phase a { ... } }\n  phase b { ... }\n}";
    "misplaced-skeleton" => "An imported file has a skeleton. Only the file you check or run may have one; turn the \
imported skeleton into a macro.",
        "import \"with_skeleton.seq\"   // a file that has `skeleton { .. }`";
    "missing-argument" => "A call leaves out a parameter that has no default (or a scenario action leaves out what \
it acts on, or a required named argument).",
        "push(tool: bot.body, object: red)   // push also needs `target`";
    "missing-file" => "A file could not be read: the root file, an imported file, or a robot's URDF. Paths are \
relative to the file that names them; stdlib resources start with `std/`.",
        "import \"does/not/exist.seq\"";
    "missing-pose" => "An object has no `at` clause. Objects are sensed at run time, but the simulated plant and \
the first plan need a starting pose.",
        "object red shape box(0.1, 0.1, 0.1)   // add `at (x, y, z)`";
    "moving-surface" => "An object slides on a surface that moves with the robot. Sliding is on surfaces fixed in \
the world (a table); to carry an object, attach it.",
        "phase a { mode red slides on bot.body ... }";
    "never-holds" => "A waypoint or running constraint reads only constants and frames fixed in the world (no \
robot frame, no object, no DOF), so the compiler evaluates it, and it is false beyond its tolerance (its `tol`, \
else the phase tolerance): it can never hold. A waypoint that never holds means its phase can never complete; a \
running constraint, that its phases always fail their running check. Correct the numbers or the fixed frame's placement, or name \
what the constraint is about: a robot frame, a DOF, or an object.",
        "frame goal on world at (1, 0, 0.5)\nphase a { waypoint pos(goal).z == 0 ... }   // goal is at z = 0.5";
    "no-decision-variable" => "No decision variable can influence this constraint: it reads only objects, fixed \
frames and constants, given the objects' modes at that phase. It is either always true or never (one of constants \
and world-fixed frames only that is false is reported as `never-holds`); check which frames it names, or add a DOF \
or a mode that lets the robot move them.",
        "waypoint distance(red, green) == 0   // neither box is attached or sliding";
    "no-shape" => "`distance(a, b)` measures between shapes, and one of the frames has none. Give the frame or \
object a `shape`, or use `norm(pos(a) - pos(b))` for the distance of the origins.",
        "frame marker on world at (1, 0, 0)\nrunning distance(bot.body, marker) >= 0.1";
    "no-waypoint" => "A phase has no waypoint constraint, so there is nothing that ends it. Every phase needs at \
least one `waypoint`.",
        "phase idle {\n  running pos(bot.body).x <= 1\n}";
    "not-a-macro" => "A statement calls a name that is not a macro (a frame, a `let`, a robot). Only macros are \
called as statements.",
        "let m = 1\nskeleton { m() }";
    "not-an-object" => "A `mode` statement names a frame that is not an object. Only objects (declared with \
`object`) have modes.",
        "frame f on world at (1, 0, 0)\nphase a { mode f attached to bot.body ... }";
    "not-constant" => "A value that must be fixed at compile time (a placement, a shape size, an option, a bound) \
depends on the robot, an object or a DOF. Use numbers, `let`s of numbers, and positions of frames fixed in \
the world.",
        "frame f on world at pos(bot.body)";
    "number-range" => "A number literal is too large for a 64-bit float (beyond ±1.8e308).",
        "let big = 1e999";
    "out-of-reach" => "A waypoint puts a robot frame at a position, `pos(F) == P`, that is farther from the \
robot's first moving joint than the chain to F can reach: the sum of the offsets between its frames plus the \
travel of its prismatic joints, an upper bound (joint limits of rotations are ignored), so the waypoint cannot be \
reached as the scene is declared. P is a constant, a world-fixed frame, or an object where it was declared. It is \
a warning because objects are sensed: if the target object will have been moved within reach by the time the \
phase runs, the program is fine. Otherwise bring the target nearer, or move the robot (`at (x, y, z)`).",
        "object t4 shape sphere(0.02) at (2.3, 0.3, 0.5)\nskeleton { reach(tool: panda.tcp, target: t4) }   // a Panda reaches about 1.2 m";
    "random-not-allowed" => "`uniform(..)` and `normal(..)` draw one scenario argument as a whole: a trigger time \
(`at uniform(1, 3)`), a delay (`after normal(0.3, 0.1)`), or an action's number or vector \
(`to: uniform((0.6, 0.1, 0.03), (0.8, 0.3, 0.03))`), or a component of a vector argument \
(`to: (uniform(0.6, 0.8), 0.1, 0.03)`). They cannot be part of a larger expression, a constraint, a rotation or \
a joint number; for a random rotation about z, use `shift(.., yaw: uniform(..))`.",
        "scenario s {\n  at 1 move(box, to: (0.1, 0, 0) + uniform((0.5, 0, 0), (0.7, 0, 0)))\n}";
    "recursive-macro" => "A macro calls itself, directly or through other macros (or calls are nested deeper than \
32). Macros are expanded at compile time, so recursion would never end; use `repeat N { }`.",
        "macro loop(n = 1) {\n  loop()\n}";
    "restart-forward" => "A `restart` names a phase that comes after this one. Backtracking goes back: restart at \
this phase or an earlier one.",
        "phase a { ... restart b }\nphase b { ... }";
    "slide-while-attached" => "An object starts sliding while it is still attached to the robot. Release it (`mode \
red released`) in a phase before it slides.",
        "phase carry { mode red attached to bot.body ... }\nphase shove { mode red slides ... }";
    "syntax" => "The text does not follow the grammar. The message says what was expected at that point. The \
parser recovers at the next line that starts a top-level item in column 0 (`frame`, `macro`, `skeleton`, ...), \
so each broken item is reported and the rest of the file is still read.",
        "phase a {\n  waypoint xy(pos(bot.body)) = (0, 0)   // constraints compare with ==\n}";
    "too-deep" => "Brackets are nested deeper than 64 levels, or an expression deeper than 200 operations. Split \
it with `let` bindings.",
        "let x = ((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((((1)))...";
    "type-mismatch" => "A value has the wrong type for where it is used: adding a vec3 to a vec2, a frame where a \
number is needed (take `pos(..)`), a macro argument of the wrong type, `<=` on rotations, `vel` of a frame \
that does not move with the robot, a tuple of more than three entries. The message names both types.",
        "waypoint pos(bot.body) + xy(pos(bot.body)) == (0, 0, 0)";
    "unexpected-clause" => "A declaration has a clause it does not accept: frames and objects take `at` and `shape`, \
robots `at`, `home` and `limits`.",
        "frame f on world at (0, 0, 0) home (1)";
    "unknown-action" => "A scenario names an action that does not exist. The actions are move, shift, remove, \
restore, shove, hold, wander and drift.",
        "scenario s {\n  at 1 mvoe(red, to: (0, 0, 0))\n}";
    "unknown-argument" => "A call names a parameter that the macro, shape or action does not have. The help lists \
the parameters.",
        "reach(tool: bot.body, taget: t)";
    "unknown-event" => "An `emit` names an event kind that is neither built in (`close`, `open`) nor declared with \
`event NAME(source: frame)`.",
        "phase reach { emit clsoe(bot.body) ... }";
    "unknown-function" => "An expression calls a function that is not built in (`pos`, `rot`, `distance`, ...; \
`secmpc lsp` completes them with their signatures). A macro cannot be called inside an expression.",
        "waypoint nrom(pos(bot.body)) == 1";
    "unknown-import" => "An import names a module that does not exist. Stdlib modules are imported as \
`import std.NAME` (push, grasp, place, gate_pass, reach); files as `import \"path/file.seq\"`.",
        "import std.pusj";
    "unknown-macro" => "A statement calls a macro that is not defined or imported.",
        "import std.push\nskeleton { puhs(tool: bot.body) }";
    "unknown-name" => "A name is not declared where it is used: a frame, object, robot, `let`, DOF or parameter; a \
robot link that the robot does not have; a phase a scenario waits for. The help suggests a close name.",
        "object red shape box(0.06, 0.06, 0.06) at (0.5, 0, 0.03)\nskeleton { push(tool: tip, object: rde, target: green) }";
    "unknown-option" => "`options { }` sets an option that does not exist. The help lists them (alpha, horizon, \
step, cutoff, waypoint_tol, running_tol, ...).",
        "options {\n  alpah = 1\n}";
    "unknown-restart" => "A `restart` names a phase that does not exist. Phases of a macro call are named \
`label.phase` (`push.approach`), numbered `#2`, `#3` when a macro is called again.",
        "phase approach { ... }\nphase b { ... restart aproach }";
    "unknown-robot-model" => "A robot is declared with a model that does not exist. Robots are `urdf(\"path\")`, \
`point(1|2|3)` or `quadrotor()`.",
        "robot bot = pont(2)";
    "unknown-shape" => "A `shape` clause names a shape that does not exist. Shapes are box(x, y, z), \
sphere(radius), capsule(radius, length) and cylinder(radius, length).",
        "object red shape bxo(0.1, 0.1, 0.1) at (0, 0, 0)";
    "unknown-type" => "A macro parameter or DOF has a type that does not exist. Parameters are frame, object, \
scalar, vec2, vec3, rot or pose; DOFs scalar, vec2, vec3 or pose.",
        "macro m(x: vector3) {\n}";
    "unnamed-argument" => "A scenario action's arguments after the first (what it acts on) must be named, e.g. \
`to:`, `by:`, `duration:`.",
        "scenario s {\n  at 1 move(red, (0, 0, 0))   // write `to: (0, 0, 0)`\n}";
    "untyped-parameter" => "A macro parameter has neither a type nor a default, so its type is unknown. Write \
`tool: frame` or `standoff = 0.03`.",
        "macro m(x) {\n}";
    "unused-dof" => "A warning: a DOF is declared but no constraint or cost reads it, so the solver has nothing to \
decide. Use it, or remove it.",
        "dof spare: scalar\nphase a { waypoint pos(bot.body).x == 1 }";
    "urdf-ignored" => "A warning: part of the robot's URDF was ignored, and the robot loads without it. This is \
collision geometry of a kind the compiler does not model, or a `<mimic>` that names a joint the description does \
not have (the joint is then an independent one, as Pinocchio reads it). Kinematics are unaffected otherwise.",
        "robot r = urdf(\"hand.urdf\")   // a <mimic joint=\"missing\"/> in hand.urdf";
    "wrong-arguments" => "A robot model gets the wrong arguments: `urdf` takes one path in quotes, `point` its \
dimension, `quadrotor` nothing.",
        "robot bot = point()";
    "wrong-arity" => "A robot's `home` gives a different number of values than the robot has joints, or its \
`max_acceleration` neither one value (for every joint) nor one per joint. The help lists the joints in order.",
        "robot bot = point(2) home (1, 2, 3)";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_sorted_and_unique_and_rendered_with_their_example() {
        assert!(EXPLANATIONS.windows(2).all(|w| w[0].code < w[1].code));
        let e = explain("unknown-name").map(Explanation::render).unwrap_or_default();
        assert!(e.starts_with("unknown-name\n\n") && e.contains("Example:\n\n    object red"), "{e}");
        assert!(explain("no-such-code").is_none());
    }
}
