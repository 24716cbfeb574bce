//! The three SECMPC sub-problems, each built on the [`crate::nlp`] core.

pub mod timing;
