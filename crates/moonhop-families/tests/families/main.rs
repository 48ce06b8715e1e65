//! Integration tests of moonhop-families.
//! One test binary for the crate (one link); each file is a module.

mod completeness;
mod continuation;
mod corrector;
mod solve;
