//! Recording: every stream of one robot into MCAP files, and reading them back.
//!
//! - [`classify`] (pure): key and payload → channel (topic, encodings, schema) and the bytes
//!   written: JSON with the protocol types' JSON Schemas, media as Foxglove's message types,
//!   link transforms computed from joint states.
//! - [`writer`]: MCAP files with zstd chunks, the `asha` metadata record, splitting by size or
//!   duration, flush and finish.
//! - [`recorder`]: the bounded queue from the receiving threads to the writer thread, drops
//!   counted, flushes every [`recorder::FLUSH_PERIOD`].
//! - [`reader`] and [`inspect`]: a streaming pass over a recording that also reads files whose
//!   recorder was killed; `asha-server inspect`.
//! - [`onboard`]: the robot's own recorder behind `start_recording` / `stop_recording`
//!   (`[record]`: [`settings::RecordSettings`]).
//! - [`run`]: `asha-server record`, a Zenoh client that can run on any machine (its session
//!   comes from [`crate::transport::RobotWatcher`]; nothing else here speaks Zenoh).
//!
//! `docs/recording.md` describes the file layout and the commands.

pub mod classify;
pub mod inspect;
pub mod onboard;
pub mod reader;
pub mod recorder;
pub mod replay;
pub mod settings;
pub mod writer;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use asha_protocol::key::Query;
use asha_protocol::{KeySpace, RobotId, VERSION};

use crate::app::shutdown::Shutdown;
use crate::transport::{RobotWatcher, ZenohSettings};

pub use recorder::{RecordReport, Recorder};
pub use writer::WriterOptions;

/// How long `record` waits for the robot's `query/config` reply.
const CONFIG_QUERY_TIMEOUT: Duration = Duration::from_secs(2);

/// `asha-server record`'s options.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Zenoh endpoint to connect to (the robot or a router).
    pub connect: String,
    /// The robot to record.
    pub robot: RobotId,
    /// The first file.
    pub out: PathBuf,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Split options.
    pub writer: WriterOptions,
    /// The certificate and login on a secure robot (`--secrets`).
    pub login: Option<crate::transport::settings::ClientLogin>,
}

/// FNV-1a, 64 bits, as 16 hex digits: a stable fingerprint of the robot's configuration reply.
pub fn config_hash(bytes: &[u8]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in bytes {
        hash ^= u64::from(*byte);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("fnv1a64:{hash:016x}")
}

/// The `asha` metadata record: robot, protocol and versions, and the configuration's hash when
/// the robot answered `query/config` (`config` is its reply).
pub fn session_metadata(
    robot: &RobotId,
    config: Option<&[u8]>,
    started_ns: u64,
) -> BTreeMap<String, String> {
    let server_version = config
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(bytes).ok())
        .and_then(|value| value["server_version"].as_str().map(str::to_owned))
        .unwrap_or_else(|| "unknown".to_owned());
    BTreeMap::from([
        ("robot_id".to_owned(), robot.as_str().to_owned()),
        ("protocol_version".to_owned(), VERSION.to_string()),
        ("server_version".to_owned(), server_version),
        (
            "config_hash".to_owned(),
            config.map_or_else(|| "unreachable".to_owned(), config_hash),
        ),
        (
            "recorder_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
        ("started_ns".to_owned(), started_ns.to_string()),
    ])
}

pub(crate) fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |elapsed| {
            u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX)
        })
}

/// Records robot `options.robot` until `options.duration` has passed or `shutdown` is
/// requested (Ctrl-C, SIGTERM), then writes the summary and index. `log` gets one line when
/// recording starts.
pub async fn run(
    options: RecordOptions,
    shutdown: Shutdown,
    log: &mut (impl std::io::Write + Send),
) -> anyhow::Result<RecordReport> {
    let settings = ZenohSettings::client_of(&options.connect, options.login.as_ref());
    let keys = KeySpace::new(options.robot.clone());
    let mut watcher = RobotWatcher::open(&settings, &keys).await?;
    let config = watcher.query(Query::Config, CONFIG_QUERY_TIMEOUT).await;
    let metadata = session_metadata(&options.robot, config.as_deref(), now_ns());
    let recorder = Recorder::start(
        &options.out,
        options.writer,
        keys,
        Some(crate::config::robot::DEFAULT_URDF.to_owned()),
        metadata,
    )?;
    let Some(sink) = recorder.sink() else {
        anyhow::bail!("the recorder stopped before it started");
    };
    watcher
        .subscribe_all(move |key, payload| sink.offer(key, payload, now_ns()))
        .await?;
    let _ = writeln!(
        log,
        "asha-server: recording robot {} from {} into {}{}",
        options.robot.as_str(),
        options.connect,
        options.out.display(),
        if config.is_some() {
            ""
        } else {
            " (the robot did not answer query/config: no config hash)"
        }
    );
    let deadline = async {
        match options.duration {
            Some(duration) => tokio::time::sleep(duration).await,
            None => std::future::pending().await,
        }
    };
    let failed = async {
        while !recorder.has_failed() {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    };
    tokio::select! {
        () = deadline => {}
        () = shutdown.requested() => {}
        () = failed => {}
    }
    watcher.unsubscribe().await;
    let report = tokio::task::spawn_blocking(move || recorder.stop()).await?;
    if let Some(error) = &report.error {
        anyhow::bail!("recording stopped: {error}");
    }
    Ok(report)
}
