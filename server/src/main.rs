//! `asha-server`: command-line entry point.
//!
//! Run with `cargo run --release -p asha-server -- --help`.
//! Each subcommand lives in the library; this file only parses flags and maps errors to exit codes.

use std::io::Write;

use anyhow::Context;
use asha_server::app::shutdown::Shutdown;
use asha_server::sim;
use clap::{Parser, Subcommand};

/// The asha robot-side teleoperation server.
#[derive(Debug, Parser)]
#[command(name = "asha-server", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a robot from a configuration file (real or emulated buses, per the hardware file).
    Run {
        /// Robot configuration.
        #[arg(long, value_name = "FILE", default_value = "config/robot.toml")]
        config: std::path::PathBuf,
        /// Replace the Zenoh listen endpoints.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Run every bus and Maestro on the in-process emulators.
        #[arg(long)]
        emulate: bool,
    },
    /// Measure operator-publish-to-servo-write latency, loop jitter, CPU and RSS (release build).
    BenchRuntime {
        /// Measurement time, seconds (after a 4 s warm-up).
        #[arg(long, default_value_t = 20.0)]
        duration_s: f64,
        /// The asha-operator binary (default: next to this one).
        #[arg(long, value_name = "FILE")]
        operator: Option<std::path::PathBuf>,
        /// Override `[ik] lookahead_steps` (0 = no look-ahead).
        #[arg(long)]
        lookahead_steps: Option<usize>,
        /// Override `[retarget] follow_operator_elbow` with true.
        #[arg(long)]
        elbow_follow: bool,
        /// Override `[ik] best_effort_orientation_m_per_rad` (1 = the plain pose error).
        #[arg(long, value_name = "M_PER_RAD")]
        best_effort_orientation: Option<f64>,
        /// Run without the demo's camera (and the operator without video).
        #[arg(long)]
        no_media: bool,
        /// Run without the grasp worker (the demo's `[grasp]`, on the camera's depth).
        #[arg(long)]
        no_grasp: bool,
        /// Run without self-collision avoidance (`[ik] collision` off), to compare its cost.
        #[arg(long)]
        no_collision: bool,
        /// Also serve the dashboard to this many WebSocket clients reading at the full rate.
        #[arg(long, default_value_t = 0)]
        dashboard_clients: usize,
        /// Measure again while the robot records itself (video included) and report both.
        #[arg(long)]
        record: bool,
        /// Also record everything into this MCAP file with `asha-server record` beside it.
        #[arg(long, value_name = "FILE.mcap")]
        record_to: Option<std::path::PathBuf>,
    },
    /// Benchmark the camera path in release: capture → H.264 → Zenoh → decoded in a separate
    /// asha-operator process, latency read from the frame stamp; once with media off and once on,
    /// so the control loop's numbers can be compared.
    BenchMedia {
        /// Measurement time of each run, seconds (after a 4 s warm-up).
        #[arg(long, default_value_t = 20.0)]
        duration_s: f64,
        /// The asha-operator binary (default: next to this one).
        #[arg(long, value_name = "FILE")]
        operator: Option<std::path::PathBuf>,
        /// Rounds of (media off, media on), each pair run back to back.
        #[arg(long, default_value_t = 1)]
        rounds: usize,
        /// Pin the control thread to this core (overrides `[control] cpu`; -1: not pinned).
        #[arg(long, allow_hyphen_values = true)]
        control_cpu: Option<i64>,
        /// SCHED_FIFO priority of the control thread (overrides `[control] realtime_priority`;
        /// 0: ordinary scheduling).
        #[arg(long)]
        realtime_priority: Option<u8>,
        /// Cores of the camera threads, comma separated (overrides `[media] cpus`; "none": any).
        #[arg(long)]
        media_cpus: Option<String>,
    },
    /// Measure audio mouth-to-ear latency through the jitter buffer against a separate
    /// asha-operator process (release build).
    #[cfg(feature = "media")]
    BenchAudio {
        /// Measurement time, seconds (after a 4 s warm-up).
        #[arg(long, default_value_t = 20.0)]
        duration_s: f64,
        /// The asha-operator binary (default: next to this one).
        #[arg(long, value_name = "FILE")]
        operator: Option<std::path::PathBuf>,
    },
    /// Run the whole system on this machine: emulated robot plus a scripted operator.
    Demo {
        /// Zenoh endpoint the robot listens on (default tcp/127.0.0.1:7447; with --secure
        /// tls/127.0.0.1:7448, and its quic/ twin on the same address, which the built-in station
        /// uses).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
        /// TLS with client certificates (mTLS), usrpwd and access control on; the scripted
        /// station connects as `operator` (docs/security.md).
        #[arg(long)]
        secure: bool,
        /// With --secure: where to write ca.pem, <role>.pem, <role>-key.pem and
        /// credentials.json (default: a fresh temporary directory; printed).
        #[arg(long, value_name = "DIR", requires = "secure")]
        secrets_dir: Option<std::path::PathBuf>,
        /// Stop after this many seconds.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Scripted motion: wave, reach, grasp, drive or demo.
        #[arg(long, default_value = "demo")]
        script: String,
        /// Robot only: drive it with an external operator.
        #[arg(long)]
        no_operator: bool,
        /// No camera (the demo's `head_stereo` pattern camera is on by default).
        #[arg(long)]
        no_media: bool,
        /// Dashboard address (default 127.0.0.1:8080 or the next free port; port 0: any).
        #[arg(long, value_name = "ADDRESS:PORT")]
        dashboard_listen: Option<std::net::SocketAddr>,
        /// Also serve the live Foxglove view here (port 0: any), as `[foxglove]` would.
        #[arg(long, value_name = "ADDRESS:PORT")]
        foxglove_listen: Option<std::net::SocketAddr>,
        /// Folder for `start_recording` (default: ./recordings).
        #[arg(long, value_name = "DIR")]
        record_dir: Option<std::path::PathBuf>,
        /// Fault injection: probability that an emulated servo's reply is dropped (0-1).
        #[arg(long, value_name = "P", default_value_t = 0.0)]
        bus_drop_replies: f64,
        /// Fault injection: probability that a bit of each reply byte flips (0-1).
        #[arg(long, value_name = "P", default_value_t = 0.0)]
        bus_corrupt_bytes: f64,
        /// Fault injection: the servo of this joint dies once the robot runs (repeatable).
        #[arg(long, value_name = "JOINT")]
        dead_servo: Vec<String>,
    },
    /// Write a private CA, a server certificate (localhost, 127.0.0.1, ::1) and client
    /// certificates per role (operator, supervisor, viewer; CN = role) for Zenoh TLS/mTLS.
    GenCerts {
        /// Directory to write into (created if missing; existing files are replaced).
        #[arg(long, value_name = "DIR")]
        out: std::path::PathBuf,
        /// Another DNS name or IP address the server certificate covers (repeatable).
        #[arg(long, value_name = "NAME")]
        san: Vec<String>,
    },
    /// Make a dashboard token: prints a fresh token and the salted hash to put in robot.toml.
    DashboardToken {
        /// The role it grants: viewer or supervisor.
        #[arg(long, default_value = "viewer")]
        role: String,
    },
    /// Time one control-law step on a 43-joint example robot.
    LawBench {
        /// Number of steps to time.
        #[arg(long, default_value_t = 100_000)]
        steps: u64,
    },
    /// Benchmark the IK solvers on a URDF chain, or generate a targets file (`--generate N`).
    IkBench(asha_server::tools::ik_bench::IkBenchArgs),
    /// Emulate a Feetech servo bus on a pseudo-terminal linked at PATH until SIGTERM.
    SimBus {
        /// Symlink to create (removed on exit).
        #[arg(long, value_name = "PATH")]
        link: std::path::PathBuf,
        /// Servo series of `--ids`: sts, scs or smcl.
        #[arg(long, default_value = "sts")]
        series: String,
        /// Servo IDs, A-B inclusive (with `--hardware`: extra servos beside the configured ones).
        #[arg(long, value_name = "A-B", required_unless_present = "hardware")]
        ids: Option<String>,
        /// Emulate the servos a configured bus has (with `--bus`).
        #[arg(long, value_name = "FILE", requires = "bus")]
        hardware: Option<std::path::PathBuf>,
        /// The configured bus to emulate (with `--hardware`).
        #[arg(long, value_name = "NAME", requires = "hardware")]
        bus: Option<String>,
        /// Bus baud rate: the servos listen only when the client's line speed matches it.
        #[arg(long, default_value_t = 1_000_000)]
        baud: u32,
        /// A servo that never answers (repeatable).
        #[arg(long, value_name = "ID")]
        dead: Vec<u8>,
        /// A second servo answering to ID, so that their replies collide (repeatable).
        #[arg(long, value_name = "ID")]
        duplicate: Vec<u8>,
        /// A servo listening at another baud (repeatable).
        #[arg(long, value_name = "ID=BAUD")]
        servo_baud: Vec<String>,
        /// Error bits a servo reports in every reply, e.g. 3=0x20 for overload (repeatable).
        #[arg(long, value_name = "ID=BITS")]
        error_bits: Vec<String>,
        /// Probability of dropping a reply.
        #[arg(long, default_value_t = 0.0)]
        drop: f64,
        /// Probability of corrupting a reply.
        #[arg(long, default_value_t = 0.0)]
        corrupt: f64,
    },
    /// Emulate a Pololu Mini Maestro 24 command port on a pseudo-terminal until SIGTERM.
    SimMaestro {
        /// Symlink to create (removed on exit).
        #[arg(long, value_name = "PATH")]
        link: std::path::PathBuf,
    },
    /// Record every stream of a robot into an MCAP file (a Zenoh client; runs on any machine).
    Record {
        /// Zenoh endpoint of the robot (or of a router), e.g. tcp/127.0.0.1:7447.
        #[arg(long, value_name = "ENDPOINT")]
        connect: String,
        /// The robot's id.
        #[arg(long, value_name = "ID")]
        robot: String,
        /// The recording (never overwritten; split files get -001, -002… before the extension).
        #[arg(long, value_name = "FILE.mcap")]
        out: std::path::PathBuf,
        /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
        #[arg(long, value_name = "S")]
        duration_s: Option<f64>,
        /// Start a new file when the current one reaches N MB.
        #[arg(long, value_name = "N")]
        split_size_mb: Option<f64>,
        /// Start a new file every S seconds.
        #[arg(long, value_name = "S")]
        split_duration_s: Option<f64>,
        #[command(flatten)]
        secrets: SecretsArgs,
    },
    /// Show what a recording holds: channels, schemas, counts, rates, time range, gaps.
    Inspect {
        /// The recording.
        #[arg(value_name = "FILE.mcap")]
        file: std::path::PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Serve a robot's streams live to the Foxglove app over the Foxglove WebSocket protocol
    /// (the channels and schemas of a recording; a Zenoh client, runs on any machine).
    Foxglove {
        /// Zenoh endpoint of the robot (or of a router), e.g. tcp/127.0.0.1:7447.
        #[arg(long, value_name = "ENDPOINT")]
        connect: String,
        /// The robot's id.
        #[arg(long, value_name = "ID")]
        robot: String,
        /// WebSocket address (port 0: any free port).
        #[arg(long, value_name = "ADDRESS:PORT", default_value = "127.0.0.1:8765")]
        listen: std::net::SocketAddr,
        /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
        #[arg(long, value_name = "S")]
        duration_s: Option<f64>,
        #[command(flatten)]
        secrets: SecretsArgs,
    },
    /// Replay a recording: republish its robot streams with the recorded timing, or with
    /// `--into-sim` drive an emulated robot with its operator streams and compare the result.
    Replay(ReplayArgs),
    /// GGR-CNN grasp detection from depth: synthetic data, training, evaluation, detection,
    /// benchmark (docs/grasp.md; feature `grasp`).
    #[command(subcommand)]
    Grasp(asha_server::grasp::args::GraspCommand),
    /// Feetech bus bring-up: scan, ping, read, write, set-id, set-baud, torque, jog, monitor.
    Bus(asha_server::bringup::bus::BusArgs),
    /// Pololu Maestro bring-up: scan, monitor, set.
    Maestro(asha_server::bringup::maestro::MaestroArgs),
    /// Check every configured device against the configuration; non-zero exit on any problem.
    Check {
        /// Robot configuration.
        #[arg(long, value_name = "FILE", default_value = "config/robot.toml")]
        config: std::path::PathBuf,
    },
    /// Guided zero calibration: per servo, torque off, bring the joint to its zero mark, Enter.
    Calibrate {
        /// Robot configuration (its `calibration` file is written).
        #[arg(long, value_name = "FILE", default_value = "config/robot.toml")]
        config: std::path::PathBuf,
        /// Only this joint (or wrist servo, e.g. R_wrist.a).
        #[arg(long, value_name = "NAME")]
        joint: Option<String>,
        /// Offer a slow, load-limited sweep to both URDF limits after each zero.
        #[arg(long)]
        sweep: bool,
        /// Sweep speed, ticks/s (at most 1000).
        #[arg(long, default_value_t = 150)]
        sweep_speed: u16,
        /// Sweep load limit, 0.1 % of full drive.
        #[arg(long, value_name = "PERMILLE", default_value_t = 700)]
        max_load: u16,
    },
    /// Record every servo's present position as its zero offset (robot held in the zero pose).
    CalibrateZero {
        /// Hardware description.
        #[arg(long, value_name = "FILE", default_value = "config/hardware.toml")]
        hardware: std::path::PathBuf,
        /// Calibration file to write.
        #[arg(long, value_name = "FILE", default_value = "config/calibration.toml")]
        out: std::path::PathBuf,
    },
}

