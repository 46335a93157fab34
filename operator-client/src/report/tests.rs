//! Tests of the one-line error reports.

use super::*;

fn check(error: anyhow::Error, expected: &str) {
    let hints = [Hint {
        when: ADDRESS_IN_USE,
        say: "choose another with --listen",
    }];
    assert_eq!(error_line(&error, &hints), expected);
}

#[derive(Debug, thiserror::Error)]
#[error("cannot read config file {path}: {source}")]
struct ReadError {
    path: &'static str,
    source: std::io::Error,
}

#[test]
fn a_cause_quoted_by_its_parent_is_printed_once() {
    let error = anyhow::Error::new(ReadError {
        path: "missing.toml",
        source: std::io::Error::from(std::io::ErrorKind::NotFound),
    });
    check(
        error,
        "cannot read config file missing.toml: entity not found",
    );
}

#[test]
fn causes_are_joined_on_one_line() {
    let error = anyhow::anyhow!("opening zenoh").context("starting the robot");
    check(error, "starting the robot: opening zenoh");
}

#[test]
fn multi_line_messages_keep_their_first_and_last_line() {
    let toml_error =
        "TOML parse error at line 3, column 5\n  |\n3 | id = \n  |     ^\ninvalid string\n";
    check(
        anyhow::anyhow!("{toml_error}"),
        "TOML parse error at line 3, column 5: invalid string",
    );
}

#[test]
fn zenoh_source_locations_are_dropped_and_the_port_hint_added() {
    // As zenoh 1.10 reports it.
    let zenoh = "Can not create a new TCP listener bound to tcp/127.0.0.1:40703: [127.0.0.1:40703: Address already in use (os error 98) at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-link-commons-1.10.2/src/tcp.rs:61.] at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-link-tcp-1.10.2/src/unicast.rs:338.";
    check(
        anyhow::anyhow!("{zenoh}").context("opening zenoh"),
        "opening zenoh: Can not create a new TCP listener bound to tcp/127.0.0.1:40703: [127.0.0.1:40703: Address already in use (os error 98)] (choose another with --listen)",
    );
}

#[test]
fn text_with_at_but_no_location_is_kept() {
    assert_eq!(
        one_line("robot not found at tcp/1.2.3.4:7447"),
        "robot not found at tcp/1.2.3.4:7447"
    );
    assert_eq!(one_line("a at b.rs:x."), "a at b.rs:x");
}
