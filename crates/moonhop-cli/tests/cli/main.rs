//! Tests of the moonhop binary.
//! One test binary for the crate (one link); each file is a module.

mod cli;
mod db_cli;
mod solve_cli;
mod ephem_cli;
mod lowthrust_cli;