/// Runs the blocking `serve` until it returns; Ctrl-C or SIGTERM sets the flag it polls.
fn serve_until_signal(
    serve: impl FnOnce(&std::sync::atomic::AtomicBool) -> anyhow::Result<()> + Send + 'static,
) -> anyhow::Result<()> {
    runtime()?.block_on(async {
        let shutdown = Shutdown::new();
        shutdown.cancel_on_signals();
        let flag = shutdown.clone();
        tokio::task::spawn_blocking(move || serve(flag.flag()))
            .await
            .context("the emulator thread panicked")?
    })
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// A benchmark's `--duration-s`, which must be a positive number of seconds.
fn bench_duration(duration_s: f64) -> anyhow::Result<std::time::Duration> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        anyhow::bail!("--duration-s must be a positive number of seconds");
    }
    Ok(std::time::Duration::from_secs_f64(duration_s))
}

/// Prints a tool's JSON report (a benchmark's, the recorder's) on stdout.
fn print_report(report: &impl serde::Serialize) -> anyhow::Result<()> {
    writeln!(
        std::io::stdout().lock(),
        "{}",
        serde_json::to_string_pretty(report)?
    )
    .context("writing the report")
}

fn init_logging() {
    asha_operator::report::init_logging(std::io::stderr);
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            config,
            listen,
            emulate,
        } => {
            init_logging();
            let mut robot = asha_server::config::robot::RobotConfig::load(&config)?;
            if !listen.is_empty() {
                robot.zenoh.listen = listen;
            }
            if emulate {
                robot.hardware = robot.hardware.with_all_emulated();
            }
            runtime()?.block_on(asha_server::app::run(robot))
        }
        #[cfg(feature = "media")]
        Command::BenchAudio {
            duration_s,
            operator,
        } => {
            let duration = bench_duration(duration_s)?;
            print_report(
                &runtime()?.block_on(asha_server::tools::bench_audio::run(duration, operator))?,
            )
        }
        Command::BenchRuntime {
            duration_s,
            operator,
            lookahead_steps,
            elbow_follow,
            best_effort_orientation,
            no_media,
            no_grasp,
            no_collision,
            dashboard_clients,
            record,
            record_to,
        } => {
            let options = asha_server::tools::bench_runtime::RuntimeBenchOptions {
                duration: bench_duration(duration_s)?,
                operator,
                lookahead_steps,
                elbow_follow,
                best_effort_orientation_m_per_rad: best_effort_orientation,
                media: !no_media,
                grasp: !no_grasp,
                collision: !no_collision,
                dashboard_clients,
                record,
                record_to,
                threads: Default::default(),
            };
            print_report(&runtime()?.block_on(asha_server::tools::bench_runtime::run(options))?)
        }
        Command::BenchMedia {
            duration_s,
            operator,
            rounds,
            control_cpu,
            realtime_priority,
            media_cpus,
        } => {
            let media_cpus = match media_cpus.as_deref() {
                None => None,
                Some("none") | Some("") => Some(Vec::new()),
                Some(list) => Some(
                    list.split(',')
                        .map(|cpu| cpu.trim().parse::<usize>())
                        .collect::<Result<Vec<_>, _>>()
                        .map_err(|error| anyhow::anyhow!("--media-cpus {list:?}: {error}"))?,
                ),
            };
            let options = asha_server::tools::bench_media::MediaBenchOptions {
                duration: bench_duration(duration_s)?,
                operator,
                threads: asha_server::tools::bench_runtime::ThreadOverrides {
                    control_cpu: control_cpu.map(|cpu| usize::try_from(cpu).ok()),
                    realtime_priority,
                    media_cpus,
                },
                rounds,
            };
            print_report(&runtime()?.block_on(asha_server::tools::bench_media::run(options))?)
        }
        Command::Demo {
            listen,
            secure,
            secrets_dir,
            duration_s,
            script,
            no_operator,
            no_media,
            dashboard_listen,
            foxglove_listen,
            record_dir,
            bus_drop_replies,
            bus_corrupt_bytes,
            dead_servo,
        } => {
            init_logging();
            for (flag, p) in [
                ("--bus-drop-replies", bus_drop_replies),
                ("--bus-corrupt-bytes", bus_corrupt_bytes),
            ] {
                anyhow::ensure!(
                    (0.0..=1.0).contains(&p),
                    "{flag} must be a probability between 0 and 1, not {p}"
                );
            }
            let duration = match duration_s {
                Some(seconds) if seconds.is_finite() && seconds > 0.0 => {
                    Some(std::time::Duration::from_secs_f64(seconds))
                }
                Some(seconds) => anyhow::bail!(
                    "--duration-s must be a positive number of seconds, not {seconds}"
                ),
                None => None,
            };
            let script = script
                .parse()
                .map_err(|error| anyhow::anyhow!("--script: {error}"))?;
            let listen = listen.unwrap_or_else(|| {
                if secure {
                    "tls/127.0.0.1:7448".to_owned()
                } else {
                    "tcp/127.0.0.1:7447".to_owned()
                }
            });
            let options = asha_server::app::demo::DemoOptions {
                listen,
                secure: secure.then_some(asha_server::app::demo::SecureOptions { secrets_dir }),
                duration,
                script,
                no_operator,
                no_media,
                dashboard_listen,
                foxglove_listen,
                record_dir,
                bus_faults: asha_server::devices::open::BusFaults {
                    drop_reply: bus_drop_replies,
                    corrupt_byte: bus_corrupt_bytes,
                },
                dead_servos: dead_servo,
            };
            runtime()?.block_on(asha_server::app::demo::run(options, &mut std::io::stdout()))
        }
        Command::GenCerts { out, san } => {
            use asha_server::tools::gen_certs;
            let issued = gen_certs::issue(&san)?;
            let written = gen_certs::write_certs(&out, &issued)?;
            let mut stdout = std::io::stdout().lock();
            for path in written {
                writeln!(stdout, "{}", path.display())?;
            }
            Ok(())
        }
        Command::DashboardToken { role } => {
            let key = match role.as_str() {
                "viewer" => "viewer_tokens",
                "supervisor" => "supervisor_tokens",
                other => anyhow::bail!("--role must be viewer or supervisor, not {other}"),
            };
            let token =
                asha_server::dashboard::settings::generate_token().context("generating a token")?;
            let hash =
                asha_server::dashboard::TokenHash::new(&token).context("hashing the token")?;
            let mut stdout = std::io::stdout().lock();
            writeln!(
                stdout,
                "{role} token (give it to the user; it is not stored): {token}"
            )?;
            writeln!(
                stdout,
                "add to [dashboard] in robot.toml: {key} = [\"{hash}\"]"
            )?;
            Ok(())
        }
        Command::Grasp(command) => asha_server::grasp::run(&command, &mut std::io::stdout().lock()),
        Command::LawBench { steps } => {
            let report = asha_server::tools::law_bench::run_law_bench(steps)
                .context("control-law bench failed")?;
            writeln!(std::io::stdout().lock(), "{report}").context("writing the report")?;
            Ok(())
        }
        Command::IkBench(args) => {
            asha_server::tools::ik_bench::run(&args, &mut std::io::stdout().lock())
        }
        Command::SimBus {
            link,
            series,
            ids,
            hardware,
            bus,
            baud,
            dead,
            duplicate,
            servo_baud,
            error_bits,
            drop,
            corrupt,
        } => {
            let mut servos = match (&hardware, &bus) {
                (Some(file), Some(bus)) => {
                    let config = asha_server::config::hardware::HardwareConfig::load(file)?;
                    asha_server::devices::open::sim_bus_servos(&config, bus).with_context(|| {
                        format!("{} has no [[bus]] named {bus:?}", file.display())
                    })?
                }
                _ => Vec::new(),
            };
            if let Some(ids) = &ids {
                let series = sim::pty::parse_series(&series)?;
                for raw in sim::pty::parse_id_range(ids)? {
                    let id = asha_server::devices::servo::ServoId::new(raw)?;
                    servos.push(sim::pty::SimServo::factory(id, series));
                }
            }
            let parse_all = |flag: &str, values: &[String]| {
                values
                    .iter()
                    .map(|text| sim::pty::parse_id_value(flag, text))
                    .collect::<Result<Vec<_>, _>>()
            };
            let error_bits = parse_all("error-bits", &error_bits)?
                .into_iter()
                .map(|(id, bits)| u8::try_from(bits).map(|bits| (id, bits)))
                .collect::<Result<Vec<_>, _>>()
                .context("--error-bits must be one byte")?;
            let options = sim::pty::SimBusOptions {
                link,
                servos,
                baud,
                drop,
                corrupt,
                faults: sim::pty::SimBusFaults {
                    dead,
                    duplicate,
                    servo_baud: parse_all("servo-baud", &servo_baud)?,
                    error_bits,
                },
            };
            serve_until_signal(move |stop| {
                sim::pty::run_sim_bus(&options, stop, &mut std::io::stdout())
                    .context("sim-bus failed")
            })
        }
        Command::SimMaestro { link } => serve_until_signal(move |stop| {
            sim::pty::run_sim_maestro(&link, stop, &mut std::io::stdout())
                .context("sim-maestro failed")
        }),
        Command::Record {
            connect,
            robot,
            out,
            duration_s,
            split_size_mb,
            split_duration_s,
            secrets,
        } => {
            init_logging();
            record(
                connect,
                robot,
                out,
                (duration_s, split_size_mb, split_duration_s),
                secrets.login()?,
            )
        }
        Command::Inspect { file, json } => inspect(&file, json),
        Command::Foxglove {
            connect,
            robot,
            listen,
            duration_s,
            secrets,
        } => {
            init_logging();
            foxglove(connect, robot, listen, duration_s, secrets.login()?)
        }
        Command::Replay(args) => {
            init_logging();
            replay(args)
        }
        Command::Bus(args) => serve_until_signal(move |stop| {
            asha_server::bringup::bus::run(
                &args,
                stop,
                &mut std::io::stdout().lock(),
                &mut std::io::stderr(),
            )
        }),
        Command::Maestro(args) => serve_until_signal(move |stop| {
            asha_server::bringup::maestro::run(&args, stop, &mut std::io::stdout().lock())
        }),
        Command::Check { config } => {
            let summary =
                asha_server::bringup::check::check(&config, &mut std::io::stdout().lock())?;
            if summary.problems > 0 {
                anyhow::bail!(
                    "check found {} problem(s) in {} (listed above)",
                    summary.problems,
                    config.display()
                );
            }
            Ok(())
        }
        Command::Calibrate {
            config,
            joint,
            sweep,
            sweep_speed,
            max_load,
        } => serve_until_signal(move |stop| {
            let options = asha_server::bringup::calibrate::CalibrateOptions {
                joint,
                sweep,
                sweep_speed: sweep_speed.min(asha_server::bringup::bus::MAX_JOG_SPEED),
                max_load: max_load.min(1000),
            };
            asha_server::bringup::calibrate::calibrate(
                &config,
                &options,
                &mut std::io::stdin().lock(),
                &mut std::io::stdout().lock(),
                stop,
            )
            .map(|_| ())
        }),
        Command::CalibrateZero { hardware, out } => {
            let clock = std::sync::Arc::new(sim::clock::RealClock::new());
            let offsets = asha_server::devices::open::calibrate_zero(&hardware, &out, clock)
                .context("calibration failed")?;
            eprintln!(
                "asha-server: recorded {} zero offsets in {}",
                offsets.len(),
                out.display()
            );
            Ok(())
        }
    }
}

