//! Who may do what over Zenoh (docs/security.md): the access-control block the robot's session
//! enforces, generated from the role table; the robot's view of each connection's role; which
//! commands a supervisor may send; and the counters of refused and unauthenticated attempts.
//!
//! Zenoh drops what its ACL denies before the application sees it, silently at the sender. What
//! the robot does see (a command without a matching attachment, a supervisor asking for motion,
//! a certificate that names no role) is counted here, shown in status and raised as events.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use asha_protocol::KeySpace;
use asha_protocol::operator_to_robot::Command;
use asha_protocol::robot_to_operator::SecurityStatus;
use serde_json::{Value, json};
use zenoh::Wait as _;
use zenoh::sample::SampleKind;

use super::settings::{AccessControl, ZenohRole};

/// One ACL rule: `id`, the message types, the flow, and the key expressions it allows.
fn rule(id: &str, messages: &[&str], flow: &str, keys: &[String]) -> Value {
    json!({
        "id": id,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": keys,
    })
}

/// The rules a role gets, by rule id (see [`access_control_json`]).
fn role_rules(role: ZenohRole) -> &'static [&'static str] {
    match role {
        ZenohRole::Operator => &[
            "robot-sub",
            "server-alive",
            "robot-data",
            "replies",
            "queryable-decl",
            "operator-put",
            "operator-sub-decl",
            "operator-token",
            "operator-command",
            "status-query",
            "config-query",
            "alive-watch",
        ],
        ZenohRole::Supervisor => &[
            "robot-sub",
            "server-alive",
            "robot-data",
            "replies",
            "queryable-decl",
            "supervisor-command",
            "status-query",
            "config-query",
            "alive-watch",
        ],
        ZenohRole::Viewer => &[
            "robot-sub",
            "server-alive",
            "robot-data",
            "replies",
            "queryable-decl",
            "status-query",
        ],
    }
}

