//! The hand-off to the VR app: a TCP listener on the station (loopback by default) that streams
//! every valid H.264 frame exactly as it came from the robot — the 40-byte ASHM header (whose
//! last field is the payload length) and one Annex B access unit — starting at a keyframe.
//! A WebXR page (through a small WebSocket relay, or a native wrapper) feeds the access units to
//! WebCodecs `VideoDecoder` (`avc1.42c028`, Annex B); Unity or any FFmpeg-based player decodes
//! them as they are (docs/operator-bridge.md).
//!
//! Each client has its own writer thread and a small queue: a client that falls behind loses
//! frames up to the next keyframe (and the station asks the robot for one), and never slows
//! the decoder or the other clients.

use std::io::Write as _;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};

/// Frames queued per client.
const CLIENT_QUEUE: usize = 8;

struct Client {
    tx: SyncSender<Arc<Vec<u8>>>,
    synced: bool,
}

/// The listener and its clients.
#[derive(Clone)]
pub struct Forwarder {
    clients: Arc<Mutex<Vec<Client>>>,
    wants_keyframe: Arc<AtomicBool>,
    local: SocketAddr,
}

impl std::fmt::Debug for Forwarder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Forwarder")
            .field("local", &self.local)
            .finish_non_exhaustive()
    }
}

impl Forwarder {
    /// Listens on `addr` (port 0 picks one).
    pub fn listen(addr: SocketAddr) -> std::io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        let local = listener.local_addr()?;
        let forwarder = Self {
            clients: Arc::new(Mutex::new(Vec::new())),
            wants_keyframe: Arc::new(AtomicBool::new(false)),
            local,
        };
        let accepting = forwarder.clone();
        std::thread::Builder::new()
            .name("video-forward".to_owned())
            .spawn(move || {
                for stream in listener.incoming().flatten() {
                    if let Err(error) = accepting.add(stream) {
                        tracing::warn!(%error, "video hand-off: client not added");
                    }
                }
            })?;
        Ok(forwarder)
    }

    /// Where it listens.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    fn add(&self, mut stream: TcpStream) -> std::io::Result<()> {
        let _ = stream.set_nodelay(true);
        let peer = stream.peer_addr()?;
        let (tx, rx) = sync_channel::<Arc<Vec<u8>>>(CLIENT_QUEUE);
        std::thread::Builder::new()
            .name("video-client".to_owned())
            .spawn(move || {
                while let Ok(bytes) = rx.recv() {
                    if stream.write_all(&bytes).is_err() {
                        break;
                    }
                }
                tracing::info!(%peer, "video hand-off client left");
            })?;
        tracing::info!(%peer, "video hand-off client joined");
        if let Ok(mut clients) = self.clients.lock() {
            clients.push(Client { tx, synced: false });
        }
        self.wants_keyframe.store(true, Ordering::Relaxed);
        Ok(())
    }

    /// Passes one frame (header and access unit) to every client that is in sync.
    pub fn send(&self, bytes: &[u8], keyframe: bool) {
        let Ok(mut clients) = self.clients.lock() else {
            return;
        };
        if clients.is_empty() {
            return;
        }
        let shared = Arc::new(bytes.to_vec());
        clients.retain_mut(|client| {
            if keyframe {
                client.synced = true;
            }
            if !client.synced {
                return true;
            }
            match client.tx.try_send(shared.clone()) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) => {
                    client.synced = false;
                    self.wants_keyframe.store(true, Ordering::Relaxed);
                    true
                }
                Err(TrySendError::Disconnected(_)) => false,
            }
        });
    }

    /// Whether a client needs a keyframe (cleared by the call).
    pub fn take_keyframe_request(&self) -> bool {
        self.wants_keyframe.swap(false, Ordering::Relaxed)
    }
}
