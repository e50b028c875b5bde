//! Placeholder-free smoke test: the core builds with `std` and its math is wired.

#[test]
fn core_math_is_linked() {
    assert!((kinematics_core::math::sqrt(9.0) - 3.0).abs() < 1e-15);
}
