//! Helpers shared by the integration tests.

pub mod firmware;
pub mod rx;
pub mod trace;
