//! Who may do what: the token (an `Authorization: Bearer` header or the login cookie) is looked
//! up among the configured hashes; no token or a wrong one is 401 on every route but the login
//! page; wrong tokens are rate-limited per client address (429 once too many failed within the
//! window, correct tokens included, until the window passes).

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum::{Extension, Form};

use super::api::ApiError;
use super::settings::{DashboardSettings, Role};
use super::{AppState, assets};

/// The login cookie's name.
pub const COOKIE: &str = "asha_token";
/// Longest token looked at (longer: wrong).
const MAX_TOKEN_LEN: usize = 256;
/// Client addresses remembered by the limiter; beyond this, expired entries are forgotten, then
/// all of them.
const MAX_TRACKED: usize = 4096;

/// Failed attempts of one client address.
#[derive(Debug, Clone, Copy)]
struct Failures {
    since: Instant,
    count: u32,
}

/// The wrong-token rate limit.
pub struct Limiter {
    max_failures: u32,
    window: Duration,
    failures: std::sync::Mutex<HashMap<Option<IpAddr>, Failures>>,
    /// Wrong tokens seen.
    pub wrong_tokens: AtomicU64,
    /// Requests refused with 429.
    pub limited: AtomicU64,
}

impl Limiter {
    /// A limiter with the settings' thresholds.
    pub fn new(settings: &DashboardSettings) -> Limiter {
        Limiter {
            max_failures: settings.max_failed_logins.max(1),
            window: Duration::from_secs_f64(settings.lockout_window_s.clamp(0.001, 86_400.0)),
            failures: std::sync::Mutex::new(HashMap::new()),
            wrong_tokens: AtomicU64::new(0),
            limited: AtomicU64::new(0),
        }
    }

    fn table(&self) -> std::sync::MutexGuard<'_, HashMap<Option<IpAddr>, Failures>> {
        self.failures
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Seconds until `peer` may try again, if it is locked out.
    fn locked(&self, peer: Option<IpAddr>) -> Option<u64> {
        let mut table = self.table();
        let entry = table.get(&peer).copied()?;
        let elapsed = entry.since.elapsed();
        if elapsed >= self.window {
            table.remove(&peer);
            return None;
        }
        (entry.count >= self.max_failures).then(|| (self.window - elapsed).as_secs().max(1))
    }

    fn failed(&self, peer: Option<IpAddr>) {
        self.wrong_tokens.fetch_add(1, Ordering::Relaxed);
        let mut table = self.table();
        if table.len() >= MAX_TRACKED && !table.contains_key(&peer) {
            let window = self.window;
            table.retain(|_, failures| failures.since.elapsed() < window);
            if table.len() >= MAX_TRACKED {
                table.clear();
            }
        }
        let now = Instant::now();
        let entry = table.entry(peer).or_insert(Failures {
            since: now,
            count: 0,
        });
        if entry.since.elapsed() >= self.window {
            *entry = Failures {
                since: now,
                count: 0,
            };
        }
        entry.count = entry.count.saturating_add(1);
    }

    /// The role of `token` from `peer`: 429 while locked out, 401 (counted) when wrong.
    pub fn check(
        &self,
        settings: &DashboardSettings,
        token: &str,
        peer: Option<IpAddr>,
    ) -> Result<Role, ApiError> {
        if let Some(retry_after_s) = self.locked(peer) {
            self.limited.fetch_add(1, Ordering::Relaxed);
            return Err(ApiError::TooManyRequests { retry_after_s });
        }
        let role = (token.len() <= MAX_TOKEN_LEN)
            .then(|| settings.role_of(token))
            .flatten();
        match role {
            Some(role) => Ok(role),
            None => {
                self.failed(peer);
                Err(ApiError::Unauthorized("wrong token"))
            }
        }
    }
}

/// The token a request carries: the bearer header first, then the cookie.
pub fn request_token(headers: &HeaderMap) -> Option<String> {
    if let Some(value) = headers.get(header::AUTHORIZATION) {
        let value = value.to_str().ok()?;
        let token = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))?;
        return Some(token.trim().to_owned());
    }
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|value| value.to_str().ok())
        .flat_map(|value| value.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(name, _)| *name == COOKIE)
        .map(|(_, token)| token.to_owned())
}

fn peer(request: &Request) -> Option<IpAddr> {
    request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|info| info.0.ip())
}

fn wants_html(headers: &HeaderMap) -> bool {
    headers
        .get(header::ACCEPT)
        .and_then(|value| value.to_str().ok())
        .is_some_and(|accept| accept.contains("text/html"))
}

/// The login page with a 401 (a browser without a token sees the form).
fn login_with_status(status: StatusCode, note: &str) -> Response {
    let page = assets::LOGIN_HTML.replace("<!--note-->", note);
    (status, Html(page)).into_response()
}

/// Middleware: the request's role, or 401/429.
pub async fn require_token(
    State(state): State<Arc<AppState>>,
    mut request: Request,
    next: Next,
) -> Response {
    let html = wants_html(request.headers());
    let outcome = match request_token(request.headers()) {
        None => Err(ApiError::Unauthorized("no token")),
        Some(token) => state
            .auth
            .check(&state.parts.settings, &token, peer(&request)),
    };
    match outcome {
        Ok(role) => {
            request.extensions_mut().insert(role);
            next.run(request).await
        }
        Err(ApiError::Unauthorized(why)) if html => login_with_status(
            StatusCode::UNAUTHORIZED,
            &format!("<p class=note>{why}</p>"),
        ),
        Err(error) => error.into_response(),
    }
}

/// `GET /login`.
pub async fn login_page() -> Response {
    login_with_status(StatusCode::OK, "")
}

/// The login form's fields.
#[derive(Debug, serde::Deserialize)]
pub struct LoginForm {
    /// The token.
    pub token: String,
}

/// `POST /login`: sets the cookie and goes to the page, or 401 with the form again (429 when
/// rate-limited).
pub async fn login(
    State(state): State<Arc<AppState>>,
    connect: Option<Extension<ConnectInfo<SocketAddr>>>,
    Form(form): Form<LoginForm>,
) -> Response {
    let peer = connect.map(|Extension(info)| info.0.ip());
    let token = form.token.trim();
    match state.auth.check(&state.parts.settings, token, peer) {
        Ok(role) => {
            tracing::info!(role = role.as_str(), "dashboard login");
            let cookie = format!("{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/");
            let mut response = (StatusCode::SEE_OTHER, [(header::LOCATION, "/")]).into_response();
            if let Ok(value) = HeaderValue::from_str(&cookie) {
                response.headers_mut().insert(header::SET_COOKIE, value);
            }
            response
        }
        Err(ApiError::Unauthorized(_)) => {
            login_with_status(StatusCode::UNAUTHORIZED, "<p class=note>wrong token</p>")
        }
        Err(error) => error.into_response(),
    }
}
