//! Tests of config parsing and validation.

use std::path::Path;

use super::*;

const PATH: &str = "/etc/asha/operator.toml";

fn resolve(text: &str, overrides: &Overrides) -> Result<OperatorConfig, ConfigError> {
    RawConfig::parse(text, Path::new(PATH))?.resolve(Path::new(PATH), overrides, None)
}

fn check_invalid(from: &str, to: &str, expected: expect_test::Expect) {
    assert!(
        DEFAULT_TOML.contains(from),
        "{from:?} is not in the default config"
    );
    let text = DEFAULT_TOML.replacen(from, to, 1);
    let error = resolve(&text, &Overrides::default()).unwrap_err();
    expected.assert_eq(&error.to_string());
}

#[test]
fn default_config_resolves() {
    let config = resolve(DEFAULT_TOML, &Overrides::default()).unwrap();
    assert_eq!(config.robot.as_str(), "asha-1");
    assert_eq!(config.client.as_str(), "station-1");
    assert_eq!(config.zenoh.connect, ["tcp/127.0.0.1:7447"]);
    assert_eq!(config.sources, Sources::all(SourceKind::Scripted));
    assert_eq!(config.script, ScriptKind::Demo);
    assert!(config.tui);
    assert!(config.zenoh.credentials.is_none());
    assert_eq!(config.bridge.haptics_to, None);
}

#[test]
fn overrides_replace_file_values() {
    let overrides = Overrides {
        robot: Some("r2".into()),
        connect: vec!["tcp/127.0.0.1:9000".into()],
        source_all: Some(SourceKind::Bridge),
        script: Some(ScriptKind::Wave),
        no_tui: true,
        ..Overrides::default()
    };
    let config = resolve(DEFAULT_TOML, &overrides).unwrap();
    assert_eq!(config.robot.as_str(), "r2");
    assert_eq!(config.zenoh.connect, ["tcp/127.0.0.1:9000"]);
    assert_eq!(config.sources, Sources::all(SourceKind::Bridge));
    assert_eq!(config.script, ScriptKind::Wave);
    assert!(!config.tui);
}

#[test]
fn bad_robot_id_names_key_and_file() {
    check_invalid(
        r#"id = "asha-1""#,
        r#"id = "a/b""#,
        expect_test::expect![[
            r#"config file /etc/asha/operator.toml: key robot.id: robot id "a/b" is not an identifier (1-64 characters of A-Z a-z 0-9 _ -)"#
        ]],
    );
}

#[test]
fn bad_endpoint_is_refused() {
    check_invalid(
        r#"connect = ["tcp/127.0.0.1:7447"]"#,
        r#"connect = ["http://robot"]"#,
        expect_test::expect![[
            r#"config file /etc/asha/operator.toml: key zenoh.connect: endpoint "http://robot": protocol "http:" is not one of tcp, udp, tls, quic, unixsock-stream"#
        ]],
    );
}

#[test]
fn empty_endpoints_are_refused() {
    check_invalid(
        r#"connect = ["tcp/127.0.0.1:7447"]"#,
        "connect = []",
        expect_test::expect![
            "config file /etc/asha/operator.toml: key zenoh.connect: at least one endpoint is needed"
        ],
    );
}

#[test]
fn user_without_password_is_refused() {
    check_invalid(
        r#"user = """#,
        r#"user = "operator""#,
        expect_test::expect![
            "config file /etc/asha/operator.toml: key zenoh.password_file: user is set but no password (set zenoh.password_file or ASHA_ZENOH_PASSWORD)"
        ],
    );
}

