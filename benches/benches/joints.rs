//! Benches of `kinematics_core::joints` (filled in by the module work).

fn main() {}
