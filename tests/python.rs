//! The Python package's tests (`crates/python/tests`, pytest), run by `cargo test --workspace`
//! against the interpreter `VEER_PYTHON` names, in which the `veer` wheel is installed (`.ci/run`
//! builds it from its sdist). The parity test compares with this build's `rollout` example.
//!
//! Without such an interpreter the test says so and passes, unless `VEER_REQUIRE_PYTHON=1`
//! (CI), where a missing package is a failure.

use std::path::{Path, PathBuf};
use std::process::Command;

/// `target/<profile>/examples/rollout`, built with this test (examples are part of `cargo test`).
fn rollout_example() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let profile_dir = exe.parent()?.parent()?;
    let p = profile_dir
        .join("examples")
        .join(format!("rollout{}", std::env::consts::EXE_SUFFIX));
    p.exists().then_some(p)
}

#[test]
fn python_package_tests_pass() {
    let required = std::env::var("VEER_REQUIRE_PYTHON").is_ok_and(|v| v == "1");
    let Ok(python) = std::env::var("VEER_PYTHON") else {
        assert!(
            !required,
            "VEER_REQUIRE_PYTHON=1 but VEER_PYTHON is not set"
        );
        eprintln!("skipped: VEER_PYTHON is not set (an interpreter with the veer wheel installed)");
        return;
    };
    let probe = Command::new(&python)
        .args(["-c", "import veer, gymnasium, pytest"])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        other => {
            let why = match other {
                Ok(o) => String::from_utf8_lossy(&o.stderr).into_owned(),
                Err(e) => e.to_string(),
            };
            assert!(
                !required,
                "{python} cannot import veer, gymnasium and pytest: {why}"
            );
            eprintln!("skipped: {python} cannot import veer, gymnasium and pytest: {why}");
            return;
        }
    }
    let tests = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/python/tests");
    let mut cmd = Command::new(&python);
    cmd.args([
        "-m",
        "pytest",
        "-q",
        "-rs",
        "-m",
        "not slow",
        "-p",
        "no:cacheprovider",
    ])
    .arg(&tests);
    match rollout_example() {
        Some(p) => {
            cmd.env("VEER_ROLLOUT", p);
        }
        None => assert!(
            !required,
            "the rollout example was not built beside this test"
        ),
    }
    let out = cmd.output().expect("cannot run pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "the Python tests failed:\n{text}");
}
