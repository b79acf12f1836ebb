//! windward-core: the real-time core of windward.
//!
//! A 3-DOF low-speed boat model with thrusters and weather (Grankvist 2018, ch. 3;
//! Fossen 2021), a station-keeping controller with thrust allocation, and a fixed-step
//! simulator that writes station-keeping logs with their ground truth.
//!
//! Conventions (see `docs/conventions.md`): NED earth frame; body x forward, y starboard,
//! z down; heading clockwise from true north; SI units and radians everywhere in this crate.
//! Per-step functions allocate nothing and do no I/O.

pub mod advice;
pub mod allocation;
pub mod angle;
pub mod controller;
pub mod error;
pub mod estimators;
pub mod identification;
pub mod model;
pub mod scenario;
pub mod schema;
pub mod sensors;
pub mod sim;
pub mod thruster;
pub mod weather;

pub use error::CoreError;

/// The most thrusters a vessel may have: per-step state lives in fixed-size arrays.
pub const MAX_THRUSTERS: usize = 8;
