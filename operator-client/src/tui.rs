//! What the operator sees: a [`StationView`] snapshot, rendered as a live ratatui screen or, with
//! `--no-tui`, as one summary line per second.
//!
//! Both renderings are pure functions of the snapshot; only [`Terminal`] touches the terminal.
//! While the live view owns the terminal, log lines written through [`log_writer`] are kept for
//! the view's log panel instead of being printed over the screen.

use std::collections::VecDeque;
use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout};
use ratatui::style::{Color, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Gauge, Paragraph};

use crate::haptics::HapticFrame;
use crate::link::monitor::LinkState;

/// Everything the views show, captured once per refresh.
#[derive(Debug, Clone, PartialEq)]
pub struct StationView {
    /// Robot id.
    pub robot: String,
    /// Link state.
    pub link: LinkState,
    /// Robot mode (`idle`, `teleop`, …), once a status arrived.
    pub mode: Option<String>,
    /// The robot's current pilot.
    pub pilot: Option<String>,
    /// Whether this station holds control.
    pub in_control: bool,
    /// Latest control refusal, if any.
    pub refusal: Option<String>,
    /// Active fault codes with messages.
    pub faults: Vec<String>,
    /// Sent rate per operator stream, `(name, Hz)`.
    pub sent_hz: Vec<(&'static str, f64)>,
    /// Received rate per robot stream, `(name, Hz)`.
    pub received_hz: Vec<(&'static str, f64)>,
    /// Round-trip time, ms.
    pub rtt_ms: Option<f64>,
    /// Robot clock minus station clock, ms.
    pub offset_ms: Option<f64>,
    /// One-way latency of the latest pressure sample, ms.
    pub one_way_ms: Option<f64>,
    /// Latest haptic intensities.
    pub haptics: HapticFrame,
    /// Latest fingertip pressure, grams, `[left, right]` (absent when stale or lost).
    pub pressure_g: Option<[[f64; 5]; 2]>,
    /// Bridge datagrams accepted and rejected.
    pub bridge: Option<(u64, u64)>,
    /// Times the link was lost since the start.
    pub losses: u64,
    /// The latest log lines (shown by the live view only).
    pub log: Vec<String>,
    /// Per decoded camera.
    pub video: Vec<VideoLine>,
    /// Audio: packets sent, robot-audio buffer depth and loss (absent without audio).
    pub audio: Option<String>,
    /// The robot's latest grasp detections (absent until one arrived).
    pub grasp: Option<String>,
}

/// The TUI's grasp line: count, best quality and where, the detector's time.
pub fn grasp_line(grasp: &asha_protocol::robot_to_operator::GraspDetections) -> String {
    let best = grasp.grasps.first().map_or_else(
        || "none".to_owned(),
        |best| {
            let at = best
                .grasp_robot
                .as_ref()
                .or(best.grasp_3d.as_ref())
                .map(|pose| {
                    format!(
                        " at {:.2},{:.2},{:.2} m ({})",
                        pose.position_m[0], pose.position_m[1], pose.position_m[2], pose.frame
                    )
                })
                .unwrap_or_default();
            format!("best {:.2}{at}", best.quality)
        },
    );
    format!(
        "{} grasps on {}, {best}, {:.0} ms",
        grasp.grasps.len(),
        grasp.camera,
        grasp.detector.inference_ms
    )
}

/// One camera's video numbers for the views.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VideoLine {
    /// Camera.
    pub camera: String,
    /// Decoded pictures per second.
    pub fps: f64,
    /// Median decode time since the previous view, ms.
    pub decode_ms: f64,
    /// Glass-to-glass latency (capture stamp in the pixels → decoded here), p50 and p99 since
    /// the previous view, ms.
    pub latency_ms: Option<(f64, f64)>,
    /// Frames refused (bad header, undecodable) and dropped (decoder busy).
    pub bad: u64,
    /// Frames dropped because the decoder was busy.
    pub dropped: u64,
}

impl VideoLine {
    /// `video[head_stereo fps=30 decode=4.1ms g2g=25.0/31.2ms bad=0 dropped=0]`.
    pub fn summary(&self) -> String {
        let latency = match self.latency_ms {
            Some((p50, p99)) => format!("{p50:.1}/{p99:.1}ms"),
            None => "-".to_owned(),
        };
        format!(
            "video[{} fps={:.0} decode={:.1}ms g2g={} bad={} dropped={}]",
            self.camera, self.fps, self.decode_ms, latency, self.bad, self.dropped
        )
    }
}

/// Log lines kept for the live view.
pub const LOG_LINES: usize = 50;

static LIVE_VIEW: AtomicBool = AtomicBool::new(false);
static LOG: Mutex<VecDeque<String>> = Mutex::new(VecDeque::new());

/// A log sink: standard error, or the live view's log panel while the live view runs.
#[derive(Debug, Default)]
pub struct LogWriter {
    pending: Vec<u8>,
}

/// Makes a [`LogWriter`] (a `tracing_subscriber` `MakeWriter`).
pub fn log_writer() -> LogWriter {
    LogWriter::default()
}

/// The latest `n` log lines kept while the live view ran.
pub fn recent_log(n: usize) -> Vec<String> {
    let log = LOG.lock().map(|log| log.clone()).unwrap_or_default();
    log.iter()
        .skip(log.len().saturating_sub(n))
        .cloned()
        .collect()
}

/// Removes ANSI escape sequences (colours) from a log line.
pub fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // CSI: ESC [ parameters final-byte.
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

impl Write for LogWriter {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        self.pending.extend_from_slice(bytes);
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let bytes = std::mem::take(&mut self.pending);
        if LIVE_VIEW.load(Ordering::Relaxed) {
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(mut log) = LOG.lock() {
                for line in text.lines().filter(|line| !line.trim().is_empty()) {
                    if log.len() == LOG_LINES {
                        log.pop_front();
                    }
                    log.push_back(strip_ansi(line));
                }
            }
            Ok(())
        } else {
            std::io::stderr().write_all(&bytes)
        }
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        let _ = self.flush();
    }
}

