//! The REST endpoints and the page: status, configuration, URDF, commands, recordings,
//! previews, the embedded assets, and the one [`ApiError`] every handler answers errors with.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use asha_protocol::operator_to_robot::CommandRequest;
use asha_protocol::robot_to_operator::{CommandOutcome, CommandReply, EventLevel};
use axum::Extension;
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};

use super::settings::Role;
use super::{AppState, assets, recordings};
use crate::telemetry::ExternalEvent;
use crate::transport::{Authority, COMMAND_ANSWER_TIMEOUT, admit_command_as, command_outcome};

/// A request the dashboard refuses, as one JSON shape: `{"error": code, "message": text}`.
/// Internal failures are logged and answered with a generic 500.
#[derive(Debug)]
#[non_exhaustive]
pub enum ApiError {
    /// 400: the request is malformed.
    BadRequest(String),
    /// 401: no token or a wrong one.
    Unauthorized(&'static str),
    /// 403: the role may not do this.
    Forbidden(String),
    /// 404: nothing there.
    NotFound(String),
    /// 409: not now (a recording still being written).
    Conflict(String),
    /// 429: too many wrong tokens from this address.
    TooManyRequests {
        /// Seconds until the lockout ends.
        retry_after_s: u64,
    },
    /// 503: not available yet (no status before the first telemetry).
    Unavailable(String),
    /// 500: logged, never detailed to the client.
    Internal(String),
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code, message) = match self {
            ApiError::BadRequest(message) => (StatusCode::BAD_REQUEST, "bad_request", message),
            ApiError::Unauthorized(why) => (
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                format!("{why}: send Authorization: Bearer <token> or log in at /login"),
            ),
            ApiError::Forbidden(message) => (StatusCode::FORBIDDEN, "forbidden", message),
            ApiError::NotFound(message) => (StatusCode::NOT_FOUND, "not_found", message),
            ApiError::Conflict(message) => (StatusCode::CONFLICT, "conflict", message),
            ApiError::TooManyRequests { retry_after_s } => {
                let body = serde_json::json!({
                    "error": "too_many_requests",
                    "message": format!("too many wrong tokens from this address: try again in {retry_after_s} s"),
                });
                let mut response =
                    (StatusCode::TOO_MANY_REQUESTS, axum::Json(body)).into_response();
                response
                    .headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from(retry_after_s));
                return response;
            }
            ApiError::Unavailable(message) => {
                (StatusCode::SERVICE_UNAVAILABLE, "unavailable", message)
            }
            ApiError::Internal(detail) => {
                tracing::error!(detail, "dashboard internal error");
                (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    "internal error (see the server log)".to_owned(),
                )
            }
        };
        let body = serde_json::json!({ "error": code, "message": message });
        (status, axum::Json(body)).into_response()
    }
}

fn no_store(mut response: Response) -> Response {
    response
        .headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    response
}

fn json_bytes(bytes: Vec<u8>) -> Response {
    no_store(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// `GET /`: the page.
pub async fn index() -> Html<&'static str> {
    Html(assets::INDEX_HTML)
}

/// `GET /assets/{path}`: an embedded asset (400 for a path that tries to leave the folder).
pub async fn asset(Path(path): Path<String>) -> Result<Response, ApiError> {
    let asset = assets::lookup(&path)?;
    Ok(([(header::CONTENT_TYPE, asset.content_type)], asset.bytes).into_response())
}

/// Fallback: 404.
pub async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("no route {}", uri.path()))
}

/// `GET /api/status`: the protocol's Status JSON.
pub async fn status(State(state): State<Arc<AppState>>) -> Result<Response, ApiError> {
    let status = state.parts.latest.borrow().status.clone();
    let status = status
        .ok_or_else(|| ApiError::Unavailable("no status yet: the robot is starting".to_owned()))?;
    let bytes = asha_protocol::encode(&status)
        .map_err(|error| ApiError::Internal(format!("encoding the status: {error}")))?;
    Ok(json_bytes(bytes))
}

/// `GET /api/session`: the caller's role (the page greys out what it may not do).
pub async fn session(Extension(role): Extension<Role>) -> Response {
    no_store(axum::Json(serde_json::json!({ "role": role.as_str() })).into_response())
}

