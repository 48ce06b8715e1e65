//! Integration tests of moonhop-ode.
//! One test binary for the crate (one link); each file is a module.

mod batch;
mod integrator;
