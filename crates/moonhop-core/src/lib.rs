//! The model of moonhop: the planar Sun–Earth circular restricted three-body problem in
//! Earth-centred form, with a massless Moon on a circular orbit (SPEC §1–2, §6).
//!
//! - [`constants`]: the physical constants, each with its source.
//! - [`dynamics`]: equations of motion and variational equations (4×4 STM), integrated in the
//!   Sun–Earth rotating frame where they are autonomous.
//! - [`globe`]: departures from and arrivals at the Moon on the v-infinity globe.
//! - [`jacobi`]: the Jacobi integral and the encounter invariant.
//! - [`frames`]: `eci`, `se-rot` and `moon-rot`.
//! - [`propagate`]: final states, STMs, sampled trajectories, events (lunar-orbit crossings,
//!   apsides, closest approaches to the Moon, Earth impacts).
//!
//! Units: km, s, km/s, rad inside; the unit is in every public name.

pub mod batch;
pub mod constants;
pub mod dynamics;
mod error;
pub mod frames;
pub mod globe;
pub mod jacobi;
mod lanes;
pub mod propagate;
pub mod sundman;

pub use error::{CoreError, ErrorKind, Result};
pub use frames::Frame;
pub use globe::{Arrival, Departure, Subscript};
pub use propagate::{EventConfig, EventLog, Stop, Tolerances};