#[cfg(feature = "record")]
fn positive_seconds(flag: &str, value: Option<f64>) -> anyhow::Result<Option<std::time::Duration>> {
    match value {
        Some(seconds) if seconds.is_finite() && seconds > 0.0 => {
            Ok(Some(std::time::Duration::from_secs_f64(seconds)))
        }
        Some(seconds) => {
            anyhow::bail!("{flag} must be a positive number of seconds, not {seconds}")
        }
        None => Ok(None),
    }
}

/// `--secrets DIR [--role ROLE]` of the tools that connect to a robot as a client.
#[derive(Debug, clap::Args)]
struct SecretsArgs {
    /// A secure robot: the directory gen-certs or demo --secure wrote (ca.pem, <role>.pem,
    /// <role>-key.pem, credentials.json); connect on its quic/ or tls/ endpoint.
    #[arg(long, value_name = "DIR")]
    secrets: Option<std::path::PathBuf>,
    /// The role to connect as with --secrets: viewer (robot streams only), operator or
    /// supervisor (docs/security.md §4).
    #[arg(
        long,
        value_name = "ROLE",
        default_value = "viewer",
        requires = "secrets"
    )]
    role: String,
}

impl SecretsArgs {
    /// The certificate and login of the role, when `--secrets` is given.
    fn login(&self) -> anyhow::Result<Option<asha_server::transport::settings::ClientLogin>> {
        use asha_server::transport::settings::ZenohRole;
        let Some(dir) = &self.secrets else {
            return Ok(None);
        };
        let role = ZenohRole::ALL
            .into_iter()
            .find(|role| role.as_str() == self.role)
            .with_context(|| {
                format!(
                    "--role {:?}: not one of operator, supervisor, viewer",
                    self.role
                )
            })?;
        asha_server::tools::gen_certs::client_login(dir, role).map(Some)
    }
}

