//! `asha-server demo`: the whole system on one machine, with no hardware and no arguments.
//!
//! It runs the Open Arms robot on the in-process emulators (every bus and Maestro emulated,
//! a virtual object between the fingers so the pads feel a grasp), and an operator station from
//! `asha-operator` playing the built-in scripted operator (reach, wave, grasp, drive) over Zenoh
//! on loopback, exactly as a remote station would.

use std::time::Duration;

use anyhow::Context as _;
use asha_operator::config::{Overrides, RawConfig, SourceKind};
use asha_operator::script::ScriptKind;
use asha_operator::station::{self, RunOptions};

use crate::app::RobotServer;
use crate::app::shutdown::Shutdown;
use crate::config::robot::RobotConfig;
use crate::dashboard::settings::{DashboardSettings, Role, TokenHash, generate_token};
use crate::devices::open::BusFaults;
use crate::devices::robot::StopReport;
use crate::sim::world::VirtualObject;
use crate::tools::gen_certs::Login;

/// Demo options.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Zenoh endpoint the robot listens on.
    pub listen: String,
    /// TLS (mTLS), usrpwd and access control on (`--secure`).
    pub secure: Option<SecureOptions>,
    /// Stop after this long (otherwise on Ctrl-C or SIGTERM).
    pub duration: Option<Duration>,
    /// Which scripted motion the operator plays.
    pub script: ScriptKind,
    /// Run the robot only (an external operator drives it).
    pub no_operator: bool,
    /// Run without the camera.
    pub no_media: bool,
    /// Where the dashboard listens (default 127.0.0.1:8080, or the next free port).
    pub dashboard_listen: Option<std::net::SocketAddr>,
    /// Serve the live Foxglove view here (`[foxglove]`; off by default).
    pub foxglove_listen: Option<std::net::SocketAddr>,
    /// Where `start_recording` writes (default: `[record] dir` of the built-in robot.toml).
    pub record_dir: Option<std::path::PathBuf>,
    /// Faults injected into the emulated buses (none by default).
    pub bus_faults: BusFaults,
    /// Joints (single-servo, from `config/hardware.toml`) whose servo dies once the robot runs.
    pub dead_servos: Vec<String>,
}

/// `demo --secure`.
#[derive(Debug, Clone, Default)]
pub struct SecureOptions {
    /// Where the secrets go (default: a fresh temporary directory).
    pub secrets_dir: Option<std::path::PathBuf>,
}

/// A fresh private directory under the system's temporary directory.
fn fresh_secrets_dir() -> anyhow::Result<std::path::PathBuf> {
    let mut bytes = [0u8; 6];
    getrandom::getrandom(&mut bytes).context("reading the OS random generator")?;
    let suffix: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let dir = std::env::temp_dir().join(format!("asha-secrets-{suffix}"));
    let mut builder = std::fs::DirBuilder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt as _;
        builder.mode(0o700);
    }
    builder
        .create(&dir)
        .with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// The secrets of a secure demo: where they are and the operator's login.
struct Secrets {
    dir: std::path::PathBuf,
    operator: Login,
    /// Where the built-in station connects: the `quic/` twin of a `tls/` endpoint.
    station_endpoint: String,
}

/// The endpoint the built-in station uses on a secure robot listening on `listen`: for
/// `tls/ADDR`, `quic/ADDR`, which the robot then also listens on. Zenoh 1.10's `tls/` link
/// reads and writes one rustls connection from two tasks at once (eclipse-zenoh/zenoh#2557):
/// under the demo's two-way load (video down, trackers up) the link fails with "handshake not
/// complete" every few seconds and the station flaps between lost and rejoined. The `quic/`
/// link (quinn) has separate send and receive streams and carries the same mTLS, logins and
/// access control (docs/security.md §1.3).
fn station_endpoint(listen: &str) -> String {
    match listen.strip_prefix("tls/") {
        Some(address) => format!("quic/{address}"),
        None => listen.to_owned(),
    }
}

