//! How the binaries talk to the person running them: the log format and one line per error.
//!
//! Both `asha-operator` and `asha-server` (which links this crate for its demo station) use it,
//! so their logs and errors read alike.
//! Colour is used only when standard error is a terminal, so piped logs carry no escape codes.
//! An error becomes one line: its causes joined by `: `, a cause already quoted by the layer above
//! left out, multi-line messages (TOML) cut to their first and last line, and Zenoh's
//! source-file locations dropped; a [`Hint`] adds what to do about a known failure.

use std::io::IsTerminal as _;

use tracing_subscriber::fmt::MakeWriter;

/// The log filter when `RUST_LOG` is not set (`RUST_LOG=info,zenoh=warn` shows everything
/// Zenoh warns about).
///
/// Two Zenoh modules log errors only:
/// - the peer router warns "Gossip is disabled: cannot de-duplicate data traversing region
///   gateways" at every start in peer mode: asha disables gossip on purpose (robots are not found
///   by accident) and runs no region gateways;
/// - the orchestrator warns about every listener or connection it cannot open, with source
///   paths: a listener that cannot open fails the start and becomes the error line, and a robot
///   that cannot be reached is the station's "robot … not found" error or its link state.
pub const DEFAULT_LOG_FILTER: &str =
    "info,zenoh=warn,zenoh::net::routing::hat::peer=error,zenoh::net::runtime::orchestrator=error";

/// Installs the global log subscriber writing to `writer` (colour only on a terminal).
pub fn init_logging<W>(writer: W)
where
    W: for<'writer> MakeWriter<'writer> + Send + Sync + 'static,
{
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG_FILTER));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(writer)
        .try_init();
}

/// Advice added to an error line whose text contains `when`.
#[derive(Debug, Clone, Copy)]
pub struct Hint {
    /// A fragment of the error's text, e.g. `Address already in use`.
    pub when: &'static str,
    /// What the user can do, e.g. `choose another endpoint with --listen`.
    pub say: &'static str,
}

/// The hint for a port that another process holds (`os error 98`).
pub const ADDRESS_IN_USE: &str = "Address already in use";

/// One line for `error` and its causes, with the first matching hint appended.
pub fn error_line(error: &anyhow::Error, hints: &[Hint]) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = one_line(&cause.to_string());
        if text.is_empty() || line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    if let Some(hint) = hints.iter().find(|hint| line.contains(hint.when)) {
        line.push_str(" (");
        line.push_str(hint.say);
        line.push(')');
    }
    line
}

/// One cause's message on one line, without Zenoh's ` at /path/file.rs:LINE.` locations.
pub fn one_line(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|line| !line.is_empty())
        .collect();
    let joined = match lines.as_slice() {
        [] => String::new(),
        [only] => (*only).to_owned(),
        [first, .., last] => format!("{first}: {last}"),
    };
    strip_locations(&joined)
        .replace(" - Caused by ", ": ")
        .trim_end_matches('.')
        .to_owned()
}

/// Removes ` at <path>.rs:<line>.` fragments (Zenoh's error locations).
fn strip_locations(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(" at ") {
        let after = &rest[at + 4..];
        let token_end = after.find(' ').unwrap_or(after.len());
        let token = &after[..token_end];
        let location = token.trim_end_matches(['.', ']', ')']);
        let is_location = location.rsplit_once(':').is_some_and(|(file, line)| {
            file.ends_with(".rs") && !line.is_empty() && line.bytes().all(|b| b.is_ascii_digit())
        });
        if is_location {
            out.push_str(&rest[..at]);
            // Keep the brackets that closed around the location, not its full stop.
            out.extend(token[location.len()..].chars().filter(|c| *c != '.'));
            rest = &after[token_end..];
        } else {
            out.push_str(&rest[..at + 4]);
            rest = after;
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests;
