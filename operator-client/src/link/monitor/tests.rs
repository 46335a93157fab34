//! Tests of the link-state rules.

use super::*;

const LOST: Duration = Duration::from_millis(500);

fn ms(value: u64) -> Duration {
    Duration::from_millis(value)
}

#[test]
fn connecting_until_token_and_status() {
    let mut monitor = LinkMonitor::new(LOST);
    assert_eq!(monitor.state(ms(0)), LinkState::Connecting);
    monitor.server_alive(true);
    assert_eq!(monitor.state(ms(10)), LinkState::Connecting);
    monitor.status(ms(20));
    assert_eq!(monitor.state(ms(30)), LinkState::Up);
}

#[test]
fn token_loss_is_shown_at_once() {
    let mut monitor = LinkMonitor::new(LOST);
    monitor.server_alive(true);
    monitor.status(ms(0));
    assert!(monitor.state(ms(1)).is_up());
    monitor.server_alive(false);
    assert_eq!(monitor.state(ms(2)), LinkState::RobotGone);
}

#[test]
fn silent_robot_is_lost_after_the_limit() {
    let mut monitor = LinkMonitor::new(LOST);
    monitor.server_alive(true);
    monitor.status(ms(0));
    assert!(monitor.state(ms(500)).is_up());
    assert_eq!(monitor.state(ms(501)), LinkState::StatusStale);
}

#[test]
fn link_recovers_when_token_and_status_return() {
    let mut monitor = LinkMonitor::new(LOST);
    monitor.server_alive(true);
    monitor.status(ms(0));
    monitor.state(ms(1));
    monitor.server_alive(false);
    assert_eq!(monitor.state(ms(6)), LinkState::RobotGone);
    monitor.server_alive(true);
    assert_eq!(monitor.state(ms(7)), LinkState::StatusStale);
    monitor.status(ms(8));
    assert_eq!(monitor.state(ms(9)), LinkState::Up);
}
