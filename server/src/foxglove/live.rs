//! The live view: samples of one robot → the recorder's [`Classifier`] (the same topics, schemas,
//! encodings and derived `derived/tf` as a recording) → Foxglove channels served by the `foxglove`
//! crate's WebSocket server.
//!
//! Memory is bounded twice: a bounded queue from the receiving side (Zenoh's threads) to one
//! publishing thread, which drops new samples when full and counts them ([`LiveReport::dropped`]);
//! and each WebSocket client's outgoing queue of [`FoxgloveSettings::client_backlog`] messages,
//! where the crate drops the oldest messages of a client that falls behind. No Zenoh here:
//! samples arrive through [`LiveSink::offer`].

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::time::Duration;

use ::foxglove::websocket::{ChannelView, Client, ServerListener};
use ::foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle,
};
use asha_protocol::KeySpace;

use super::settings::FoxgloveSettings;
use crate::record::classify::{ChannelSpec, Classifier};

/// How often the publishing thread looks at its stop flag when no sample arrives.
const POLL: Duration = Duration::from_millis(100);

struct Sample {
    key: String,
    payload: Vec<u8>,
    rx_ns: u64,
}

#[derive(Debug, Default)]
struct Counters {
    received: AtomicU64,
    dropped: AtomicU64,
    published: AtomicU64,
    channels: AtomicU64,
    foreign_keys: AtomicU64,
    undecoded_media: AtomicU64,
    subscriptions: AtomicU64,
}

/// What the live server did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LiveReport {
    /// Samples received.
    pub received: u64,
    /// Samples dropped because the queue to the publishing thread was full.
    pub dropped: u64,
    /// Messages handed to the WebSocket server (derived ones included).
    pub published: u64,
    /// Channels advertised.
    pub channels: u64,
    /// Samples of keys outside the robot's prefix.
    pub foreign_keys: u64,
    /// Media frames passed on raw because their header did not decode.
    pub undecoded_media: u64,
    /// Channel subscriptions made by clients so far.
    pub subscriptions: u64,
    /// Clients connected when the report was taken.
    pub clients: u64,
}

/// The receiving side's handle: cheap to clone, never blocks.
#[derive(Clone)]
pub struct LiveSink {
    sender: SyncSender<Sample>,
    counters: Arc<Counters>,
}

