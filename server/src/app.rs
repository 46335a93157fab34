//! The robot server process: brings up transport, devices, the control thread and telemetry,
//! and tears them down in the safe order on shutdown.
//!
//! Shutdown comes from one future (Ctrl-C, SIGTERM, or the caller's own) and fans out: the
//! control thread stops the devices (torque off) before the transport closes.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::sync_channel;

use anyhow::Context as _;
use arc_swap::ArcSwap;
use asha_protocol::{KeySpace, VERSION};

use crate::base::{BaseDriver, SimBase, SimBaseConfig};
use crate::clock::{Clock, SystemClock};
use crate::config::robot::RobotConfig;
use crate::control::law::LawConfig;
use crate::control::runner::{ControlCounters, ControlParts, Controller};
use crate::robot::RobotHardware;
use crate::sim::clock::RealClock;
use crate::telemetry::{self, TelemetryParts};
use crate::transport::inputs::InputHub;
use crate::transport::{QueryReplies, Transport};

/// Frames in flight between the control thread and the publisher.
const TELEMETRY_QUEUE: usize = 16;

/// A running robot server.
pub struct RobotServer {
    /// The input hub (tests and the demo inspect it).
    pub hub: Arc<InputHub>,
    /// The transport (kept open while the server runs).
    pub transport: Transport,
    /// The simulated world of an emulated robot.
    pub world: Option<Arc<crate::sim::world::World>>,
    /// The in-process Feetech emulators by bus name (empty on real hardware).
    pub emulators: Vec<(String, crate::sim::feetech::SharedFeetechBus)>,
    replies: Arc<QueryReplies>,
    stop: Arc<AtomicBool>,
    control: Option<std::thread::JoinHandle<()>>,
    publisher: Option<std::thread::JoinHandle<()>>,
}

fn config_json(config: &RobotConfig, law: &LawConfig) -> Vec<u8> {
    let joints: Vec<serde_json::Value> = law
        .joints()
        .iter()
        .map(|joint| {
            serde_json::json!({
                "name": joint.name,
                "group": format!("{:?}", joint.group),
                "lower_rad": joint.lower_rad,
                "upper_rad": joint.upper_rad,
                "max_velocity_rad_s": joint.max_velocity_rad_s,
                "max_acceleration_rad_s2": joint.max_acceleration_rad_s2,
                "rest_rad": joint.rest_rad,
            })
        })
        .collect();
    let watchdog = &config.law.watchdogs[0];
    let value = serde_json::json!({
        "robot_id": config.robot_id.as_str(),
        "protocol_version": { "major": VERSION.major, "minor": VERSION.minor },
        "control_rate_hz": config.control.rate_hz,
        "telemetry": {
            "joint_state_hz": config.telemetry.joint_state_hz,
            "pressure_hz": config.telemetry.pressure_hz,
            "ik_hz": config.telemetry.ik_hz,
            "base_hz": config.telemetry.base_hz,
            "status_hz": config.telemetry.status_hz,
        },
        "safety": {
            "hold_after_ms": watchdog.hold_after_us as f64 / 1000.0,
            "park_after_ms": watchdog.park_after_us as f64 / 1000.0,
            "soft_start_ms": config.law.soft_start.duration_us as f64 / 1000.0,
        },
        "base_driver": config.base.driver,
        "joints": joints,
    });
    serde_json::to_vec(&value).unwrap_or_default()
}

