//! Adaptive explicit Runge–Kutta integration for small fixed-size systems.
//!
//! This crate knows nothing of astrodynamics. It provides
//! - [`Dop853`], a stepper for Dormand & Prince's 8(5,3) pair with embedded error control
//!   (`rtol`, per-component `atol`), Hairer's step-size controller and 7th-order dense output,
//! - explicit stop reasons ([`StepOutcome`]) and errors ([`OdeError`]) instead of panics,
//! - work counters ([`Stats`]),
//! - [`roots::brent`] to locate events (sign changes of a root function) on the dense output,
//! - [`batch`], the same method for many independent integrations at once, lane-parallel
//!   (SIMD) with run-time selection of the instruction set,
//! - [`test_models`], canonical problems with exact solutions used by tests and benchmarks.
//!
//! States are `[f64; N]` arrays so that every loop has a compile-time length.

pub mod batch;
mod dop853;
#[rustfmt::skip]
pub mod dop853_tableau;
mod error;
pub mod roots;
pub mod test_models;

pub use dop853::{integrate, Dop853, OdeSystem, Options, StepOutcome, Stats};
pub use error::{OdeError, Result};
