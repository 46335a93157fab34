//! The process's one shutdown: a cancellation token for async code and a lock-free flag mirror
//! for the plain threads (control, emulators), set together.
//!
//! `tokio_util`'s token takes a mutex in `is_cancelled`, so the control thread, which must not
//! take a lock shared with async code, polls the atomic mirror instead. Ctrl-C and SIGTERM
//! cancel it ([`Shutdown::cancel_on_signals`], the one place the server listens for signals);
//! tasks that end on it get child tokens ([`Shutdown::child_token`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use tokio_util::sync::CancellationToken;

/// The shutdown of one process (cheap to clone; every clone is the same shutdown).
#[derive(Debug, Clone, Default)]
pub struct Shutdown {
    token: CancellationToken,
    flag: Arc<AtomicBool>,
    urgent: Arc<AtomicBool>,
}

impl Shutdown {
    /// A shutdown nobody has asked for yet.
    pub fn new() -> Shutdown {
        Shutdown::default()
    }

    /// Asks everything to stop.
    pub fn cancel(&self) {
        self.flag.store(true, Ordering::SeqCst);
        self.token.cancel();
    }

    /// Whether a stop was asked for: an atomic load, no lock (the control thread polls this).
    pub fn is_requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// A second stop was asked for while stopping: skip what can be skipped (the shutdown park).
    pub fn is_urgent(&self) -> bool {
        self.urgent.load(Ordering::SeqCst)
    }

    /// Asks everything to stop at once (also requests the stop).
    pub fn cancel_urgently(&self) {
        self.urgent.store(true, Ordering::SeqCst);
        self.cancel();
    }

    /// The flag itself, for code that takes an `&AtomicBool` (the emulators' serve loops).
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }

    /// Resolves once a stop was asked for.
    pub async fn requested(&self) {
        self.token.cancelled().await;
    }

    /// A token cancelled with this shutdown (and cancellable on its own), for a task such as
    /// the demo's operator station.
    pub fn child_token(&self) -> CancellationToken {
        self.token.child_token()
    }

    /// Cancels this shutdown on Ctrl-C or SIGTERM (a task on the current runtime); a second
    /// signal while stopping makes it urgent.
    pub fn cancel_on_signals(&self) {
        let shutdown = self.clone();
        tokio::spawn(async move {
            tokio::select! {
                () = signal() => shutdown.cancel(),
                () = shutdown.requested() => {}
            }
            signal().await;
            tracing::warn!("second stop signal: stopping at once");
            shutdown.cancel_urgently();
        });
    }
}

/// Resolves on Ctrl-C or SIGTERM.
async fn signal() {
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

#[cfg(test)]
mod tests;
