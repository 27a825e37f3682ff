//! The plain build and the test build resolve every crate they share with the same features,
//! so that neither rebuilds what the other compiled (see this crate's Cargo.toml).

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// `cargo tree`'s lines `name version [features]` for the workspace over the given edges.
fn resolved(edges: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root");
    let out = Command::new(cargo)
        .current_dir(root)
        .args(["tree", "--workspace", "--locked", "--offline", "-e", edges, "-f", "{p} [{f}]", "--prefix", "none"])
        .output()
        .expect("cargo tree runs");
    assert!(out.status.success(), "cargo tree -e {edges}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| l.trim_end_matches(" (*)").to_string())
        .filter(|l| !l.is_empty())
        .collect()
}

#[test]
fn the_plain_build_has_the_test_builds_features() {
    let plain = resolved("normal,build");
    let with_tests = resolved("normal,build,dev");
    let differing: Vec<&String> = plain.difference(&with_tests).collect();
    assert!(
        differing.is_empty(),
        "resolved with other features when tests are built (add the tests' features to workspace-hack/Cargo.toml): {differing:#?}"
    );
}