/// `GET /api/config`: the read-only configuration, secrets redacted.
pub async fn config(State(state): State<Arc<AppState>>) -> Response {
    no_store(axum::Json(state.parts.config.clone()).into_response())
}

/// `GET /api/urdf`: the robot description the 3D view is built from.
pub async fn urdf(State(state): State<Arc<AppState>>) -> Response {
    (
        [(header::CONTENT_TYPE, "application/xml")],
        state.parts.urdf.to_string(),
    )
        .into_response()
}

/// A command's wire name (`e_stop`, `set_mode`, …), from its `type` tag.
fn command_name(command: &asha_protocol::operator_to_robot::Command) -> String {
    serde_json::to_value(command)
        .ok()
        .and_then(|value| value.get("type")?.as_str().map(str::to_owned))
        .unwrap_or_else(|| "unknown".to_owned())
}

fn outcome_name(outcome: &CommandOutcome) -> String {
    match outcome {
        CommandOutcome::Accepted => "accepted".to_owned(),
        CommandOutcome::Rejected { code, .. } => format!("rejected ({code})"),
        _ => "unknown".to_owned(),
    }
}

/// `POST /api/command`: a CommandRequest JSON body, decoded and validated as a Zenoh command
/// is, admitted on the same path (a supervisor's authority; a viewer gets 403), answered with
/// the CommandReply, and logged as an event naming the role.
pub async fn command(
    State(state): State<Arc<AppState>>,
    Extension(role): Extension<Role>,
    body: Bytes,
) -> Result<Response, ApiError> {
    let parts = &state.parts;
    let rx_us = parts.clock.monotonic_us();
    let request: CommandRequest = match asha_protocol::decode(&body) {
        Ok(request) => request,
        Err(error) => {
            parts
                .hub
                .command
                .counters
                .rejected
                .fetch_add(1, Ordering::Relaxed);
            return Err(ApiError::BadRequest(format!(
                "not a valid CommandRequest: {error}"
            )));
        }
    };
    let command_name = command_name(&request.command);
    if role != Role::Supervisor {
        parts
            .hub
            .command
            .counters
            .rejected
            .fetch_add(1, Ordering::Relaxed);
        parts.events.send(ExternalEvent {
            level: EventLevel::Warn,
            source: "dashboard".to_owned(),
            code: "dashboard_command_refused".to_owned(),
            fields: vec![
                ("role".to_owned(), role.as_str().to_owned()),
                ("command".to_owned(), command_name.clone()),
            ],
            message: format!(
                "dashboard {}: {command_name} refused (a viewer may not command the robot)",
                role.as_str()
            ),
        });
        return Err(ApiError::Forbidden(format!(
            "the {} role is read only: {command_name} needs a supervisor token",
            role.as_str()
        )));
    }
    parts.hub.command.accept(rx_us);
    let (client_id, request_id) = (request.client_id.clone(), request.request_id);
    let admission = admit_command_as(&parts.hub, request, rx_us, Authority::Supervisor);
    let outcome = command_outcome(admission, COMMAND_ANSWER_TIMEOUT).await;
    let level = match outcome {
        CommandOutcome::Accepted => EventLevel::Info,
        _ => EventLevel::Warn,
    };
    let verdict = outcome_name(&outcome);
    parts.events.send(ExternalEvent {
        level,
        source: "dashboard".to_owned(),
        code: "dashboard_command".to_owned(),
        fields: vec![
            ("role".to_owned(), role.as_str().to_owned()),
            ("command".to_owned(), command_name.clone()),
            ("client".to_owned(), client_id.clone()),
            ("outcome".to_owned(), verdict.clone()),
        ],
        message: format!("dashboard {}: {command_name} {verdict}", role.as_str()),
    });
    let reply = CommandReply {
        header: asha_protocol::Header::new(
            state.reply_seq.fetch_add(1, Ordering::Relaxed),
            parts.clock.wall_us(),
        ),
        client_id,
        request_id,
        outcome,
    };
    let bytes = asha_protocol::encode(&reply)
        .map_err(|error| ApiError::Internal(format!("encoding the reply: {error}")))?;
    Ok(json_bytes(bytes))
}

