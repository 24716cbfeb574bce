//! The three SECMPC sub-problems, each built on the [`crate::nlp`] core.

pub mod assembly;
pub mod short_path;
pub mod timing;
pub mod waypoints;