#[cfg(feature = "record")]
fn record(
    connect: String,
    robot: String,
    out: std::path::PathBuf,
    (duration_s, split_size_mb, split_duration_s): (Option<f64>, Option<f64>, Option<f64>),
    login: Option<asha_server::transport::settings::ClientLogin>,
) -> anyhow::Result<()> {
    use asha_server::record;
    let robot =
        asha_protocol::RobotId::new(&robot).map_err(|error| anyhow::anyhow!("--robot: {error}"))?;
    let split_bytes = match split_size_mb {
        Some(mb) if mb.is_finite() && mb > 0.0 => Some((mb * 1e6) as u64),
        Some(mb) => anyhow::bail!("--split-size-mb must be a positive number, not {mb}"),
        None => None,
    };
    let split_duration_ns = positive_seconds("--split-duration-s", split_duration_s)?
        .map(|duration| u64::try_from(duration.as_nanos()).unwrap_or(u64::MAX));
    let options = record::RecordOptions {
        connect,
        robot,
        out,
        duration: positive_seconds("--duration-s", duration_s)?,
        writer: record::WriterOptions {
            split_bytes,
            split_duration_ns,
            ..record::WriterOptions::default()
        },
        login,
    };
    let report = runtime()?.block_on(async {
        let shutdown = Shutdown::new();
        shutdown.cancel_on_signals();
        record::run(options, shutdown, &mut std::io::stderr()).await
    })?;
    print_report(&report)
}

