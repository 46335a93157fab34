//! What the operator sees: a [`StationView`] snapshot, rendered as a live ratatui screen or, with
//! `--no-tui`, as one summary line per second.
//!
//! Both renderings are pure functions of the snapshot; only [`Terminal`] touches the terminal.

use std::io::Write;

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
    /// Bridge datagrams accepted and rejected.
    pub bridge: Option<(u64, u64)>,
    /// Times the link was lost since the start.
    pub losses: u64,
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
    if !view.faults.is_empty() {
        line.push_str(&format!(" faults={}", view.faults.len()));
    }
    if let Some(refusal) = &view.refusal {
        line.push_str(&format!(" refused=\"{refusal}\""));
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
            Constraint::Length(5),
            Constraint::Length(4),
            Constraint::Min(7),
            Constraint::Length(4),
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
            "rtt {}  clock offset {}  one-way {}  losses {}",
            format_ms(view.rtt_ms),
            format_ms(view.offset_ms),
            format_ms(view.one_way_ms),
            view.losses
        )),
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
    frame.render_widget(
        Paragraph::new(rate_lines).block(Block::default().borders(Borders::ALL).title("streams")),
        rows[1],
    );
    let hands = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(rows[2]);
    for (area, (title, values)) in hands.iter().zip([
        ("left glove", view.haptics.left),
        ("right glove", view.haptics.right),
    ]) {
        let block = Block::default().borders(Borders::ALL).title(title);
        let inner = block.inner(*area);
        frame.render_widget(block, *area);
        let bars = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Length(1); 5])
            .split(inner);
        for ((bar, finger), value) in bars
            .iter()
            .zip(["thumb", "index", "middle", "ring", "pinky"])
            .zip(values)
        {
            let gauge = Gauge::default()
                .ratio(value.clamp(0.0, 1.0))
                .label(format!("{finger} {:.0}%", value * 100.0))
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
}

/// The terminal in raw mode while the live view runs; restored on drop.
pub struct Terminal {
    terminal: ratatui::DefaultTerminal,
}

impl Terminal {
    /// Enters the alternate screen and raw mode.
    pub fn start() -> std::io::Result<Terminal> {
        let terminal = ratatui::try_init()?;
        Ok(Terminal { terminal })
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
    }
}

#[cfg(test)]
mod tests;
