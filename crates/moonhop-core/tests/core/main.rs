//! Integration tests of moonhop-core.
//! One test binary for the crate (one link); each file is a module.

mod common;
mod batch;
mod model;
