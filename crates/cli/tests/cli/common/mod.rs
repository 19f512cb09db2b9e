//! Shared helpers of the CLI tests: run the built binary from the repository root.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

pub use wsmap_test_support::repo_root as root;

pub fn wsmap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wsmap"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run wsmap")
}

/// A fresh scratch directory for one test.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wsmap-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
