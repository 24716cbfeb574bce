//! The secmpc runtime: the compiled program format and everything that executes it.
//!
//! See `ARCHITECTURE.md` at the repository root for the pipeline and the role of each module.

pub mod controller;
pub mod distance;
pub mod eval;
pub mod feature;
pub mod geom;
pub mod kin;
pub mod nlp;
pub mod problems;
pub mod program;
pub mod sequence;
pub mod spline;
