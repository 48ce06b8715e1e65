//! Lunar flybys and chains of Moon-to-Moon legs (SPEC §5, §9).
//!
//! - [`flyby`]: the planar patched-conic flyby: largest bend, required periapsis, the
//!   powered flyby (impulse at periapsis, exact periapsis equation solved on a bracket), the
//!   capture burn into a lunar orbit, and the derivatives the optimiser needs.
//! - [`leg`]: one leg of a chain as a smooth function of its departure v-infinity and solar
//!   phase: the corrected transfer and the sensitivities of its arrival vector (state
//!   transition matrix and the implicit function theorem on the corrector's equations).
//! - [`optimize`]: the minimum-delta-v chain optimiser: sequential convex programming with a
//!   second-order-cone subproblem solved by Clarabel inside a trust region.
//! - [`segments`]: branch segments of a transfer table (linear interpolation along
//!   continuation branches, folds and the 360° wrap), indexed by start angle.
//! - [`exact`]: exact transfers at any (v-infinity, theta0): the candidates interpolated on
//!   the nearest level, re-corrected and continued in v-infinity, filtered, deduplicated and
//!   chosen, or where the family has solutions when it has none there.
//! - [`search`]: the beam search of chains over those segments, ballistic or with a
//!   powered-flyby budget, ranked by final v-infinity, time of flight or estimated delta-v.
//! - [`screen`]: a candidate chain's legs continued to their exact speeds and phases, and the
//!   model's reasons it would not fly in the real ephemeris (no exact leg, flyby altitude,
//!   a mid-leg pass through the sphere of influence, the end of a family's coverage).
//!
//! v-infinity vectors are in the Moon's local (Rhat, Vhat) basis, km/s (SPEC §2). Units: km,
//! s, km/s, rad inside; days and degrees only at the edges.

mod arc;
pub mod error;
pub mod exact;
pub mod flyby;
pub mod leg;
pub mod optimize;
pub mod screen;
pub mod search;
pub mod segments;

pub use error::{ChainError, Result};
