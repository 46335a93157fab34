//! Tidy checks: every source file documents what it owns, and the pure cores stay pure.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            if !path.ends_with("target") {
                rust_files(&path, out);
            }
        } else if path.extension().is_some_and(|ext| ext == "rs") {
            out.push(path);
        }
    }
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

#[test]
fn every_rust_file_starts_with_a_module_doc() {
    let mut files = Vec::new();
    for crate_dir in ["protocol", "server", "operator-client", "tests"] {
        rust_files(&workspace().join(crate_dir), &mut files);
    }
    let missing: Vec<_> = files
        .iter()
        .filter(|file| {
            !std::fs::read_to_string(file)
                .unwrap()
                .trim_start()
                .starts_with("//!")
        })
        .collect();
    assert!(
        missing.is_empty(),
        "files without a leading //! doc: {missing:?}"
    );
}

#[test]
fn pure_modules_do_no_io() {
    let forbidden = [
        "tokio",
        "std::fs",
        "std::net",
        "serialport",
        "zenoh",
        "Instant::now",
        "SystemTime",
    ];
    let mut files = Vec::new();
    // A listed module that no longer exists fails the check: a rename must update this list.
    for dir in [
        "protocol/src",
        "server/src/ik",
        "server/src/control/law",
        "server/src/control/commands",
        "server/src/devices/servo/packet",
        "server/src/devices/maestro/packet",
        "server/src/devices/transmission",
        "server/src/devices/robot/map",
        "server/src/control/assembly",
        "server/src/media/video/yuyv",
    ] {
        let path = workspace().join(dir);
        assert!(path.is_dir(), "pure module directory {dir} is missing");
        rust_files(&path, &mut files);
    }
    for file in [
        "server/src/ik/mod.rs",
        "server/src/devices/servo/packet.rs",
        "server/src/devices/maestro/packet.rs",
        "server/src/control/law/mod.rs",
        "server/src/control/arm.rs",
        "server/src/control/commands.rs",
        "server/src/devices/transmission.rs",
        "server/src/devices/robot/map.rs",
        "server/src/control/assembly.rs",
        "server/src/record/classify.rs",
        "server/src/media/video/yuyv.rs",
    ] {
        let path = workspace().join(file);
        assert!(path.is_file(), "pure module {file} is missing");
        files.push(path);
    }
    let mut offenders = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        for word in forbidden {
            if text
                .lines()
                .any(|line| !line.trim_start().starts_with("//") && line.contains(word))
            {
                offenders.push(format!("{}: {word}", file.display()));
            }
        }
    }
    assert!(offenders.is_empty(), "I/O in pure modules: {offenders:?}");
}

/// Source lines of `file` that are code (not comments).
fn code_lines(file: &Path) -> Vec<String> {
    std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .filter(|line| !line.trim_start().starts_with("//"))
        .map(str::to_owned)
        .collect()
}

/// Code lines (as `path: line`) of the Rust files under `dir` that contain one of `words`,
/// skipping test files and the files whose workspace-relative path starts with one of `allowed`.
fn offending_lines(dir: &str, words: &[&str], allowed: &[&str]) -> Vec<String> {
    let root = workspace().join(dir);
    assert!(root.is_dir(), "{dir} is missing");
    let mut files = Vec::new();
    rust_files(&root, &mut files);
    let mut offenders = Vec::new();
    for file in &files {
        let relative = file
            .strip_prefix(workspace())
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        // Tests may use anything (emulators, the operator's scripts); the robot's own code may not.
        let is_test = relative.ends_with("/tests.rs") || relative.contains("/tests/");
        if is_test || allowed.iter().any(|prefix| relative.starts_with(prefix)) {
            continue;
        }
        for line in code_lines(file) {
            if words.iter().any(|word| line.contains(word)) {
                offenders.push(format!("{relative}: {}", line.trim()));
            }
        }
    }
    offenders
}

#[test]
fn the_control_thread_takes_no_lock() {
    // Its inputs are lock-free slots and the pilot state an atomic swap; the device exchanges
    // (workers' mutexes, not shared with async code) live in `devices::robot::workers`.
    let offenders = offending_lines(
        "server/src/control",
        &["Mutex", "RwLock", ".lock()", "Condvar"],
        &[],
    );
    assert!(offenders.is_empty(), "locks in control/: {offenders:?}");
}

#[test]
fn only_the_device_opener_and_the_process_assembly_see_the_emulators() {
    let allowed = [
        "server/src/sim/",
        "server/src/devices/open",
        "server/src/app/",
        "server/src/main.rs",
    ];
    let offenders = offending_lines("server/src", &["sim::"], &allowed);
    assert!(
        offenders.is_empty(),
        "emulators imported by production code: {offenders:?}"
    );
}

#[test]
fn only_the_demo_uses_the_operator_crate() {
    // The binary's edge shares the station's log set-up and one-line error reports.
    let allowed = ["server/src/app/demo.rs", "server/src/main.rs"];
    let offenders = offending_lines("server/src", &["asha_operator"], &allowed);
    assert!(
        offenders.is_empty(),
        "the robot needs the operator crate: {offenders:?}"
    );
}