#[cfg(feature = "record")]
fn inspect(file: &std::path::Path, json: bool) -> anyhow::Result<()> {
    use asha_server::record::inspect;
    let inspection = inspect::inspect(file)?;
    if let Some(warning) = inspect::incomplete_warning(&inspection) {
        eprintln!("asha-server: warning: {warning}");
    }
    let mut out = std::io::stdout().lock();
    if json {
        writeln!(out, "{}", serde_json::to_string_pretty(&inspection)?)
    } else {
        inspect::render(&inspection, &mut out)
    }
    .context("writing the report")
}

#[cfg(feature = "foxglove")]
fn foxglove(
    connect: String,
    robot: String,
    listen: std::net::SocketAddr,
    duration_s: Option<f64>,
    login: Option<asha_server::transport::settings::ClientLogin>,
) -> anyhow::Result<()> {
    use asha_server::foxglove;
    let robot =
        asha_protocol::RobotId::new(&robot).map_err(|error| anyhow::anyhow!("--robot: {error}"))?;
    let options = foxglove::FoxgloveOptions {
        connect,
        robot,
        settings: foxglove::FoxgloveSettings::new(listen),
        duration: positive_seconds("--duration-s", duration_s)?,
        login,
    };
    let report = runtime()?.block_on(async {
        let shutdown = Shutdown::new();
        shutdown.cancel_on_signals();
        foxglove::run(options, shutdown, &mut std::io::stderr()).await
    })?;
    print_report(&report)
}

