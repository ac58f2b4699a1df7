//! The `helictl` command.
mod plot;
fn main() {}