/// Issues the CA, certificates and logins into the secrets directory and turns `config`'s
/// Zenoh session into a TLS (mTLS) router with usrpwd and access control by role.
fn secure_robot(options: &SecureOptions, config: &mut RobotConfig) -> anyhow::Result<Secrets> {
    use crate::tools::gen_certs::{self, cert_path, key_path};
    use crate::transport::settings::{AccessControl, TlsSettings, ZenohMode};
    if !config
        .zenoh
        .listen
        .iter()
        .all(|endpoint| crate::config::is_tls_link(endpoint))
    {
        anyhow::bail!(
            "--secure listens on tls/ or quic/ endpoints only (e.g. --listen tls/127.0.0.1:7448)"
        );
    }
    let dir = match &options.secrets_dir {
        Some(dir) => dir.clone(),
        None => fresh_secrets_dir()?,
    };
    let issued = gen_certs::issue(&[])?;
    gen_certs::write_certs(&dir, &issued)?;
    let logins = gen_certs::generate_logins()?;
    let (_, users) = gen_certs::write_logins(&dir, &logins)?;
    config.zenoh.mode = ZenohMode::Router;
    config.zenoh.tls = Some(TlsSettings {
        root_ca_certificate: cert_path(&dir, "ca"),
        listen_certificate: Some(cert_path(&dir, "server")),
        listen_private_key: Some(key_path(&dir, "server")),
        connect_certificate: None,
        connect_private_key: None,
        enable_mtls: true,
    });
    config.zenoh.users_file = Some(users);
    let station_endpoint = station_endpoint(
        config
            .zenoh
            .listen
            .first()
            .context("--secure needs an endpoint to listen on")?,
    );
    if !config.zenoh.listen.contains(&station_endpoint) {
        config.zenoh.listen.push(station_endpoint.clone());
    }
    config.zenoh.access_control = Some(AccessControl::by_role_name());
    let operator = logins
        .get("operator")
        .cloned()
        .context("no operator login was generated")?;
    Ok(Secrets {
        dir,
        operator,
        station_endpoint,
    })
}

/// The demo dashboard's default address.
pub const DEMO_DASHBOARD: std::net::SocketAddr =
    std::net::SocketAddr::new(std::net::IpAddr::V4(std::net::Ipv4Addr::LOCALHOST), 8080);

/// A dashboard with a fresh viewer and supervisor token (returned in the clear, to print).
fn demo_dashboard(
    listen: Option<std::net::SocketAddr>,
) -> anyhow::Result<(DashboardSettings, String, String)> {
    let mut settings = DashboardSettings::new(listen.unwrap_or(DEMO_DASHBOARD));
    if listen.is_none() {
        settings.fallback_ports = 20;
    }
    let viewer = generate_token().context("generating the dashboard tokens")?;
    let supervisor = generate_token().context("generating the dashboard tokens")?;
    for (role, token) in [(Role::Viewer, &viewer), (Role::Supervisor, &supervisor)] {
        let hash = TokenHash::new(token).context("hashing the dashboard tokens")?;
        settings.tokens.push((role, hash));
    }
    Ok((settings, viewer, supervisor))
}

/// Where the demo tells the user things: stdout of the binary.
pub type Announce<'a> = &'a mut dyn std::io::Write;

/// Where the `asha-operator` binary of this build is, for the banner.
fn operator_whereabouts() -> String {
    let sibling = std::env::current_exe()
        .ok()
        .map(|exe| exe.with_file_name("asha-operator"))
        .filter(|path| path.exists());
    match sibling {
        Some(path) => format!(
            "asha-operator is {} (`cargo install --path operator-client` puts it on PATH)",
            path.display()
        ),
        None => "build asha-operator first: cargo build --release -p asha-operator".to_owned(),
    }
}