#[cfg(not(feature = "foxglove"))]
fn foxglove(
    _: String,
    _: String,
    _: std::net::SocketAddr,
    _: Option<f64>,
    _: Option<asha_server::transport::settings::ClientLogin>,
) -> anyhow::Result<()> {
    anyhow::bail!("this asha-server was built without the `foxglove` feature")
}

/// `replay`'s flags.
#[derive(Debug, clap::Args)]
#[cfg_attr(not(feature = "record"), allow(dead_code))]
struct ReplayArgs {
    /// The recording.
    #[arg(value_name = "FILE.mcap")]
    file: std::path::PathBuf,
    /// Playback speed (1 = as recorded).
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    speed: f64,
    /// Start this many seconds after the recording's first message.
    #[arg(long, value_name = "S")]
    from: Option<f64>,
    /// Stop this many seconds after the recording's first message.
    #[arg(long, value_name = "S")]
    to: Option<f64>,
    /// Start again after the end, until Ctrl-C.
    #[arg(long = "loop")]
    looped: bool,
    /// Publish under this robot id (default: the recorded one).
    #[arg(long, value_name = "ID")]
    robot: Option<String>,
    /// Connect to this Zenoh endpoint (a robot or a router) as a client.
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "listen")]
    connect: Option<String>,
    /// Listen on this endpoint as a peer (default tcp/127.0.0.1:7447 without --connect).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Option<String>,
    /// Only topics matching this pattern (`robot/joint_state`, `robot/*`, `a,b`).
    #[arg(long, value_name = "PATTERN")]
    only: Option<String>,
    /// Feed the recorded operator streams to an emulated robot (or, with --connect, to the
    /// robot there) as its pilot and compare its joint trajectory with the recorded one.
    #[arg(long, conflicts_with_all = ["looped", "only", "listen"])]
    into_sim: bool,
    /// With --into-sim --connect to a secure robot: the directory gen-certs or demo --secure
    /// wrote; the replay logs in as the operator role (it pilots the robot). Republishing a
    /// recording onto a secure robot's network is not offered: robot/** is the robot's own.
    #[arg(long, value_name = "DIR", requires_all = ["into_sim", "connect"])]
    secrets: Option<std::path::PathBuf>,
}

