//! Experiments as library functions: a target and a spec in, typed results out (rendered by
//! the commands).

pub mod accuracy;
pub mod peer;
