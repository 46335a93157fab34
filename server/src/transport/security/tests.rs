//! Tests of the access-control block, the supervisor rules and the security counters.

use asha_protocol::operator_to_robot::{Command, RequestedMode};
use asha_protocol::{KeySpace, RobotId};

use super::*;

fn keys() -> KeySpace {
    KeySpace::new(RobotId::new("r1").unwrap())
}

fn policy_rules(block: &Value, subject_prefix: &str) -> Vec<String> {
    block["policies"]
        .as_array()
        .unwrap()
        .iter()
        .find(|policy| {
            policy["subjects"][0]
                .as_str()
                .unwrap()
                .starts_with(subject_prefix)
        })
        .unwrap()["rules"]
        .as_array()
        .unwrap()
        .iter()
        .map(|rule| rule.as_str().unwrap().to_owned())
        .collect()
}

fn rule_keys(block: &Value, id: &str) -> Vec<String> {
    block["rules"]
        .as_array()
        .unwrap()
        .iter()
        .find(|rule| rule["id"] == id)
        .unwrap()["key_exprs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|key| key.as_str().unwrap().to_owned())
        .collect()
}

#[test]
fn the_generated_block_is_what_zenoh_accepts() {
    let block = access_control_json(&keys(), &AccessControl::by_role_name());
    let mut config = zenoh::Config::default();
    config
        .insert_json5("access_control", &block.to_string())
        .expect("zenoh accepts the generated access_control block");
    assert_eq!(block["default_permission"], "deny");
    assert_eq!(block["subjects"][0]["cert_common_names"][0], "operator");
    assert_eq!(block["subjects"][0]["usernames"][0], "operator");
}

#[test]
fn each_role_gets_only_its_keys() {
    let block = access_control_json(&keys(), &AccessControl::by_role_name());
    let operator = policy_rules(&block, "operator");
    let supervisor = policy_rules(&block, "supervisor");
    let viewer = policy_rules(&block, "viewer");
    assert!(operator.contains(&"operator-put".to_owned()));
    assert!(operator.contains(&"operator-command".to_owned()));
    assert!(!operator.contains(&"supervisor-command".to_owned()));
    assert!(supervisor.contains(&"supervisor-command".to_owned()));
    assert!(!supervisor.contains(&"operator-put".to_owned()));
    assert!(!supervisor.contains(&"operator-command".to_owned()));
    for forbidden in [
        "operator-put",
        "operator-command",
        "supervisor-command",
        "config-query",
    ] {
        assert!(
            !viewer.contains(&forbidden.to_owned()),
            "viewer has {forbidden}"
        );
    }
    assert!(viewer.contains(&"status-query".to_owned()));
    assert_eq!(rule_keys(&block, "operator-put"), ["asha/r1/operator/**"]);
    assert_eq!(
        rule_keys(&block, "supervisor-command"),
        ["asha/r1/query/supervisor_command"]
    );
    assert_eq!(rule_keys(&block, "robot-sub"), ["asha/r1/robot/**"]);
}

#[test]
fn a_supervisor_stops_and_releases_but_never_moves_the_robot() {
    for command in [
        Command::EStop,
        Command::Release,
        Command::TorqueOn,
        Command::TorqueOff,
        Command::StopRecording,
        Command::ReleaseControl,
    ] {
        assert!(supervisor_may(&command), "{command:?}");
    }
    for command in [
        Command::TakeControl,
        Command::SetMode {
            mode: RequestedMode::Teleop,
        },
        Command::Calibrate,
    ] {
        assert!(!supervisor_may(&command), "{command:?}");
    }
}

#[test]
fn counters_track_connections_by_role() {
    let counters = SecurityCounters::default();
    counters.set_access_control(true);
    counters.connected(Some(ZenohRole::Viewer));
    counters.connected(Some(ZenohRole::Viewer));
    counters.connected(None);
    counters.disconnected(Some(ZenohRole::Viewer));
    counters.disconnected(Some(ZenohRole::Operator));
    let status = counters.snapshot();
    assert!(status.access_control);
    assert_eq!(
        (status.operators, status.viewers, status.unidentified),
        (0, 1, 1)
    );
}

#[test]
fn common_names_map_to_roles() {
    let table = AccessControl::by_role_name();
    assert_eq!(
        table.role_of_common_name("supervisor"),
        Some(ZenohRole::Supervisor)
    );
    assert_eq!(table.role_of_common_name("guest"), None);
}