#[cfg(feature = "record")]
fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    use asha_server::record::replay;
    let speed = replay::check_speed(args.speed)?;
    let seconds = |flag: &str, value: Option<f64>| -> anyhow::Result<Option<std::time::Duration>> {
        match value {
            Some(s) if s.is_finite() && s >= 0.0 => Ok(Some(std::time::Duration::from_secs_f64(s))),
            Some(s) => anyhow::bail!("{flag} must be a number of seconds, 0 or more, not {s}"),
            None => Ok(None),
        }
    };
    let from = seconds("--from", args.from)?.unwrap_or_default();
    let to = seconds("--to", args.to)?;
    if to.is_some_and(|to| to <= from) {
        anyhow::bail!("--to must be after --from");
    }
    let robot = args
        .robot
        .as_deref()
        .map(asha_protocol::RobotId::new)
        .transpose()
        .map_err(|error| anyhow::anyhow!("--robot: {error}"))?;
    let only = args
        .only
        .as_deref()
        .map(replay::plan::TopicPattern::parse)
        .transpose()
        .map_err(|error| anyhow::anyhow!("--only: {error}"))?;
    let runtime = runtime()?;
    let shutdown_for = |runtime: &tokio::runtime::Runtime| {
        let _guard = runtime.enter();
        let shutdown = Shutdown::new();
        shutdown.cancel_on_signals();
        shutdown
    };
    let shutdown = shutdown_for(&runtime);
    if args.into_sim {
        let options = replay::into_sim::IntoSimOptions {
            file: args.file,
            speed,
            from,
            to,
            robot,
            connect: args.connect,
            login: args
                .secrets
                .as_deref()
                .map(|dir| {
                    asha_server::tools::gen_certs::client_login(
                        dir,
                        asha_server::transport::settings::ZenohRole::Operator,
                    )
                })
                .transpose()?,
        };
        let report = runtime.block_on(replay::into_sim::run(
            options,
            shutdown,
            &mut std::io::stderr(),
        ))?;
        print_into_sim(&report)?;
        return print_report(&report);
    }
    let endpoint = match (args.connect, args.listen) {
        (Some(connect), _) => replay::Endpoint::Connect(connect),
        (None, Some(listen)) => replay::Endpoint::Listen(listen),
        (None, None) => replay::Endpoint::Listen("tcp/127.0.0.1:7447".to_owned()),
    };
    let options = replay::ReplayOptions {
        file: args.file,
        speed,
        from,
        to,
        looped: args.looped,
        robot,
        endpoint,
        only,
    };
    let report = runtime.block_on(replay::run(options, shutdown, &mut std::io::stderr()))?;
    print_report(&report)
}

