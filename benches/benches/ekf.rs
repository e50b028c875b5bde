//! Benches of `kinematics_core::ekf` (filled in by the module work).

fn main() {}