#[test]
fn password_from_environment_is_used() {
    let text = DEFAULT_TOML.replacen(r#"user = """#, r#"user = "operator""#, 1);
    let config = RawConfig::parse(&text, Path::new(PATH))
        .unwrap()
        .resolve(
            Path::new(PATH),
            &Overrides::default(),
            Some("secret".into()),
        )
        .unwrap();
    let credentials = config.zenoh.credentials.unwrap();
    assert_eq!(
        (credentials.user.as_str(), credentials.password.as_str()),
        ("operator", "secret")
    );
    assert!(!format!("{credentials:?}").contains("secret"));
}

#[test]
fn bad_haptic_curve_is_refused() {
    check_invalid(
        "saturation_g = 800.0",
        "saturation_g = 10.0",
        expect_test::expect![
            "config file /etc/asha/operator.toml: key haptics: deadband 20 g and saturation 10 g must satisfy 0 <= deadband < saturation <= 5000"
        ],
    );
}

#[test]
fn unknown_script_is_refused() {
    check_invalid(
        r#"kind = "demo""#,
        r#"kind = "dance""#,
        expect_test::expect![[
            r#"config file /etc/asha/operator.toml: key script.kind: unknown script "dance" (expected wave, reach, grasp, drive or demo)"#
        ]],
    );
}

#[test]
fn replay_source_needs_a_file() {
    check_invalid(
        r#"face = "scripted""#,
        r#"face = "replay""#,
        expect_test::expect![
            "config file /etc/asha/operator.toml: key replay.file: a stream comes from replay but no file is set"
        ],
    );
}

#[test]
fn unknown_keys_and_bad_types_name_the_key() {
    let text = DEFAULT_TOML.replacen("[tui]", "[tui]\ncolour = true", 1);
    let error = resolve(&text, &Overrides::default())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("/etc/asha/operator.toml") && error.contains("colour"),
        "{error}"
    );
    let text = DEFAULT_TOML.replacen("lost_after_ms = 500", "lost_after_ms = \"soon\"", 1);
    let error = resolve(&text, &Overrides::default())
        .unwrap_err()
        .to_string();
    assert!(error.contains("lost_after_ms"), "{error}");
}

#[test]
fn relative_paths_resolve_against_the_config_directory() {
    let text = DEFAULT_TOML.replacen(r#"record = """#, r#"record = "rec.jsonl""#, 1);
    let config = resolve(&text, &Overrides::default()).unwrap();
    assert_eq!(
        config.bridge.record.as_deref(),
        Some(Path::new("/etc/asha/rec.jsonl"))
    );
}

#[test]
fn missing_file_is_a_read_error() {
    let error = load(
        Path::new("/nonexistent/operator.toml"),
        &Overrides::default(),
    )
    .unwrap_err();
    assert!(matches!(error, ConfigError::Read { .. }), "{error}");
}

#[test]
fn per_stream_sources_apply_after_source_all() {
    let overrides = Overrides {
        source_all: Some(SourceKind::Bridge),
        source: vec![
            ("pedals".into(), SourceKind::Gamepad),
            ("face".into(), SourceKind::Off),
        ],
        ..Overrides::default()
    };
    let config = resolve(DEFAULT_TOML, &overrides).unwrap();
    assert_eq!(config.sources.trackers, SourceKind::Bridge);
    assert_eq!(config.sources.pedals, SourceKind::Gamepad);
    assert_eq!(config.sources.face, SourceKind::Off);
}

#[test]
fn source_all_gamepad_means_pedals_only() {
    let overrides = Overrides {
        source_all: Some(SourceKind::Gamepad),
        ..Overrides::default()
    };
    let config = resolve(DEFAULT_TOML, &overrides).unwrap();
    assert_eq!(config.sources.pedals, SourceKind::Gamepad);
    assert_eq!(config.sources.trackers, SourceKind::Off);
}

#[test]
fn trackers_from_a_gamepad_are_refused() {
    check_invalid(
        r#"trackers = "scripted""#,
        r#"trackers = "gamepad""#,
        expect_test::expect![
            "config file /etc/asha/operator.toml: key sources: stream trackers cannot come from a gamepad (only pedals can)"
        ],
    );
}

#[test]
fn unknown_stream_in_source_flag_is_refused() {
    let overrides = Overrides {
        source: vec![("tail".into(), SourceKind::Off)],
        ..Overrides::default()
    };
    let error = resolve(DEFAULT_TOML, &overrides).unwrap_err();
    assert!(
        error
            .to_string()
            .contains(r#"--source names no stream "tail""#),
        "{error}"
    );
}

#[test]
fn a_bad_flag_is_named_as_typed_not_as_a_config_key() {
    let check = |overrides: Overrides, expected: &str| {
        let error = resolve(DEFAULT_TOML, &overrides).unwrap_err().to_string();
        assert!(error.starts_with(expected), "{error}");
        assert!(!error.contains("config file"), "{error}");
    };
    check(
        Overrides {
            robot: Some("a/b".into()),
            ..Overrides::default()
        },
        r#"--robot "a/b": robot id "a/b" is not an identifier"#,
    );
    check(
        Overrides {
            client_id: Some("x y".into()),
            ..Overrides::default()
        },
        r#"--client-id "x y": "#,
    );
    check(
        Overrides {
            connect: vec!["http://robot".into()],
            ..Overrides::default()
        },
        r#"--connect "http://robot": "#,
    );
    check(
        Overrides {
            bridge_listen: Some("nowhere".into()),
            ..Overrides::default()
        },
        r#"--bridge-listen "nowhere": "#,
    );
}

#[test]
fn the_built_in_config_is_the_shipped_file() {
    let config = load_builtin(&Overrides::default()).unwrap();
    let shipped = load(
        Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/operator.toml"
        )),
        &Overrides::default(),
    )
    .unwrap();
    assert_eq!(config.robot.as_str(), "asha-1");
    assert_eq!(config.zenoh, shipped.zenoh);
    assert_eq!(config.sources, shipped.sources);
}