/// Runs the demo until the duration elapses or a shutdown signal arrives.
pub async fn run(options: DemoOptions, out: Announce<'_>) -> anyhow::Result<()> {
    let mut config = RobotConfig::builtin_demo().context("built-in demo configuration")?;
    config.zenoh.listen = vec![options.listen.clone()];
    config.zenoh.connect.clear();
    let secrets = match &options.secure {
        Some(secure) => Some(secure_robot(secure, &mut config)?),
        None => None,
    };
    if options.no_media {
        config.media.cameras.clear();
        config.grasp = None;
    }
    #[cfg(feature = "record")]
    if let Some(dir) = &options.record_dir {
        config.record.dir = dir.clone();
    }
    let dead_servos: Vec<(String, u8)> = options
        .dead_servos
        .iter()
        .map(|name| {
            config
                .hardware
                .joints
                .iter()
                .find(|joint| &joint.name == name)
                .map(|joint| (joint.servo.bus.clone(), joint.servo.spec.id.get()))
                .with_context(|| {
                    format!("--dead-servo {name}: not a single-servo joint of hardware.toml")
                })
        })
        .collect::<anyhow::Result<_>>()?;
    let (dashboard, viewer_token, supervisor_token) = demo_dashboard(options.dashboard_listen)?;
    config.dashboard = Some(dashboard);
    if let Some(listen) = options.foxglove_listen {
        config.foxglove = Some(crate::foxglove::FoxgloveSettings::new(listen));
    }
    let robot_id = config.robot_id.as_str().to_owned();
    let n_joints = config.law.joints.len();
    let n_buses = config.hardware.buses.len();
    let n_boards = config.hardware.maestros.len();
    let cameras: Vec<crate::media::CameraSettings> = config.media.cameras.clone();
    let shutdown = Shutdown::new();
    shutdown.cancel_on_signals();
    let server = RobotServer::start(config, shutdown.clone())
        .await
        .context("starting the robot")?;
    if let Some(emulation) = &server.emulation {
        if options.bus_faults.any() {
            emulation.inject_bus_faults(&options.bus_faults);
            writeln!(
                out,
                "asha demo: bus fault injection on: {} of replies dropped, {} of reply bytes corrupted",
                options.bus_faults.drop_reply, options.bus_faults.corrupt_byte
            )?;
        }
        for ((bus, id), name) in dead_servos.iter().zip(&options.dead_servos) {
            if emulation.kill_servo(bus, *id) {
                writeln!(out, "asha demo: servo {id} on bus {bus} ({name}) is dead")?;
            }
        }
    }
    if let Some(world) = server.emulation.as_ref().map(|emulation| emulation.world()) {
        // A ball between the fingers: contact once a finger flexes past 0.6 rad.
        world.set_object(Some(VirtualObject {
            contact_rad: 0.6,
            full_scale_rad: 0.5,
        }));
    }
    writeln!(
        out,
        "asha demo: robot {robot_id} ({n_joints} joints) on {n_buses} emulated Feetech buses and {n_boards} emulated Maestro boards"
    )?;
    writeln!(
        out,
        "asha demo: zenoh listening on {}; keys under asha/{robot_id}/ (docs/protocol.md)",
        options.listen
    )?;
    if let Some(secrets) = &secrets {
        writeln!(
            out,
            "asha demo: secure: TLS with client certificates (mTLS), usrpwd and access control by role on {}",
            options.listen
        )?;
        if secrets.station_endpoint != options.listen {
            writeln!(
                out,
                "asha demo: secure: the same on {} (QUIC; what the built-in station uses: Zenoh's tls/ link drops under two-way load, docs/security.md §1.3)",
                secrets.station_endpoint
            )?;
        }
        writeln!(
            out,
            "asha demo: secrets in {} (ca.pem; operator, supervisor, viewer: <role>.pem, <role>-key.pem; credentials.json); docs/security.md",
            secrets.dir.display()
        )?;
    }
    for camera in &cameras {
        let (view_w, view_h) = camera.left_view();
        writeln!(
            out,
            "asha demo: camera {name} ({w}x{h} {layout:?}, {fps} fps, {source:?}): H.264 on asha/{robot_id}/robot/video/{name}, depth on asha/{robot_id}/robot/depth/{name} ({dw}x{dh} mm, {dhz} Hz), JPEG preview on asha/{robot_id}/robot/preview/{name} ({dw}x{dh}, {phz} Hz)",
            name = camera.name,
            w = camera.width,
            h = camera.height,
            layout = camera.layout,
            fps = camera.fps,
            source = camera.source,
            dw = view_w / 2,
            dh = view_h / 2,
            dhz = camera.depth_hz,
            phz = camera.preview_hz,
        )?;
    }
    if let Some(dashboard) = &server.dashboard {
        writeln!(
            out,
            "asha demo: dashboard (docs/dashboard.md), open in a browser:"
        )?;
        writeln!(out, "{}", dashboard.url())?;
        writeln!(out, "asha demo: dashboard viewer token: {viewer_token}")?;
        writeln!(
            out,
            "asha demo: dashboard supervisor token: {supervisor_token}"
        )?;
    }
    #[cfg(feature = "foxglove")]
    if let Some(view) = &server.foxglove {
        writeln!(
            out,
            "asha demo: Foxglove live view (docs/recording.md, layout docs/foxglove-layout.json): ws://{}",
            view.local_addr()
        )?;
    }
    #[cfg(feature = "media")]
    if server.audio_stats().is_some() {
        writeln!(
            out,
            "asha demo: audio streams: robot/audio (robot microphone, Opus 48 kHz mono 20 ms; the demo sends silence) and operator/audio (the pilot's voice: played, and it moves the jaw and lips through lip sync)"
        )?;
    }

    let operator = if options.no_operator {
        writeln!(
            out,
            "asha demo: no built-in operator; connect one with: asha-operator run --connect {}",
            options.listen
        )?;
        writeln!(out, "asha demo: {}", operator_whereabouts())?;
        None
    } else {
        let path = std::path::Path::new("<builtin>/operator.toml");
        let overrides = Overrides {
            robot: Some(robot_id.clone()),
            // A secure demo's tls/ endpoint is set below with the station's TLS settings (the
            // built-in file has none, and a tls/ endpoint without them is refused).
            connect: vec![if secrets.is_some() {
                "tcp/127.0.0.1:7447".to_owned()
            } else {
                options.listen.clone()
            }],
            source_all: Some(SourceKind::Scripted),
            script: Some(options.script),
            client_id: Some("demo-operator".to_owned()),
            no_tui: true,
            ..Overrides::default()
        };
        let mut operator_config = RawConfig::parse(asha_operator::config::DEFAULT_TOML, path)
            .and_then(|raw| raw.resolve(path, &overrides, None))
            .context("built-in operator configuration")?;
        if let Some(secrets) = &secrets {
            use crate::tools::gen_certs::{cert_path, key_path};
            operator_config.zenoh.connect = vec![secrets.station_endpoint.clone()];
            // The station stays a peer that listens nowhere, with scouting and gossip off, so it
            // has no links the robot's access control does not see. (As a Zenoh `client`, its
            // declared publishers delivered nothing under access control: docs/security.md.)
            operator_config.zenoh.tls = Some(asha_operator::config::TlsSettings {
                root_ca_certificate: cert_path(&secrets.dir, "ca"),
                client: Some((
                    cert_path(&secrets.dir, "operator"),
                    key_path(&secrets.dir, "operator"),
                )),
            });
            operator_config.zenoh.credentials = Some(asha_operator::config::Credentials {
                user: secrets.operator.user.clone(),
                password: secrets.operator.password.clone(),
            });
        }
        writeln!(
            out,
            "asha demo: scripted operator `demo-operator` playing `{}`",
            options.script.name()
        )?;
        let token = shutdown.child_token();
        let station = tokio::spawn(station::run(
            operator_config,
            RunOptions {
                duration: options.duration,
                shutdown: token.clone(),
                media_report: None,
            },
        ));
        Some((station, token))
    };
    writeln!(
        out,
        "asha demo: running; Ctrl-C stops (the arms park, then torque goes off; a second Ctrl-C skips the park)"
    )?;
    out.flush()?;

    match options.duration {
        Some(duration) => {
            tokio::select! {
                () = tokio::time::sleep(duration) => {},
                () = shutdown.requested() => {},
            }
        }
        None => shutdown.requested().await,
    }
    if let Some((station, token)) = operator {
        // The station goes first and releases control cleanly before the robot goes down.
        token.cancel();
        let _ = tokio::time::timeout(Duration::from_secs(2), station).await;
    }
    let reports = server.shutdown();
    for report in &reports {
        writeln!(out, "asha demo: {report}")?;
    }
    if reports.iter().all(StopReport::is_safe) {
        writeln!(
            out,
            "asha demo: stopped; every device confirmed torque off or pulses off"
        )?;
    } else {
        writeln!(
            out,
            "asha demo: stopped; NOT every device confirmed it is safe (see above)"
        )?;
    }
    Ok(())
}