fn format_ms(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_owned(), |value| format!("{value:.1}ms"))
}

/// The one-line summary printed every second in `--no-tui` mode.
pub fn summary_line(view: &StationView) -> String {
    let rates = |rates: &[(&str, f64)]| {
        rates
            .iter()
            .map(|(name, rate)| format!("{name}={rate:.0}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut line = format!(
        "link={} mode={} control={} rtt={} offset={} one_way={} sent[{}] recv[{}] losses={}",
        match view.link {
            LinkState::Up => "up",
            LinkState::Connecting => "connecting",
            _ => "lost",
        },
        view.mode.as_deref().unwrap_or("-"),
        if view.in_control { "yes" } else { "no" },
        format_ms(view.rtt_ms),
        format_ms(view.offset_ms),
        format_ms(view.one_way_ms),
        rates(&view.sent_hz),
        rates(&view.received_hz),
        view.losses,
    );
    if let Some((accepted, rejected)) = view.bridge {
        line.push_str(&format!(" bridge_ok={accepted} bridge_rejected={rejected}"));
    }
    for video in &view.video {
        line.push(' ');
        line.push_str(&video.summary());
    }
    if !view.faults.is_empty() {
        line.push_str(&format!(" faults={}", view.faults.len()));
    }
    if let Some(refusal) = &view.refusal {
        line.push_str(&format!(" refused=\"{refusal}\""));
    }
    if let Some(audio) = &view.audio {
        line.push_str(&format!(" audio=\"{audio}\""));
    }
    if let Some(grasp) = &view.grasp {
        line.push_str(&format!(" grasp=\"{grasp}\""));
    }
    line
}

/// Writes the summary line to standard output.
pub fn print_summary(view: &StationView) {
    let mut stdout = std::io::stdout().lock();
    let _ = writeln!(stdout, "{}", summary_line(view));
    let _ = stdout.flush();
}

/// Draws the live view.
pub fn draw(frame: &mut Frame<'_>, view: &StationView) {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(6),
            Constraint::Length(4 + view.video.len() as u16),
            Constraint::Min(7),
            Constraint::Length(4),
            Constraint::Length(6),
        ])
        .split(frame.area());
    let link_style = match view.link {
        LinkState::Up => Style::default().fg(Color::Green),
        LinkState::Connecting => Style::default().fg(Color::Yellow),
        _ => Style::default().fg(Color::Red),
    };
    let header = vec![
        Line::styled(
            format!("robot {}  link {}", view.robot, view.link.label()),
            link_style,
        ),
        Line::raw(format!(
            "mode {}  pilot {}  control {}{}",
            view.mode.as_deref().unwrap_or("-"),
            view.pilot.as_deref().unwrap_or("-"),
            if view.in_control { "yes" } else { "no" },
            view.refusal
                .as_ref()
                .map(|reason| format!("  refused: {reason}"))
                .unwrap_or_default(),
        )),
        Line::raw(format!(
            "rtt {}  clock offset {}  one-way {}  losses {}{}",
            format_ms(view.rtt_ms),
            format_ms(view.offset_ms),
            format_ms(view.one_way_ms),
            view.losses,
            view.audio
                .as_ref()
                .map(|audio| format!("  audio: {audio}"))
                .unwrap_or_default(),
        )),
        Line::raw(format!("grasp {}", view.grasp.as_deref().unwrap_or("-"))),
    ];
    frame.render_widget(
        Paragraph::new(header).block(
            Block::default()
                .borders(Borders::ALL)
                .title("asha-operator (q quits)"),
        ),
        rows[0],
    );
    let rates = |rates: &[(&str, f64)]| {
        rates
            .iter()
            .map(|(name, rate)| format!("{name} {rate:.0} Hz"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut rate_lines = vec![
        Line::raw(format!("sent: {}", rates(&view.sent_hz))),
        Line::raw(format!("recv: {}", rates(&view.received_hz))),
    ];
    if let Some((accepted, rejected)) = view.bridge {
        rate_lines[1] = Line::raw(format!(
            "recv: {}   bridge ok {accepted} rejected {rejected}",
            rates(&view.received_hz)
        ));
    }
    for video in &view.video {
        rate_lines.push(Line::raw(format!(
            "video {}: {:.0} fps  decode {:.1} ms  glass-to-glass {}  bad {}  dropped {}",
            video.camera,
            video.fps,
            video.decode_ms,
            video
                .latency_ms
                .map(|(p50, p99)| format!("p50 {p50:.1} ms p99 {p99:.1} ms"))
                .unwrap_or_else(|| "-".to_owned()),
            video.bad,
            video.dropped
        )));
    }
    frame.render_widget(
        Paragraph::new(rate_lines).block(Block::default().borders(Borders::ALL).title("streams")),
        rows[1],
    );
    let hands = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(rows[2]);
    let grams = view
        .pressure_g
        .map_or([[None; 5]; 2], |hands| hands.map(|hand| hand.map(Some)));
    let gloves = [
        ("left glove", view.haptics.left),
        ("right glove", view.haptics.right),
    ];
    for ((area, (title, values)), grams) in hands.iter().zip(gloves).zip(grams) {
        let block = Block::default().borders(Borders::ALL).title(title);
        let inner = block.inner(*area);
        frame.render_widget(block, *area);
        let bars = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Length(1); 5])
            .split(inner);
        for (((bar, finger), value), grams) in bars
            .iter()
            .zip(["thumb", "index", "middle", "ring", "pinky"])
            .zip(values)
            .zip(grams)
        {
            let grams = grams.map_or_else(|| "-".to_owned(), |grams| format!("{grams:.0} g"));
            let gauge = Gauge::default()
                .ratio(value.clamp(0.0, 1.0))
                .label(format!("{finger} {:.0}% {grams}", value * 100.0))
                .gauge_style(Style::default().fg(Color::Cyan));
            frame.render_widget(gauge, *bar);
        }
    }
    let faults = if view.faults.is_empty() {
        vec![Line::raw("none")]
    } else {
        view.faults
            .iter()
            .map(|fault| Line::styled(fault.clone(), Style::default().fg(Color::Red)))
            .collect()
    };
    frame.render_widget(
        Paragraph::new(faults).block(Block::default().borders(Borders::ALL).title("faults")),
        rows[3],
    );
    let log: Vec<Line> = view
        .log
        .iter()
        .map(|line| Line::raw(line.clone()))
        .collect();
    frame.render_widget(
        Paragraph::new(log).block(Block::default().borders(Borders::ALL).title("log")),
        rows[4],
    );
}

/// Smallest terminal the live view draws in (below it the panels have no room for text).
pub const MIN_COLUMNS: u16 = 40;
/// See [`MIN_COLUMNS`].
pub const MIN_ROWS: u16 = 12;

/// Whether a terminal of `(columns, rows)` can show the live view.
pub fn fits((columns, rows): (u16, u16)) -> bool {
    columns >= MIN_COLUMNS && rows >= MIN_ROWS
}

/// The terminal in raw mode while the live view runs; restored on drop.
pub struct Terminal {
    terminal: ratatui::DefaultTerminal,
}

impl Terminal {
    /// Enters the alternate screen and raw mode; refuses when standard output is not a terminal
    /// or the terminal is too small to draw in (the caller then prints summaries).
    pub fn start() -> std::io::Result<Terminal> {
        use std::io::IsTerminal as _;
        if !std::io::stdout().is_terminal() {
            return Err(std::io::Error::other("standard output is not a terminal"));
        }
        let size = ratatui::crossterm::terminal::size()?;
        if !fits(size) {
            return Err(std::io::Error::other(format!(
                "the terminal is {}x{}, the live view needs at least {MIN_COLUMNS}x{MIN_ROWS}",
                size.0, size.1
            )));
        }
        // Log lines go to the log panel from before the screen is taken until after it is
        // given back, so none lands on the raw screen.
        LIVE_VIEW.store(true, Ordering::Relaxed);
        match ratatui::try_init() {
            Ok(terminal) => Ok(Terminal { terminal }),
            Err(error) => {
                LIVE_VIEW.store(false, Ordering::Relaxed);
                Err(error)
            }
        }
    }

    /// Draws `view`.
    pub fn draw(&mut self, view: &StationView) -> std::io::Result<()> {
        self.terminal.draw(|frame| draw(frame, view)).map(|_| ())
    }

    /// Whether `q`, Esc or Ctrl-C was pressed since the last call (does not block).
    pub fn quit_requested(&mut self) -> bool {
        use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};
        while event::poll(std::time::Duration::ZERO).unwrap_or(false) {
            if let Ok(Event::Key(key)) = event::read() {
                let ctrl_c =
                    key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL);
                if ctrl_c || matches!(key.code, KeyCode::Char('q') | KeyCode::Esc) {
                    return true;
                }
            }
        }
        false
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        ratatui::restore();
        LIVE_VIEW.store(false, Ordering::Relaxed);
        // Print what was logged while the screen was taken, so nothing is lost.
        let mut stderr = std::io::stderr().lock();
        for line in recent_log(LOG_LINES) {
            let _ = writeln!(stderr, "{line}");
        }
    }
}

#[cfg(test)]
mod tests;
