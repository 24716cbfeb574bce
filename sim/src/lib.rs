//! The simulated world secmpc programs run against: the built-in plant ([`plant`]), the
//! stepping simulation that closes the loop with the controller ([`sim`], `secmpc run`), and
//! MCAP logs for Foxglove ([`log`]); a scenario's random values drawn per run and applied
//! ([`perturbation`]); Monte-Carlo trials in parallel and their statistics ([`trials`]); and a
//! perfect-tracking host for tests and studies ([`tracking`]).
//!
//! This crate links the physics engine (rapier) and the logger; the language's own resources
//! (the `.seq` macros, the robot descriptions) are in `secmpc-stdlib`, so compiling a program
//! does not need this crate.

pub mod log;
pub mod perturbation;
pub mod plant;
pub mod sim;
pub mod tracking;
pub mod trials;
