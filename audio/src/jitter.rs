//! The jitter buffer (pure): packets arrive in any order and with any delay; playout takes one
//! 20 ms frame per tick, in sequence order, after a configured pre-buffer.
//!
//! A missing packet becomes [`Playout::Lost`] (with the following packet when it is already here,
//! so the decoder can use its in-band FEC); a packet older than the playout point is late and
//! dropped; the buffer never holds more than `max_packets`, dropping the oldest, so latency stays
//! bounded after a burst. When it runs dry it stops and pre-buffers again.
//!
//! The delay adapts both ways. It grows on its own: an underrun pre-buffers again, so the
//! playout point moves as late as the late packet that caused it. It shrinks by trimming: when
//! the buffer has held more than `depth_packets` at every tick of the last `trim_window_packets`
//! ticks (a surplus the arrivals never needed, as after a stall and the burst that follows it),
//! the due packet is dropped and the next one played in its place, 20 ms less delay, at most
//! once per window. A trim never causes a loss: the packet played instead is already buffered.
//! No clock and no I/O: the caller ticks [`JitterBuffer::pop`] at the frame rate.

use std::collections::BTreeMap;

/// A sequence number this far behind the playout point means the sender restarted.
const RESTART_GAP: u64 = 250;

/// How deep the buffer runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JitterSettings {
    /// Packets buffered before playout starts (and after every underrun), at least 1.
    pub depth_packets: usize,
    /// Packets held at most; older ones are dropped (at least `depth_packets`).
    pub max_packets: usize,
    /// Trim one packet of surplus delay after this many ticks in a row with more than
    /// `depth_packets` buffered (0: never trim).
    pub trim_window_packets: usize,
}

impl Default for JitterSettings {
    fn default() -> Self {
        // One packet: a frame plays at the first tick after it arrives. A packet that comes late
        // makes the buffer run dry once and restart one frame later, which leaves the arrivals
        // early enough from then on (docs/media.md "Audio": measured latency and loss). A surplus
        // that lasts 2 s is trimmed.
        Self {
            depth_packets: 1,
            max_packets: 6,
            trim_window_packets: DEFAULT_TRIM_WINDOW_PACKETS,
        }
    }
}

/// The default trim window: 100 ticks, 2 s of 20 ms frames.
pub const DEFAULT_TRIM_WINDOW_PACKETS: usize = 100;

/// Whether a configured trim window is allowed: 0 (off) or 5 to 3000 ticks (0.1 to 60 s).
pub fn trim_window_is_valid(packets: usize) -> bool {
    packets == 0 || (5..=3000).contains(&packets)
}

impl JitterSettings {
    /// Checks what a config may set: depth 1..=25 (each packet adds 20 ms), at most `depth`..=50
    /// held, and a trim window that [`trim_window_is_valid`]. The buffer itself only clamps.
    pub fn check(&self) -> Result<(), JitterSettingsError> {
        if !(1..=25).contains(&self.depth_packets) {
            return Err(JitterSettingsError::Depth(self.depth_packets));
        }
        if !(self.depth_packets..=50).contains(&self.max_packets) {
            return Err(JitterSettingsError::Max(self.max_packets));
        }
        if !trim_window_is_valid(self.trim_window_packets) {
            return Err(JitterSettingsError::TrimWindow(self.trim_window_packets));
        }
        Ok(())
    }
}

/// A [`JitterSettings`] field out of its range, with the value found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JitterSettingsError {
    /// `depth_packets` is not in 1..=25.
    Depth(usize),
    /// `max_packets` is not in `depth_packets`..=50.
    Max(usize),
    /// `trim_window_packets` is neither 0 nor in 5..=3000.
    TrimWindow(usize),
}

impl JitterSettingsError {
    /// The field's key in the `[audio]` table of both the robot's and the station's config.
    pub fn key(self) -> &'static str {
        match self {
            JitterSettingsError::Depth(_) => "audio.jitter_depth_packets",
            JitterSettingsError::Max(_) => "audio.jitter_max_packets",
            JitterSettingsError::TrimWindow(_) => "audio.jitter_trim_window_packets",
        }
    }
}

impl std::fmt::Display for JitterSettingsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            JitterSettingsError::Depth(value) => write!(f, "{value} is not in 1..=25"),
            JitterSettingsError::Max(value) => {
                write!(f, "{value} is not in audio.jitter_depth_packets..=50")
            }
            JitterSettingsError::TrimWindow(value) => {
                write!(f, "{value} is not 0 (never trim) or in 5..=3000")
            }
        }
    }
}

impl std::error::Error for JitterSettingsError {}

/// What the buffer did, since it was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JitterStats {
    /// Packets accepted.
    pub received: u64,
    /// Packets played in order.
    pub played: u64,
    /// Frames whose packet had not arrived when they were due (concealed).
    pub lost: u64,
    /// Packets that arrived after their frame was played or concealed.
    pub late: u64,
    /// Packets received twice.
    pub duplicate: u64,
    /// Packets dropped because the buffer was full.
    pub overflow: u64,
    /// Times the buffer ran dry and pre-buffered again.
    pub underruns: u64,
    /// Packets dropped to trim surplus delay (the next packet played in their place).
    pub trimmed: u64,
}