/// `GET /api/recordings`: the robot's recordings (`{"recorder": false, "recordings": []}`
/// when this server has no session recorder).
pub async fn recordings(State(state): State<Arc<AppState>>) -> Result<Response, ApiError> {
    let requests = &state.parts.hub.recording;
    let Some(recorder) = requests.recorder().cloned() else {
        return Ok(no_store(
            axum::Json(serde_json::json!({ "recorder": false, "recordings": [] })).into_response(),
        ));
    };
    let recording = requests.status().and_then(|status| status.file);
    let folder = recorder.folder().to_owned();
    let listing = tokio::task::spawn_blocking(move || {
        recordings::list(&folder, &recorder.unfinished()).map_err(|error| {
            format!(
                "cannot read the recordings folder {}: {error}",
                folder.display()
            )
        })
    })
    .await
    .map_err(|error| ApiError::Internal(format!("listing recordings: {error}")))?
    .map_err(ApiError::Unavailable)?;
    Ok(no_store(
        axum::Json(serde_json::json!({
            "recorder": true,
            "recording": recording,
            "recordings": listing.recordings,
            "skipped": listing.skipped,
        }))
        .into_response(),
    ))
}

/// A recording name: an identifier, optionally with one `.mcap` extension; nothing that could
/// leave the recordings folder. Returns the file name (with `.mcap`).
fn check_recording_name(name: &str) -> Result<String, ApiError> {
    let stem = name.strip_suffix(".mcap").unwrap_or(name);
    if asha_protocol::validate::is_identifier(stem) {
        Ok(format!("{stem}.mcap"))
    } else {
        Err(ApiError::BadRequest(format!(
            "{name:?} is not a recording name (letters, digits, _ and -, optionally .mcap)"
        )))
    }
}

/// `GET /api/recordings/{name}`: downloads a finished recording (400 for a bad name, 404 when
/// there is no such file or no recorder, 409 while it is still being written); HTTP ranges are
/// honoured.
pub async fn recording(
    State(state): State<Arc<AppState>>,
    Path(name): Path<String>,
    request: axum::extract::Request,
) -> Result<Response, ApiError> {
    let file = check_recording_name(&name)?;
    let Some(recorder) = state.parts.hub.recording.recorder().cloned() else {
        return Err(ApiError::NotFound(format!(
            "no recording {name}: this server has no session recorder"
        )));
    };
    if recordings::is_unfinished(&file, &recorder.unfinished()) {
        return Err(ApiError::Conflict(format!(
            "{file} is still being recorded: stop the recording (and let it finish) first"
        )));
    }
    let path = recorder.folder().join(&file);
    // The entry itself: a link is not served, as the listing does not list it.
    match tokio::fs::symlink_metadata(&path).await {
        Ok(metadata) if metadata.is_file() => {}
        _ => return Err(ApiError::NotFound(format!("no recording {file}"))),
    }
    let mut response = tower_http::services::ServeFile::new(&path)
        .try_call(request)
        .await
        .map_err(|error| ApiError::Internal(format!("serving {}: {error}", path.display())))?
        .map(axum::body::Body::new);
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    if let Ok(disposition) = HeaderValue::from_str(&format!("attachment; filename=\"{file}\"")) {
        response
            .headers_mut()
            .insert(header::CONTENT_DISPOSITION, disposition);
    }
    Ok(no_store(response))
}

/// `GET /api/preview/{camera}`: the newest JPEG preview of a camera.
pub async fn preview(
    State(state): State<Arc<AppState>>,
    Path(camera): Path<String>,
) -> Result<Response, ApiError> {
    if !asha_protocol::validate::is_identifier(&camera) {
        return Err(ApiError::BadRequest(format!(
            "{camera:?} is not a camera name"
        )));
    }
    let jpeg = state
        .previews
        .jpeg(&camera)
        .ok_or_else(|| ApiError::NotFound(format!("no preview from camera {camera}")))?;
    Ok(no_store(
        ([(header::CONTENT_TYPE, "image/jpeg")], jpeg).into_response(),
    ))
}
