//! Integration tests of moonhop-chains.
//! One test binary for the crate (one link); each file is a module.

mod exact;
mod optimize;
