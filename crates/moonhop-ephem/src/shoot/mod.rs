//! Multiple shooting in DE421 with the Moon's gravity.
//!
//! - [`impulsive`] (re-exported here: [`shoot`], [`shoot_from_release`], [`Shot`], ...): a
//!   patched chain flown again between lunar periapses, with impulses at the flybys.
//! - [`lowthrust`]: zero-order-hold thrust segments from a release to a fixed state or a loose
//!   lunar capture, propellant or time of flight minimised by sequential convex programming.
//! - `core` (private): what a transcription needs whatever its nodes — equality rows and their sparse gradients, the
//!   Levenberg-Marquardt restoration, the convex programs for Clarabel, the trust-region loop.

mod core;
pub mod impulsive;
pub mod lowthrust;

pub(crate) use impulsive::Shifted;
pub use impulsive::{GRAVITY_RAMP, Node, NodeKind, Periapsis, RAMP_MAX_ARRIVAL_VINF_KMS, Settings, Shot, Status, shoot, shoot_from_release};
