//! Shared helpers for the benches (none yet beyond the crate itself).
