//! Helpers shared by the CLI's integration tests (each test crate includes this module).

// Each test crate uses a part of it.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

/// Exit code for bad usage or bad input.
pub const EXIT_BAD_INPUT: i32 = 2;

/// The `ipercept` binary under test.
pub fn ipercept() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ipercept"))
}

/// A path of this process for `suite`'s `test`, removed if it exists (not created: for tests
/// of what the CLI creates).
pub fn fresh_path(suite: &str, test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ipercept-{suite}-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// An empty scratch directory of this process for `suite`'s `test`.
///
/// # Panics
/// When it cannot be created (a failing test).
pub fn scratch(suite: &str, test: &str) -> PathBuf {
    let dir = fresh_path(suite, test);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}
