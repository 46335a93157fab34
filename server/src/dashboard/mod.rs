//! The web dashboard: an axum HTTP server with the page, its REST API and one live WebSocket
//! (docs/dashboard.md).
//!
//! It owns HTTP: routes, token roles (viewer, supervisor), the login cookie, the rate limit on
//! wrong tokens, the embedded static assets, the per-client live stream (throttled, bounded
//! queues that drop their oldest frame) and the stores of the newest JPEG preview and the newest
//! grasps per camera. It does no Zenoh and makes no control decisions: robot data comes
//! in-process from the telemetry thread's [`Latest`] watch, previews through
//! [`crate::transport::subscribe_previews`] and grasps through
//! [`crate::transport::subscribe_grasps`] (both wired by `app`), and a command goes through [`crate::transport::admit_command_as`], the path
//! of a Zenoh command, answered by whoever applies it; it is logged as an event naming the role.

pub mod api;
pub mod assets;
pub mod auth;
pub mod grasps;
pub mod live;
pub mod previews;
pub mod recordings;
pub mod settings;

#[cfg(test)]
mod tests;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;

use anyhow::Context as _;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};
use tokio_util::sync::CancellationToken;

pub use self::settings::{DashboardSettings, Role, TokenHash};
use crate::clock::Clock;
use crate::telemetry::{EventSender, Latest};
use crate::transport::inputs::InputHub;

/// What the dashboard reads and where it sends commands and events.
pub struct DashboardParts {
    /// Settings.
    pub settings: DashboardSettings,
    /// The transport's input hub (pilot, clients, the command path).
    pub hub: Arc<InputHub>,
    /// Time.
    pub clock: Arc<dyn Clock>,
    /// The latest telemetry.
    pub latest: tokio::sync::watch::Receiver<Latest>,
    /// Events for the telemetry thread to publish.
    pub events: EventSender,
    /// The read-only configuration with secrets redacted (`GET /api/config`).
    pub config: serde_json::Value,
    /// The robot's URDF (the page's 3D view).
    pub urdf: Arc<str>,
}

/// Shared state of every handler.
pub struct AppState {
    /// The parts.
    pub parts: DashboardParts,
    /// Wrong-token rate limit.
    pub auth: auth::Limiter,
    /// Live stream fan-out.
    pub live: Arc<live::Live>,
    /// Newest preview per camera.
    pub previews: Arc<previews::Previews>,
    /// Newest grasps per camera.
    pub grasps: Arc<grasps::Grasps>,
    /// Sequence of command replies.
    pub reply_seq: AtomicU64,
    /// Cancelled when the server stops (ends the live streams).
    pub shutdown: CancellationToken,
}

impl AppState {
    /// The state for `parts`, with empty preview and grasp stores.
    pub fn new(parts: DashboardParts, shutdown: CancellationToken) -> Arc<AppState> {
        let live = Arc::new(live::Live::new(&parts.settings));
        Arc::new(AppState {
            auth: auth::Limiter::new(&parts.settings),
            live,
            previews: Arc::new(previews::Previews::default()),
            grasps: Arc::new(grasps::Grasps::default()),
            reply_seq: AtomicU64::new(0),
            shutdown,
            parts,
        })
    }
}

/// Every route: the login page and form open, the rest behind a token.
pub fn router(state: Arc<AppState>) -> Router {
    let max_body = state.parts.settings.max_body_bytes;
    let protected = Router::new()
        .route("/", get(api::index))
        .route("/assets/{*path}", get(api::asset))
        .route("/ws", get(live::upgrade))
        .route("/api/status", get(api::status))
        .route("/api/config", get(api::config))
        .route("/api/session", get(api::session))
        .route("/api/urdf", get(api::urdf))
        .route("/api/command", post(api::command))
        .route("/api/recordings", get(api::recordings))
        .route("/api/recordings/{*name}", get(api::recording))
        .route("/api/preview/{camera}", get(api::preview))
        .fallback(api::not_found)
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            auth::require_token,
        ));
    Router::new()
        .route("/login", get(auth::login_page).post(auth::login))
        .merge(protected)
        .layer(DefaultBodyLimit::max(max_body))
        .layer(tower_http::limit::RequestBodyLimitLayer::new(max_body))
        .with_state(state)
}

/// A running dashboard server.
pub struct DashboardServer {
    /// Where it listens.
    pub local_addr: SocketAddr,
    /// Its state (the previews store is fed from outside).
    pub state: Arc<AppState>,
}

impl DashboardServer {
    /// `http://<address>/`.
    pub fn url(&self) -> String {
        format!("http://{}/", self.local_addr)
    }
}

/// Binds `settings.listen` (or one of the next `fallback_ports` ports when it is taken).
async fn bind(settings: &DashboardSettings) -> anyhow::Result<tokio::net::TcpListener> {
    let mut address = settings.listen;
    let mut last_error = None;
    for _ in 0..=settings.fallback_ports {
        match tokio::net::TcpListener::bind(address).await {
            Ok(listener) => return Ok(listener),
            Err(error) => last_error = Some(error),
        }
        if address.port() == 0 || address.port() == u16::MAX {
            break;
        }
        address.set_port(address.port() + 1);
    }
    let error = last_error.map_or_else(|| "no address tried".to_owned(), |e| e.to_string());
    anyhow::bail!(
        "dashboard: cannot listen on {} (nor the next {} ports): {error}",
        settings.listen,
        settings.fallback_ports
    )
}

/// Binds, then serves until `shutdown` is cancelled (the live broadcaster too).
pub async fn start(
    parts: DashboardParts,
    shutdown: CancellationToken,
) -> anyhow::Result<DashboardServer> {
    let listener = bind(&parts.settings).await?;
    let local_addr = listener.local_addr().context("dashboard address")?;
    if parts.settings.tokens.is_empty() {
        tracing::warn!(
            "dashboard: no tokens configured: every request gets 401 (add [dashboard] viewer_tokens or supervisor_tokens; `asha-server dashboard-token` makes one)"
        );
    }
    let state = AppState::new(parts, shutdown.clone());
    tokio::spawn(live::broadcast(state.clone(), shutdown.clone()));
    let app = router(state.clone()).into_make_service_with_connect_info::<SocketAddr>();
    tokio::spawn(async move {
        let served = axum::serve(listener, app)
            .with_graceful_shutdown(async move { shutdown.cancelled().await })
            .await;
        if let Err(error) = served {
            tracing::error!(%error, "dashboard server stopped");
        }
    });
    tracing::info!(url = %format!("http://{local_addr}/"), "dashboard listening");
    Ok(DashboardServer { local_addr, state })
}