/// The `access_control` block for the robot `keys` (Zenoh 1.10 schema, default deny):
///
/// * operator: put `operator/**`, its liveliness token `alive/operator/*`, query `command`;
/// * supervisor: query `supervisor_command` only (e-stop, release, torque, recording; the robot
///   checks the command again);
/// * viewer: subscribe to `robot/**` and query `status` only;
/// * every role: subscribe to `robot/**`, see the server's liveliness token, get the robot's
///   samples and replies (egress), and query `status`; operators and supervisors also `config`
///   and every liveliness token (who is online).
pub fn access_control_json(keys: &KeySpace, access_control: &AccessControl) -> Value {
    let root = format!("{}/{}", asha_protocol::key::ROOT, keys.robot().as_str());
    let key = |suffix: &str| vec![format!("{root}/{suffix}")];
    let rules = vec![
        rule(
            "robot-sub",
            &["declare_subscriber"],
            "ingress",
            &key("robot/**"),
        ),
        rule(
            "server-alive",
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            &key("alive/server"),
        ),
        rule("robot-data", &["put", "delete"], "egress", &key("robot/**")),
        rule(
            "replies",
            &["reply", "liveliness_token"],
            "egress",
            &[format!("{root}/query/**"), format!("{root}/alive/**")],
        ),
        rule("operator-put", &["put"], "ingress", &key("operator/**")),
        // The robot's subscriber declaration reaches the operator: a declared publisher sends
        // only where it knows a subscriber (writer-side filtering).
        rule(
            "operator-sub-decl",
            &["declare_subscriber"],
            "egress",
            &key("operator/**"),
        ),
        rule(
            "queryable-decl",
            &["declare_queryable"],
            "egress",
            &key("query/**"),
        ),
        rule(
            "operator-token",
            &["liveliness_token"],
            "ingress",
            &key("alive/operator/*"),
        ),
        rule(
            "operator-command",
            &["query"],
            "ingress",
            &key("query/command"),
        ),
        rule(
            "supervisor-command",
            &["query"],
            "ingress",
            &key("query/supervisor_command"),
        ),
        rule("status-query", &["query"], "ingress", &key("query/status")),
        rule("config-query", &["query"], "ingress", &key("query/config")),
        rule(
            "alive-watch",
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            &key("alive/**"),
        ),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for (index, subject) in access_control.subjects.iter().enumerate() {
        let id = format!("{}-{index}", subject.role.as_str());
        let mut entry = serde_json::Map::new();
        entry.insert("id".into(), json!(id));
        if !subject.cert_common_names.is_empty() {
            entry.insert("cert_common_names".into(), json!(subject.cert_common_names));
        }
        if !subject.usernames.is_empty() {
            entry.insert("usernames".into(), json!(subject.usernames));
        }
        subjects.push(Value::Object(entry));
        policies.push(json!({
            "id": format!("{id}-policy"),
            "subjects": [id],
            "rules": role_rules(subject.role),
        }));
    }
    json!({
        "enabled": access_control.enabled,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Whether a supervisor (on `query/supervisor_command`) may send `command`: stopping, releasing
/// the e-stop, torque, recording, keyframes and releasing the pilot's control; never motion
/// (`set_mode`), `take_control` or `calibrate`.
pub fn supervisor_may(command: &Command) -> bool {
    matches!(
        command,
        Command::EStop
            | Command::Release
            | Command::TorqueOn
            | Command::TorqueOff
            | Command::StartRecording { .. }
            | Command::StopRecording
            | Command::ReleaseControl
            | Command::RequestKeyframe { .. }
    )
}

/// Counters of the robot's connections and of the attempts it refused, readable from any
/// thread (the telemetry thread turns them into [`SecurityStatus`] and events).
#[derive(Debug, Default)]
pub struct SecurityCounters {
    access_control: AtomicBool,
    by_role: [AtomicU64; 3],
    unidentified: AtomicU64,
    /// Connections whose certificate names no role.
    pub unknown_identities: AtomicU64,
    /// Commands refused for want of a matching attachment or a live liveliness token.
    pub unauthenticated_commands: AtomicU64,
    /// Commands the sender's role may not send.
    pub forbidden_commands: AtomicU64,
}

fn role_index(role: ZenohRole) -> usize {
    match role {
        ZenohRole::Operator => 0,
        ZenohRole::Supervisor => 1,
        ZenohRole::Viewer => 2,
    }
}

impl SecurityCounters {
    /// Records whether access control is on.
    pub fn set_access_control(&self, on: bool) {
        self.access_control.store(on, Ordering::Relaxed);
    }

    fn gauge(&self, role: Option<ZenohRole>) -> &AtomicU64 {
        match role {
            Some(role) => &self.by_role[role_index(role)],
            None => &self.unidentified,
        }
    }

    /// A connection of `role` (`None`: no role) opened.
    pub fn connected(&self, role: Option<ZenohRole>) {
        self.gauge(role).fetch_add(1, Ordering::Relaxed);
    }

    /// A connection of `role` closed.
    pub fn disconnected(&self, role: Option<ZenohRole>) {
        let _ = self
            .gauge(role)
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1));
    }

    /// The status section.
    pub fn snapshot(&self) -> SecurityStatus {
        let load = |counter: &AtomicU64| counter.load(Ordering::Relaxed);
        SecurityStatus {
            access_control: self.access_control.load(Ordering::Relaxed),
            operators: load(&self.by_role[0]),
            supervisors: load(&self.by_role[1]),
            viewers: load(&self.by_role[2]),
            unidentified: load(&self.unidentified),
            unknown_identities: load(&self.unknown_identities),
            unauthenticated_commands: load(&self.unauthenticated_commands),
            forbidden_commands: load(&self.forbidden_commands),
        }
    }
}

/// Keeps [`SecurityCounters`] up to date with the session's connections: each transport's mTLS
/// certificate common name (authenticated by the handshake) is looked up in the role table.
/// Without access control every connection counts as unidentified.
pub async fn watch_connections(
    session: &zenoh::Session,
    access_control: Option<AccessControl>,
    counters: Arc<SecurityCounters>,
) -> anyhow::Result<()> {
    let links_of = session.clone();
    let roles: Mutex<HashMap<zenoh::session::ZenohId, Option<ZenohRole>>> =
        Mutex::new(HashMap::new());
    session
        .info()
        .transport_events_listener()
        .history(true)
        .callback(move |event| {
            let transport = event.transport().clone();
            let zid = *transport.zid();
            let mut roles = roles
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            match event.kind() {
                SampleKind::Put => {
                    let common_name = links_of
                        .info()
                        .links()
                        .transport(transport)
                        .wait()
                        .find_map(|link| link.auth_identifier().map(str::to_owned));
                    let role = match (&access_control, &common_name) {
                        (Some(access_control), Some(cn)) if access_control.enabled => {
                            let role = access_control.role_of_common_name(cn);
                            if role.is_none() {
                                counters.unknown_identities.fetch_add(1, Ordering::Relaxed);
                            }
                            role
                        }
                        _ => None,
                    };
                    tracing::info!(
                        %zid,
                        common_name = common_name.as_deref().unwrap_or("-"),
                        role = role.map_or("-", ZenohRole::as_str),
                        "zenoh connection opened"
                    );
                    if let Some(previous) = roles.insert(zid, role) {
                        counters.disconnected(previous);
                    }
                    counters.connected(role);
                }
                SampleKind::Delete => {
                    if let Some(role) = roles.remove(&zid) {
                        tracing::info!(%zid, "zenoh connection closed");
                        counters.disconnected(role);
                    }
                }
            }
        })
        .background()
        .await
        .map_err(|error| anyhow::anyhow!("transport events listener: {error}"))
}

#[cfg(test)]
mod tests;
