//! The `ipercept` binary answers `--version` and `--help`.

use std::process::Command;

fn ipercept() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ipercept"))
}

#[test]
fn version_and_help() {
    let out = ipercept().arg("--version").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("ipercept "), "{text}");
    let out = ipercept().arg("--help").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8(out.stdout).unwrap().contains("Usage"));
}