/// What to play this tick.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Playout<P = Vec<u8>> {
    /// The due packet.
    Packet(P),
    /// The due packet is missing: conceal it (with FEC from `next`, the following packet, when
    /// it is here).
    Lost {
        /// The following packet, if already buffered.
        next: Option<P>,
    },
    /// Not playing (pre-buffering or no stream): play nothing.
    Idle,
}

/// What happened to a pushed packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushOutcome {
    /// Buffered.
    Accepted,
    /// Its frame was already played or concealed.
    Late,
    /// Already buffered.
    Duplicate,
}

/// The jitter buffer.
#[derive(Debug, Clone)]
pub struct JitterBuffer<P = Vec<u8>> {
    settings: JitterSettings,
    packets: BTreeMap<u64, P>,
    next_seq: Option<u64>,
    playing: bool,
    /// Ticks in a row that found more than `depth_packets` buffered.
    surplus_ticks: usize,
    stats: JitterStats,
}

impl<P: Clone> JitterBuffer<P> {
    /// An empty buffer (settings are clamped to depth ≥ 1 and max ≥ depth).
    pub fn new(settings: JitterSettings) -> Self {
        let depth_packets = settings.depth_packets.max(1);
        Self {
            settings: JitterSettings {
                depth_packets,
                max_packets: settings.max_packets.max(depth_packets),
                trim_window_packets: settings.trim_window_packets,
            },
            packets: BTreeMap::new(),
            next_seq: None,
            playing: false,
            surplus_ticks: 0,
            stats: JitterStats::default(),
        }
    }

    /// Packets buffered now.
    pub fn depth(&self) -> usize {
        self.packets.len()
    }

    /// Whether playout is running (not pre-buffering).
    pub fn playing(&self) -> bool {
        self.playing
    }

    /// The counters.
    pub fn stats(&self) -> JitterStats {
        self.stats
    }

    /// Buffers packet `seq`.
    pub fn push(&mut self, seq: u64, payload: P) -> PushOutcome {
        if let Some(next_seq) = self.next_seq
            && seq < next_seq
        {
            if next_seq - seq < RESTART_GAP {
                self.stats.late += 1;
                return PushOutcome::Late;
            }
            // The sender restarted its sequence numbers: start over.
            self.packets.clear();
            self.next_seq = None;
            self.playing = false;
            self.surplus_ticks = 0;
        }
        if self.packets.contains_key(&seq) {
            self.stats.duplicate += 1;
            return PushOutcome::Duplicate;
        }
        self.packets.insert(seq, payload);
        self.stats.received += 1;
        while self.packets.len() > self.settings.max_packets {
            if let Some((oldest, _)) = self.packets.pop_first() {
                self.stats.overflow += 1;
                if self.next_seq.is_some_and(|next| next <= oldest) {
                    self.next_seq = Some(oldest + 1);
                }
            }
        }
        PushOutcome::Accepted
    }

    /// The frame to play this tick.
    pub fn pop(&mut self) -> Playout<P> {
        if !self.playing {
            if self.packets.len() < self.settings.depth_packets {
                return Playout::Idle;
            }
            self.playing = true;
            self.next_seq = self.packets.keys().next().copied();
        }
        let Some(mut seq) = self.next_seq else {
            self.playing = false;
            return Playout::Idle;
        };
        // Packets older than the playout point (after an overflow) are dropped as late.
        while let Some((&first, _)) = self.packets.first_key_value()
            && first < seq
        {
            self.packets.pop_first();
            self.stats.late += 1;
        }
        if self.trim(seq) {
            seq += 1;
        }
        self.next_seq = Some(seq + 1);
        if let Some(payload) = self.packets.remove(&seq) {
            self.stats.played += 1;
            return Playout::Packet(payload);
        }
        self.stats.lost += 1;
        self.surplus_ticks = 0;
        if self.packets.is_empty() {
            // Ran dry: conceal this frame, then pre-buffer again.
            self.stats.underruns += 1;
            self.playing = false;
            return Playout::Lost { next: None };
        }
        Playout::Lost {
            next: self.packets.get(&(seq + 1)).cloned(),
        }
    }

    /// Counts a tick with surplus and, after a whole window of them, drops the due packet `seq`
    /// when the one after it is here to play instead. True when it dropped.
    fn trim(&mut self, seq: u64) -> bool {
        let window = self.settings.trim_window_packets;
        let surplus = self.packets.len() > self.settings.depth_packets
            && self.packets.contains_key(&seq)
            && self.packets.contains_key(&(seq + 1));
        if window == 0 || !surplus {
            self.surplus_ticks = 0;
            return false;
        }
        self.surplus_ticks += 1;
        if self.surplus_ticks < window {
            return false;
        }
        self.surplus_ticks = 0;
        self.packets.remove(&seq);
        self.stats.trimmed += 1;
        true
    }
}

#[cfg(test)]
mod tests;
