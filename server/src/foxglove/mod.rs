//! Live view in the Foxglove app: the channels of a recording, served over the Foxglove
//! WebSocket protocol while the robot runs.
//!
//! - [`settings`]: `FoxgloveSettings` (`[foxglove]` of robot.toml, the flags of the subcommand).
//! - [`live`] (feature `foxglove`): `LiveServer`, the recorder's classifier in front of the
//!   `foxglove` crate's WebSocket server, with bounded queues.
//! - [`run`]: `asha-server foxglove --connect ENDPOINT --robot ID [--listen ADDR]`, a Zenoh client
//!   like `record` (its session comes from [`crate::transport::RobotWatcher`]);
//!   [`serve_session`]: the same server fed from the robot's own session (`run`, `demo`).
//!
//! `docs/recording.md` ("Live in Foxglove") describes it and the layout `docs/foxglove-layout.json`.

#[cfg(feature = "foxglove")]
pub mod live;
pub mod settings;

pub use settings::FoxgloveSettings;

#[cfg(feature = "foxglove")]
pub use self::enabled::*;

#[cfg(feature = "foxglove")]
mod enabled {
    use std::time::{Duration, SystemTime, UNIX_EPOCH};

    use asha_protocol::{KeySpace, RobotId};

    use super::FoxgloveSettings;
    use super::live::{LiveReport, LiveServer};
    use crate::app::shutdown::Shutdown;
    use crate::transport::{RobotWatcher, ZenohSettings};

    fn now_ns() -> u64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |elapsed| {
                u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX)
            })
    }

    /// `asha-server foxglove`'s options.
    #[derive(Debug, Clone)]
    pub struct FoxgloveOptions {
        /// Zenoh endpoint to connect to (the robot or a router).
        pub connect: String,
        /// The robot to show.
        pub robot: RobotId,
        /// The WebSocket server.
        pub settings: FoxgloveSettings,
        /// Stop after this long (tests); otherwise on Ctrl-C or SIGTERM.
        pub duration: Option<Duration>,
        /// The certificate and login on a secure robot (`--secrets`).
        pub login: Option<crate::transport::settings::ClientLogin>,
    }

    /// A live server fed from the robot's own session (`[foxglove]` of `run` and `demo`).
    pub struct SessionLiveView {
        server: LiveServer,
        _subscriber: crate::transport::RobotStreams,
    }

    impl SessionLiveView {
        /// The address the WebSocket server listens on.
        pub fn local_addr(&self) -> std::net::SocketAddr {
            self.server.local_addr()
        }

        /// The counters so far.
        pub fn report(&self) -> LiveReport {
            self.server.report()
        }
    }

    /// Starts the live server and subscribes it, on `session` (the robot's), to every sample of
    /// robot `keys`.
    pub async fn serve_session(
        settings: &FoxgloveSettings,
        session: &zenoh::Session,
        keys: &KeySpace,
        urdf: &str,
    ) -> anyhow::Result<SessionLiveView> {
        let name = format!("asha-server {}", keys.robot().as_str());
        let server =
            LiveServer::start(settings, keys.clone(), Some(urdf.to_owned()), &name).await?;
        let Some(sink) = server.sink() else {
            anyhow::bail!("the foxglove server stopped before it started");
        };
        let subscriber =
            crate::transport::subscribe_robot_streams(session, keys, move |key, payload| {
                sink.offer(key, payload, now_ns());
            })
            .await?;
        tracing::info!(url = server.url(), "foxglove live view");
        Ok(SessionLiveView {
            server,
            _subscriber: subscriber,
        })
    }

    /// Serves robot `options.robot` to Foxglove until `options.duration` has passed or
    /// `shutdown` is requested. `log` gets one line when serving starts.
    pub async fn run(
        options: FoxgloveOptions,
        shutdown: Shutdown,
        log: &mut (impl std::io::Write + Send),
    ) -> anyhow::Result<LiveReport> {
        let zenoh = ZenohSettings::client_of(&options.connect, options.login.as_ref());
        let keys = KeySpace::new(options.robot.clone());
        let server = LiveServer::start(
            &options.settings,
            keys.clone(),
            Some(crate::config::robot::DEFAULT_URDF.to_owned()),
            &format!("asha-server foxglove {}", options.robot.as_str()),
        )
        .await?;
        let mut watcher = RobotWatcher::open(&zenoh, &keys).await?;
        let Some(sink) = server.sink() else {
            anyhow::bail!("the foxglove server stopped before it started");
        };
        watcher
            .subscribe_all(move |key, payload| sink.offer(key, payload, now_ns()))
            .await?;
        let _ = writeln!(
            log,
            "asha-server: Foxglove live view of robot {} from {} on {} (open it in Foxglove: Open connection → Foxglove WebSocket)",
            options.robot.as_str(),
            options.connect,
            server.url(),
        );
        let deadline = async {
            match options.duration {
                Some(duration) => tokio::time::sleep(duration).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            () = deadline => {}
            () = shutdown.requested() => {}
        }
        watcher.unsubscribe().await;
        Ok(server.stop().await)
    }
}
