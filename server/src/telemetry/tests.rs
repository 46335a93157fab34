//! Tests of the telemetry events.

use super::*;

fn check(watchdogs: [WatchdogState; Stream::COUNT], expected: &str) {
    assert_eq!(stale_streams(&watchdogs), expected);
}

#[test]
fn a_hold_from_stale_input_names_the_streams() {
    use WatchdogState::{Lost, NoData, Stale};
    check(
        [Stale, Stale, Stale, NoData, Lost],
        " (no fresh operator input: trackers stale, hmd stale, gloves stale, face lost; the robot holds until input is fresh again, then soft-starts)",
    );
}

#[test]
fn a_requested_hold_with_fresh_input_gives_no_reason() {
    use WatchdogState::{Fresh, Stale};
    check([Fresh, Stale, Stale, Stale, Stale], "");
}