impl RobotServer {
    /// Starts everything described by `config`.
    pub async fn start(config: RobotConfig) -> anyhow::Result<RobotServer> {
        let config = Arc::new(config);
        let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
        let law_config = LawConfig::new(config.law.clone()).context("control law configuration")?;
        let hub = Arc::new(InputHub::new());
        let replies = Arc::new(QueryReplies {
            status: ArcSwap::from_pointee(Vec::new()),
            config: config_json(&config, &law_config),
        });
        let keys = KeySpace::new(config.robot_id.clone());
        let mut transport = Transport::open(
            &config.zenoh,
            keys,
            hub.clone(),
            replies.clone(),
            clock.clone(),
        )
        .await
        .context("opening the zenoh transport")?;

        let joint_names: Vec<String> = law_config
            .joints()
            .iter()
            .map(|joint| joint.name.clone())
            .collect();
        let robot = RobotHardware::open(
            &config.hardware,
            &joint_names,
            config.hands.pad_full_scale_g,
            Arc::new(RealClock::new()),
            clock.clone(),
        )
        .context("bringing up the robot hardware")?;
        let world = robot.is_emulated().then(|| robot.world().clone());
        let emulators = robot.emulators().to_vec();
        let base: Option<Box<dyn BaseDriver>> = match config.base.driver.as_str() {
            "sim" => {
                let mut base = SimBase::open(SimBaseConfig {
                    track_width_m: config.base.track_width_m,
                    max_wheel_speed_m_s: config.base.max_wheel_speed_m_s,
                })
                .context("simulated base")?;
                base.start().context("starting the simulated base")?;
                Some(Box::new(base))
            }
            _ => None,
        };
        let bus_reports = {
            // The publisher asks the workers for statistics through a shared handle.
            let handle = robot.reports_handle();
            Box::new(move || handle.reports())
                as Box<dyn Fn() -> Vec<crate::robot::BusReport> + Send>
        };

        let (telemetry_tx, telemetry_rx) = sync_channel(TELEMETRY_QUEUE);
        let (recycle_tx, recycle_rx) = sync_channel(TELEMETRY_QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(ControlCounters::default());
        let controller = Controller::new(ControlParts {
            config: config.clone(),
            hub: hub.clone(),
            clock: clock.clone(),
            robot,
            base,
            telemetry: telemetry_tx,
            recycled: recycle_rx,
            stop: stop.clone(),
            counters,
        })
        .context("control thread")?;
        let control = std::thread::Builder::new()
            .name("control".to_owned())
            .spawn(move || controller.run())
            .context("spawning the control thread")?;
        let publishers = Arc::new(
            transport
                .take_publishers()
                .context("publishers already taken")?,
        );
        let status_replies = replies.clone();
        let telemetry_parts = TelemetryParts {
            config: config.clone(),
            law_config,
            hub: hub.clone(),
            clock,
            publishers,
            replies,
            bus_reports,
        };
        let publisher = std::thread::Builder::new()
            .name("telemetry".to_owned())
            .spawn(move || telemetry::run(telemetry_parts, telemetry_rx, recycle_tx))
            .context("spawning the telemetry thread")?;
        tracing::info!(robot = config.robot_id.as_str(), listen = ?config.zenoh.listen, "robot server running");
        Ok(RobotServer {
            hub,
            transport,
            world,
            emulators,
            replies: status_replies,
            stop,
            control: Some(control),
            publisher: Some(publisher),
        })
    }

    /// The latest encoded status (as served by the status queryable).
    pub fn replies_status(&self) -> Vec<u8> {
        self.replies.status.load().as_ref().clone()
    }

    /// Stops the control thread (devices left safe), then the publisher.
    pub fn shutdown(mut self) {
        self.stop_threads();
    }

    fn stop_threads(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(control) = self.control.take() {
            control.thread().unpark();
            if control.join().is_err() {
                tracing::error!("the control thread panicked");
            }
        }
        if let Some(publisher) = self.publisher.take() {
            let _ = publisher.join();
        }
    }
}

impl Drop for RobotServer {
    fn drop(&mut self) {
        self.stop_threads();
    }
}

/// Resolves on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
}

/// `asha-server run --config FILE`: runs until a shutdown signal.
pub async fn run(config: RobotConfig) -> anyhow::Result<()> {
    let server = RobotServer::start(config).await?;
    shutdown_signal().await;
    tracing::info!("shutting down: stopping the control thread and leaving the actuators safe");
    server.shutdown();
    Ok(())
}

#[cfg(test)]
mod tests;