#[test]
fn the_audio_jitter_buffer_is_configured_and_checked() {
    let config = resolve(DEFAULT_TOML, &Overrides::default()).unwrap();
    assert_eq!(config.audio, AudioSettings::default());
    // An older file without [audio] gets the defaults.
    let start = DEFAULT_TOML.find("[audio]").unwrap();
    let without = &DEFAULT_TOML[..start];
    assert_eq!(
        resolve(without, &Overrides::default()).unwrap().audio,
        AudioSettings::default()
    );
    let deeper = DEFAULT_TOML
        .replacen("jitter_depth_packets = 1", "jitter_depth_packets = 3", 1)
        .replacen("jitter_max_packets = 6", "jitter_max_packets = 10", 1);
    let audio = resolve(&deeper, &Overrides::default()).unwrap().audio;
    assert_eq!(
        (audio.jitter_depth_packets, audio.jitter_max_packets),
        (3, 10)
    );
    check_invalid(
        "jitter_depth_packets = 1",
        "jitter_depth_packets = 0",
        expect_test::expect![
            "config file /etc/asha/operator.toml: key audio.jitter_depth_packets: 0 is not in 1..=25"
        ],
    );
    check_invalid(
        "jitter_max_packets = 6",
        "jitter_max_packets = 0",
        expect_test::expect![
            "config file /etc/asha/operator.toml: key audio.jitter_max_packets: 0 is not in audio.jitter_depth_packets..=50"
        ],
    );
    check_invalid(
        "jitter_trim_window_packets = 100",
        "jitter_trim_window_packets = 3",
        expect_test::expect![
            "config file /etc/asha/operator.toml: key audio.jitter_trim_window_packets: 3 is not 0 (never trim) or in 5..=3000"
        ],
    );
    let off = DEFAULT_TOML.replacen(
        "jitter_trim_window_packets = 100",
        "jitter_trim_window_packets = 0",
        1,
    );
    let audio = resolve(&off, &Overrides::default()).unwrap().audio;
    assert_eq!(audio.jitter_trim_window_packets, 0);
}
