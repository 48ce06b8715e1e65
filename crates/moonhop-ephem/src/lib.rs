//! Real dates and the real ephemeris (SPEC §8): the bridge from a launch date to the tables.
//!
//! - [`time`]: ISO 8601 UTC dates and Unix times to TDB seconds past J2000 (hifitime, with
//!   leap seconds), and back.
//! - [`kernel`]: where the DE421 kernel is found (explicit path > `MOONHOP_EPHEMERIS` >
//!   `skyfield_data/data/de421.bsp` in a Python environment).
//! - [`ephemeris`]: the kernel read with anise's SPK reader; the geocentric Moon and Sun, the
//!   Moon's orbital frame and the solar phase `theta0` of a departure at a date.
//! - [`windows`]: the date intervals in which a family of the tables exists.
//! - [`bodies`]: the Moon and Sun a leg feels: DE421, the tables' model laid at a date, and the
//!   blend of the two (the homotopy of a re-convergence).
//! - [`propagate`]: the Earth–Moon–Sun point-mass force model in 3-D, with velocity
//!   sensitivities and events (crossings of the Moon's distance, apsides).
//! - [`leg`]: a table leg re-converged in DE421 in (lat0, beta, TOF), massless Moon.
//! - [`chain`]: a model chain's legs re-converged one after the other in DE421, patched-conic
//!   flybys between them.
//! - [`shoot`]: a patched chain flown again with the Moon's gravity (multiple shooting).
//! - [`fly`]: the model search's candidates flown from a date, ranked by their real cost.
//! - [`release`]: a release ("bus stop": a geocentric state or Keplerian elements at an epoch)
//!   flown with the Moon's gravity to its first lunar periapsis, the flyby a chain starts from.
//! - [`thrust`]: low thrust (SPEC §10): a spacecraft's engine, the force plus its thrust and
//!   mass flow, thrust segments held constant in ICRF or in a velocity frame, flown with the
//!   shadow switches of a solar-electric engine and the propellant limit as events.
//! - [`arc_table`]: thrust arcs typed as a table (a duration and two inertial angles per arc,
//!   as Horyu-VI's paper prints them) turned into thrust segments; the paper's Tables 1-3.
//! - [`thrust_stm`]: the partials of a thrust segment's end state in its start state, control,
//!   duration and start epoch (variational equations, saltation at the shadow switches).
//! - [`thrust_track`]: a thrust flight from a release followed in pieces: its samples, its
//!   arcs as flown between the shadow switches, its close approaches to the Moon.
//! - [`sun_moved`]: DE421 with the Sun moved along its apparent orbit by a step of true
//!   anomaly (Horyu-VI's Sun–Earth–Moon configurations), and the Sun–Earth–Moon angle.
//! - [`shadow`]: conical shadows of the Earth and the Moon (umbra, penumbra, lit fraction).
//! - [`orientation`]: the ecliptic and lunar poles, for inclinations; the B-plane of a
//!   hyperbola.
//! - [`sampling`]: flown trajectories sampled densely enough to be interpolated (the step a
//!   fraction of the local time scale).
//! - [`oem`]: CCSDS Orbit Ephemeris Messages (OEM 2.0 KVN, TDB epochs), the interchange form
//!   of a flown chain.
//! - [`constants`]: the GM values of DE421, with their source.
//!
//! Units: km, s, km/s, rad inside; degrees and ISO dates at the edges, as everywhere.

pub mod arc_table;
pub mod bodies;
pub mod chain;
pub mod constants;
pub mod ephemeris;
mod error;
pub mod fly;
pub mod kernel;
pub mod leg;
mod lsq;
pub mod oem;
pub mod orientation;
pub mod propagate;
pub mod release;
pub mod sampling;
pub mod shadow;
pub mod shoot;
pub mod sun_moved;
pub mod sweep;
pub mod thrust;
pub mod thrust_stm;
pub mod thrust_track;
pub mod time;
pub mod windows;

pub use ephemeris::{Ephemeris, Geometry, MoonFrame, State};
pub use error::{EphemError, KERNEL_HINT, Result};
