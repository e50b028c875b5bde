//! Benches of `kinematics_core::graph` (filled in by the module work).

fn main() {}
