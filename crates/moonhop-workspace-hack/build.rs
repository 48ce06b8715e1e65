// Cargo resolves `[build-dependencies]` only for a package with a build script; this one
// exists for that alone.
fn main() {}
