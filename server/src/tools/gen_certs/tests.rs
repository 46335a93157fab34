//! Tests of gen-certs: the issued files, their modes and the logins.

use super::*;

#[test]
fn issues_a_ca_a_server_and_a_client_per_role() {
    let issued = issue(&["robot.local".to_owned()]).unwrap();
    assert!(issued.ca.starts_with("-----BEGIN CERTIFICATE-----"));
    assert!(issued.server.key.contains("PRIVATE KEY"));
    let roles: Vec<&str> = issued
        .clients
        .iter()
        .map(|(role, _)| role.as_str())
        .collect();
    assert_eq!(roles, ["operator", "supervisor", "viewer"]);
    let dir = std::env::temp_dir().join(format!("asha-gen-certs-test-{}", std::process::id()));
    let written = write_certs(&dir, &issued).unwrap();
    assert_eq!(written.len(), 1 + 2 * 4);
    for name in [
        "ca.pem",
        "server.pem",
        "server-key.pem",
        "viewer.pem",
        "operator-key.pem",
    ] {
        assert!(dir.join(name).exists(), "{name}");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(dir.join("operator-key.pem"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "keys are private");
    }
    let logins = generate_logins().unwrap();
    let (credentials, users) = write_logins(&dir, &logins).unwrap();
    let read: BTreeMap<String, Login> =
        serde_json::from_str(&std::fs::read_to_string(credentials).unwrap()).unwrap();
    assert_eq!(read, logins);
    assert_eq!(read["viewer"].user, "viewer");
    assert_eq!(read["viewer"].password.len(), 32);
    let dictionary = std::fs::read_to_string(users).unwrap();
    assert!(dictionary.contains(&format!("operator:{}\n", read["operator"].password)));
    let _ = std::fs::remove_dir_all(&dir);
}
