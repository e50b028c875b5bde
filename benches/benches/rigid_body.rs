//! Benches of `kinematics_core::rigid_body` (filled in by the module work).

fn main() {}
