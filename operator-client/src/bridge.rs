//! The UDP JSON bridge: a VR runtime app sends operator streams as JSON datagrams; haptics go back.
//!
//! The schema and its validation live in [`schema`] (pure); this module only owns the socket, the
//! optional JSON-lines recorder and the haptics sender.
//! Each accepted datagram is forwarded at once (native rate, no resampling); each rejected one is
//! counted under its reason and logged (the first time and then at every power of two, so a
//! misbehaving sender cannot flood the log).

pub mod schema;

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use asha_protocol::key::Stream;
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use crate::config::{BridgeSettings, Sources};
use crate::haptics::HapticFrame;
use crate::link::now_us;
use schema::{BridgeCounters, OperatorSample, ParseContext, Rejection, parse_value, stream_name};

/// Why the bridge could not start or send.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// The listen address could not be bound.
    #[error("cannot bind bridge socket {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The record file could not be opened.
    #[error("cannot open bridge record file {path}: {source}")]
    Record {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Whether the configured source of `stream` is the bridge.
pub fn from_bridge(sources: &Sources, stream: Stream) -> bool {
    use crate::config::SourceKind::Bridge;
    match stream {
        Stream::Trackers => sources.trackers == Bridge,
        Stream::Hmd => sources.hmd == Bridge,
        Stream::Gloves => sources.gloves == Bridge,
        Stream::Pedals => sources.pedals == Bridge,
        Stream::Face => sources.face == Bridge,
        _ => false,
    }
}

/// A running bridge: the receive task and a handle to send haptics.
#[derive(Debug, Clone)]
pub struct Bridge {
    socket: Arc<UdpSocket>,
    haptics_to: Option<SocketAddr>,
    last_sender: Arc<Mutex<Option<SocketAddr>>>,
    counters: Arc<Mutex<BridgeCounters>>,
    haptics_seq: Arc<std::sync::atomic::AtomicU64>,
    task: Arc<Mutex<Option<tokio::task::AbortHandle>>>,
}

impl Bridge {
    /// Binds the socket and spawns the receive task, which sends accepted samples to `samples`.
    pub async fn start(
        settings: &BridgeSettings,
        sources: Sources,
        samples: mpsc::Sender<OperatorSample>,
    ) -> Result<Bridge, BridgeError> {
        let socket =
            UdpSocket::bind(settings.listen)
                .await
                .map_err(|source| BridgeError::Bind {
                    addr: settings.listen,
                    source,
                })?;
        let recorder = match &settings.record {
            Some(path) => Some(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(path)
                    .map_err(|source| BridgeError::Record {
                        path: path.clone(),
                        source,
                    })?,
            ),
            None => None,
        };
        let bridge = Bridge {
            socket: Arc::new(socket),
            haptics_to: settings.haptics_to,
            last_sender: Arc::new(Mutex::new(None)),
            counters: Arc::new(Mutex::new(BridgeCounters::default())),
            haptics_seq: Arc::new(std::sync::atomic::AtomicU64::new(0)),
            task: Arc::new(Mutex::new(None)),
        };
        let receiver = bridge.clone();
        let frame = settings.frame;
        let max_skew_us = settings.max_stamp_skew_us;
        let task = tokio::spawn(async move {
            receiver
                .receive(frame, max_skew_us, sources, samples, recorder)
                .await;
        });
        if let Ok(mut slot) = bridge.task.lock() {
            *slot = Some(task.abort_handle());
        }
        Ok(bridge)
    }

    /// Stops the receive task (the socket closes when the last handle drops).
    pub fn stop(&self) {
        if let Ok(mut slot) = self.task.lock()
            && let Some(task) = slot.take()
        {
            task.abort();
        }
    }

    /// The bound address (useful with port 0).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }

    /// A copy of the counters.
    pub fn counters(&self) -> BridgeCounters {
        self.counters
            .lock()
            .map(|counters| counters.clone())
            .unwrap_or_default()
    }

    /// Sends haptics to the configured address, or to the latest bridge sender; returns whether sent.
    pub async fn send_haptics(&self, frame: &HapticFrame) -> bool {
        let target = self
            .haptics_to
            .or_else(|| self.last_sender.lock().ok().and_then(|sender| *sender));
        let Some(target) = target else {
            return false;
        };
        let seq = self
            .haptics_seq
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let bytes = schema::haptics_datagram(frame, seq, now_us());
        self.socket.send_to(&bytes, target).await.is_ok()
    }

    async fn receive(
        self,
        frame: crate::config::BridgeFrame,
        max_skew_us: u64,
        sources: Sources,
        samples: mpsc::Sender<OperatorSample>,
        mut recorder: Option<std::fs::File>,
    ) {
        let mut buffer = vec![0u8; schema::MAX_DATAGRAM_BYTES + 1];
        loop {
            let (len, sender) = match self.socket.recv_from(&mut buffer).await {
                Ok(received) => received,
                Err(error) => {
                    tracing::warn!(%error, "bridge receive failed");
                    tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                    continue;
                }
            };
            if let Ok(mut last) = self.last_sender.lock() {
                *last = Some(sender);
            }
            let rx_us = now_us();
            let context = ParseContext {
                frame,
                now_us: rx_us,
                max_skew_us,
            };
            let bytes = &buffer[..len];
            let parsed = if len > schema::MAX_DATAGRAM_BYTES {
                Err(Rejection::Oversized { len })
            } else {
                serde_json::from_slice::<serde_json::Value>(bytes)
                    .map_err(|error| Rejection::NotJson {
                        reason: error.to_string(),
                    })
                    .and_then(|value| {
                        let sample = parse_value(value.clone(), &context)?;
                        Ok((value, sample))
                    })
                    .and_then(|(value, sample)| {
                        if from_bridge(&sources, sample.stream()) {
                            Ok((value, sample))
                        } else {
                            Err(Rejection::NotFromBridge {
                                stream: sample.stream(),
                            })
                        }
                    })
            };
            match parsed {
                Ok((value, sample)) => {
                    if let Ok(mut counters) = self.counters.lock() {
                        counters.accept(sample.stream());
                    }
                    if let Some(file) = recorder.as_mut() {
                        let line = serde_json::json!({ "rx_us": rx_us, "datagram": value });
                        if let Err(error) = writeln!(file, "{line}") {
                            tracing::warn!(%error, "bridge record write failed; recording stops");
                            recorder = None;
                        }
                    }
                    if samples.try_send(sample).is_err() {
                        tracing::debug!("station behind: bridge sample dropped");
                    }
                }
                Err(rejection) => {
                    let count = self
                        .counters
                        .lock()
                        .map(|mut counters| counters.reject(&rejection))
                        .unwrap_or(1);
                    if count.is_power_of_two() {
                        tracing::warn!(
                            reason = rejection.code(),
                            count,
                            %sender,
                            "bridge datagram rejected: {rejection}"
                        );
                    }
                }
            }
        }
    }
}

/// The stream names the bridge accepts.
pub fn stream_names() -> [&'static str; 5] {
    [
        Stream::Trackers,
        Stream::Hmd,
        Stream::Gloves,
        Stream::Pedals,
        Stream::Face,
    ]
    .map(stream_name)
}