/// The reproduction's error, per joint, on standard error (the JSON report follows on stdout).
#[cfg(feature = "record")]
fn print_into_sim(
    report: &asha_server::record::replay::into_sim::IntoSimReport,
) -> anyhow::Result<()> {
    let mut err = std::io::stderr().lock();
    let Some(comparison) = &report.comparison else {
        writeln!(
            err,
            "asha-server: the reproduced and recorded trajectories do not overlap"
        )?;
        return Ok(());
    };
    writeln!(
        err,
        "asha-server: reproduced {} joint states against {} recorded (window {:.1}-{:.1} s, lag {:+.3} s): RMS {:.4} rad, max {:.4} rad; tolerance RMS {} rad: {}",
        report.reproduced_samples,
        report.recorded_samples,
        comparison.window_s.0,
        comparison.window_s.1,
        comparison.lag_s,
        comparison.rms_rad,
        comparison.max_rad,
        report.tolerance_rms_rad,
        if report.within_tolerance {
            "within"
        } else {
            "NOT within"
        }
    )?;
    writeln!(
        err,
        "{:<32} {:>10} {:>10} {:>10}",
        "joint", "max rad", "rms rad", "range rad"
    )?;
    for joint in &comparison.joints {
        writeln!(
            err,
            "{:<32} {:>10.4} {:>10.4} {:>10.4}",
            joint.joint, joint.max_rad, joint.rms_rad, joint.recorded_range_rad
        )?;
    }
    Ok(())
}

#[cfg(not(feature = "record"))]
fn replay(_: ReplayArgs) -> anyhow::Result<()> {
    anyhow::bail!("this asha-server was built without the `record` feature")
}

#[cfg(not(feature = "record"))]
fn record(
    _: String,
    _: String,
    _: std::path::PathBuf,
    _: (Option<f64>, Option<f64>, Option<f64>),
    _: Option<asha_server::transport::settings::ClientLogin>,
) -> anyhow::Result<()> {
    anyhow::bail!("this asha-server was built without the `record` feature")
}

#[cfg(not(feature = "record"))]
fn inspect(_: &std::path::Path, _: bool) -> anyhow::Result<()> {
    anyhow::bail!("this asha-server was built without the `record` feature")
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            use asha_operator::report::{ADDRESS_IN_USE, Hint, error_line};
            let hints = [Hint {
                when: ADDRESS_IN_USE,
                say: "another asha-server or demo holds that port: stop it, or choose another endpoint with --listen tcp/127.0.0.1:PORT",
            }];
            eprintln!("asha-server: {}", error_line(&error, &hints));
            std::process::ExitCode::FAILURE
        }
    }
}
