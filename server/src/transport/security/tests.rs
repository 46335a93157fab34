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

/// The fields of each entry of `list` that say what it allows, keyed by its `id`, or by its
/// subjects for a policy (the generated policies have ids, the document's do not).
fn entries(
    block: &Value,
    list: &str,
    fields: &[&str],
) -> std::collections::BTreeMap<String, Value> {
    block[list]
        .as_array()
        .unwrap()
        .iter()
        .map(|entry| {
            let key = entry
                .get("id")
                .filter(|_| list != "policies")
                .unwrap_or(&entry["subjects"])
                .to_string();
            let kept: serde_json::Map<String, Value> = fields
                .iter()
                .filter_map(|field| Some(((*field).to_owned(), entry.get(*field)?.clone())))
                .collect();
            (key, Value::Object(kept))
        })
        .collect()
}

#[test]
fn docs_security_md_shows_the_generated_block_for_a_router() {
    let doc = include_str!("../../../../docs/security.md");
    let section = &doc[doc.find("### 4.1").expect("docs/security.md §4.1")..];
    let start = section.find("```json5\n").expect("its json5 block") + "```json5\n".len();
    let end = start + section[start..].find("```").unwrap();
    let config =
        zenoh::Config::from_json5(&section[start..end]).expect("the block is a zenohd config");
    let shown: Value = serde_json::from_str(&config.get_json("access_control").unwrap()).unwrap();
    let generated = access_control_json(
        &KeySpace::new(RobotId::new("asha-1").unwrap()),
        &AccessControl::by_role_name(),
    );
    assert_eq!(shown["default_permission"], generated["default_permission"]);
    let without_robot = |mut map: std::collections::BTreeMap<String, Value>, key: &str| {
        assert!(map.remove(key).is_some(), "the router's block has {key}");
        map
    };
    let rule_fields = ["messages", "flows", "permission", "key_exprs"];
    assert_eq!(
        without_robot(entries(&shown, "rules", &rule_fields), "\"robot-all\""),
        entries(&generated, "rules", &rule_fields)
    );
    let subject_fields = ["cert_common_names", "usernames"];
    assert_eq!(
        without_robot(entries(&shown, "subjects", &subject_fields), "\"robot\""),
        entries(&generated, "subjects", &subject_fields)
    );
    assert_eq!(
        without_robot(entries(&shown, "policies", &["rules"]), "[\"robot\"]"),
        entries(&generated, "policies", &["rules"])
    );
}
