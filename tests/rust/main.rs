//! The cross-crate suites: each file is a module of this one binary.

mod db_build;
mod db_schema;
mod db_shipped;