impl LiveSink {
    /// Queues one sample of `key` received at `rx_ns` (ns since the epoch); drops and counts it
    /// when the queue is full.
    pub fn offer(&self, key: &str, payload: &[u8], rx_ns: u64) {
        self.counters.received.fetch_add(1, Ordering::Relaxed);
        let sample = Sample {
            key: key.to_owned(),
            payload: payload.to_vec(),
            rx_ns,
        };
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
            self.sender.try_send(sample)
        {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

struct Listener {
    counters: Arc<Counters>,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        self.counters.subscriptions.fetch_add(1, Ordering::Relaxed);
        tracing::debug!(topic = channel.topic(), "foxglove client subscribed");
    }
}

/// A running live server.
pub struct LiveServer {
    handle: Option<WebSocketServerHandle>,
    sender: Option<SyncSender<Sample>>,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    addr: SocketAddr,
}

impl LiveServer {
    /// Binds the WebSocket server (`name` is shown by the Foxglove app) and starts the
    /// publishing thread for robot `keys`; `urdf` enables `derived/tf`.
    pub async fn start(
        settings: &FoxgloveSettings,
        keys: KeySpace,
        urdf: Option<String>,
        name: &str,
    ) -> anyhow::Result<Self> {
        let context = Context::new();
        let counters = Arc::new(Counters::default());
        let handle = context
            .websocket_server()
            .name(name)
            .bind(settings.listen.ip().to_string(), settings.listen.port())
            .message_backlog_size(settings.client_backlog.max(1))
            .listener(Arc::new(Listener {
                counters: counters.clone(),
            }))
            .start()
            .await
            .map_err(|error| anyhow::anyhow!("foxglove server on {}: {error}", settings.listen))?;
        let addr = SocketAddr::new(settings.listen.ip(), handle.port());
        let (sender, receiver) = std::sync::mpsc::sync_channel(settings.queue.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let counters = counters.clone();
            let stop = stop.clone();
            std::thread::Builder::new()
                .name("foxglove".to_owned())
                .spawn(move || {
                    let classifier = Classifier::new(keys, urdf.as_deref());
                    publish_loop(&receiver, classifier, &context, &counters, &stop);
                })?
        };
        Ok(Self {
            handle: Some(handle),
            sender: Some(sender),
            counters,
            stop,
            thread: Some(thread),
            addr,
        })
    }

    /// The address the server listens on (the real port when 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The URL a Foxglove app opens (`ws://address:port`).
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// A handle for the receiving side.
    pub fn sink(&self) -> Option<LiveSink> {
        self.sender.as_ref().map(|sender| LiveSink {
            sender: sender.clone(),
            counters: self.counters.clone(),
        })
    }

    /// The counters so far.
    pub fn report(&self) -> LiveReport {
        let load = |counter: &AtomicU64| counter.load(Ordering::Relaxed);
        let counters = &self.counters;
        LiveReport {
            received: load(&counters.received),
            dropped: load(&counters.dropped),
            published: load(&counters.published),
            channels: load(&counters.channels),
            foreign_keys: load(&counters.foreign_keys),
            undecoded_media: load(&counters.undecoded_media),
            subscriptions: load(&counters.subscriptions),
            clients: self
                .handle
                .as_ref()
                .map_or(0, |handle| handle.client_count() as u64),
        }
    }

    /// Stops the publishing thread and the WebSocket server (clients are disconnected) and
    /// reports.
    pub async fn stop(mut self) -> LiveReport {
        let report = self.report();
        self.halt();
        if let Some(thread) = self.thread.take() {
            let _ = tokio::task::spawn_blocking(move || thread.join()).await;
        }
        if let Some(handle) = self.handle.take() {
            handle.stop().wait().await;
        }
        report
    }

    fn halt(&mut self) {
        self.sender = None;
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.halt();
        if let Some(handle) = self.handle.take() {
            // Starts the shutdown; the thread exits within one poll period.
            drop(handle.stop());
        }
    }
}

fn foxglove_channel(context: &Arc<Context>, spec: &ChannelSpec) -> Option<Arc<RawChannel>> {
    let schema = spec.schema.as_ref().map(|schema| {
        Schema::new(
            schema.name.clone(),
            schema.encoding.clone(),
            schema.data.clone(),
        )
    });
    ChannelBuilder::new(spec.topic.clone())
        .context(context)
        .message_encoding(spec.message_encoding.clone())
        .schema(schema)
        .metadata(spec.metadata.clone())
        .build_raw()
        .map_err(|error| tracing::warn!(topic = spec.topic, %error, "foxglove channel refused"))
        .ok()
}

fn publish_loop(
    receiver: &Receiver<Sample>,
    mut classifier: Classifier,
    context: &Arc<Context>,
    counters: &Counters,
    stop: &AtomicBool,
) {
    let mut channels: Vec<Option<Arc<RawChannel>>> = Vec::new();
    let mut entries = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        let sample = match receiver.recv_timeout(POLL) {
            Ok(sample) => sample,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        entries.clear();
        classifier.classify(&sample.key, &sample.payload, sample.rx_ns, &mut entries);
        for entry in &entries {
            if channels.len() <= entry.channel {
                channels.resize(entry.channel + 1, None);
            }
            if channels[entry.channel].is_none() {
                channels[entry.channel] =
                    foxglove_channel(context, classifier.channel(entry.channel));
                counters.channels.fetch_add(1, Ordering::Relaxed);
            }
            if let Some(channel) = &channels[entry.channel] {
                channel.log_with_meta(
                    &entry.data,
                    PartialMetadata::with_log_time(entry.log_time_ns),
                );
                counters.published.fetch_add(1, Ordering::Relaxed);
            }
        }
        let counts = classifier.counts();
        counters
            .foreign_keys
            .store(counts.foreign_keys, Ordering::Relaxed);
        counters
            .undecoded_media
            .store(counts.undecoded_media, Ordering::Relaxed);
    }
    for channel in channels.into_iter().flatten() {
        channel.close();
    }
}

#[cfg(test)]
mod tests;
