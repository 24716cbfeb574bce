//! The secmpc standard library: the language's own resources — `.seq` macros and robot
//! descriptions. It has no dependencies, so the compiler, a language server or the Python
//! package can embed it without linking a physics engine (the plant is `secmpc-sim`).
//!
//! The `.seq` modules are embedded in the binary: `import std.push` reads [`SEQ_MODULES`];
//! `urdf("std/robots/panda.urdf")` reads [`FILES`].

/// The stdlib `.seq` modules, by name (`import std.NAME`).
pub const SEQ_MODULES: &[(&str, &str)] = &[
    ("push", include_str!("../seq/push.seq")),
    ("grasp", include_str!("../seq/grasp.seq")),
    ("place", include_str!("../seq/place.seq")),
    ("gate_pass", include_str!("../seq/gate_pass.seq")),
    ("reach", include_str!("../seq/reach.seq")),
];

/// Resource files under `std/` (robot models), by path.
pub const FILES: &[(&str, &str)] = &[("robots/panda.urdf", include_str!("../robots/panda.urdf"))];
