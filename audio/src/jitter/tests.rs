//! Tests of the jitter buffer: ordering, loss, lateness, overflow, underrun, restart, and the
//! trimming of surplus delay on simulated arrival traces.

use super::*;

fn buffer(depth_packets: usize, max_packets: usize) -> JitterBuffer {
    JitterBuffer::new(JitterSettings {
        depth_packets,
        max_packets,
        trim_window_packets: 0,
    })
}

fn packet(seq: u64) -> Vec<u8> {
    vec![seq as u8]
}

/// Pops `n` frames and names them: the packet's seq, `L` (lost, no FEC), `F<seq>` (lost with
/// the next packet for FEC) or `-` (idle).
fn play(buffer: &mut JitterBuffer, n: usize) -> Vec<String> {
    (0..n)
        .map(|_| match buffer.pop() {
            Playout::Packet(p) => p[0].to_string(),
            Playout::Lost { next: None } => "L".to_owned(),
            Playout::Lost { next: Some(p) } => format!("F{}", p[0]),
            Playout::Idle => "-".to_owned(),
        })
        .collect()
}

#[test]
fn prebuffers_then_plays_in_order() {
    let mut jb = buffer(2, 6);
    jb.push(0, packet(0));
    assert_eq!(play(&mut jb, 1), ["-"]);
    jb.push(1, packet(1));
    assert_eq!(play(&mut jb, 2), ["0", "1"]);
    assert_eq!(jb.stats().played, 2);
}

#[test]
fn reorders_packets() {
    let mut jb = buffer(3, 6);
    for seq in [2, 0, 1] {
        jb.push(seq, packet(seq));
    }
    assert_eq!(play(&mut jb, 3), ["0", "1", "2"]);
}

#[test]
fn missing_packet_is_lost_with_next_for_fec() {
    let mut jb = buffer(2, 6);
    for seq in [0, 2, 3] {
        jb.push(seq, packet(seq));
    }
    assert_eq!(play(&mut jb, 4), ["0", "F2", "2", "3"]);
    assert_eq!(jb.stats().lost, 1);
}

#[test]
fn late_packet_is_dropped_and_counted() {
    let mut jb = buffer(1, 6);
    jb.push(0, packet(0));
    jb.push(2, packet(2));
    assert_eq!(play(&mut jb, 2), ["0", "F2"]);
    assert_eq!(jb.push(1, packet(1)), PushOutcome::Late);
    assert_eq!(play(&mut jb, 1), ["2"]);
    assert_eq!(jb.stats().late, 1);
}

#[test]
fn duplicate_is_counted_once() {
    let mut jb = buffer(2, 6);
    jb.push(0, packet(0));
    assert_eq!(jb.push(0, packet(0)), PushOutcome::Duplicate);
    assert_eq!(jb.stats().duplicate, 1);
    assert_eq!(jb.depth(), 1);
}

#[test]
fn underrun_conceals_once_then_prebuffers_again() {
    let mut jb = buffer(2, 6);
    jb.push(0, packet(0));
    jb.push(1, packet(1));
    assert_eq!(play(&mut jb, 4), ["0", "1", "L", "-"]);
    assert_eq!(jb.stats().underruns, 1);
    jb.push(3, packet(3));
    jb.push(4, packet(4));
    assert_eq!(play(&mut jb, 2), ["3", "4"]);
}

#[test]
fn overflow_drops_the_oldest_to_bound_latency() {
    let mut jb = buffer(2, 3);
    for seq in 0..6 {
        jb.push(seq, packet(seq));
    }
    assert_eq!(jb.depth(), 3);
    assert_eq!(jb.stats().overflow, 3);
    assert_eq!(play(&mut jb, 3), ["3", "4", "5"]);
}

#[test]
fn sender_restart_starts_over() {
    let mut jb = buffer(1, 6);
    jb.push(1000, packet(1000));
    assert_eq!(play(&mut jb, 1), ["232"]);
    jb.push(0, packet(0));
    assert_eq!(jb.stats().late, 0);
    assert_eq!(play(&mut jb, 1), ["0"]);
}

#[test]
fn settings_are_clamped() {
    let mut jb = buffer(0, 0);
    jb.push(5, packet(5));
    assert_eq!(play(&mut jb, 1), ["5"]);
}

/// What a simulated stream did: per played packet the delay from its send time to its tick,
/// and the buffer's counters.
struct Trace {
    delays_ms: Vec<u64>,
    stats: JitterStats,
}

impl Trace {
    fn mean_delay_ms(&self, from: usize) -> f64 {
        let tail = &self.delays_ms[from.min(self.delays_ms.len())..];
        tail.iter().sum::<u64>() as f64 / tail.len().max(1) as f64
    }
}

/// Sends `n` packets, packet i at 20·i ms arriving `delay_ms(i)` later, into a buffer ticked
/// every 20 ms at phase 7 ms (1 ms resolution).
fn simulate(settings: JitterSettings, n: u64, delay_ms: impl Fn(u64) -> u64) -> Trace {
    let mut jb: JitterBuffer<u64> = JitterBuffer::new(settings);
    let mut arrivals: Vec<(u64, u64)> = (0..n).map(|i| (20 * i + delay_ms(i), i)).collect();
    arrivals.sort_unstable();
    let end = arrivals.last().map_or(0, |a| a.0) + 200;
    let mut next = 0;
    let mut delays_ms = Vec::new();
    for now in 0..end {
        while next < arrivals.len() && arrivals[next].0 <= now {
            jb.push(arrivals[next].1, arrivals[next].1);
            next += 1;
        }
        if now % 20 == 7
            && let Playout::Packet(seq) = jb.pop()
        {
            delays_ms.push(now - 20 * seq);
        }
    }
    Trace {
        delays_ms,
        stats: jb.stats(),
    }
}

fn settings(trim_window_packets: usize) -> JitterSettings {
    JitterSettings {
        trim_window_packets,
        ..JitterSettings::default()
    }
}

#[test]
fn a_stall_and_its_burst_leave_surplus_delay_that_trimming_removes() {
    // 5 ms of network delay, and a 120 ms stall at packet 100: packets 100..106 arrive together.
    let stall = |i: u64| {
        if (100..106).contains(&i) {
            5 + 20 * (106 - i)
        } else {
            5
        }
    };
    let fixed = simulate(settings(0), 1500, stall);
    let trimmed = simulate(settings(DEFAULT_TRIM_WINDOW_PACKETS), 1500, stall);
    // Without trimming the stall's delay stays for good; with it, it is gone within a few
    // windows and nothing else is lost.
    assert!(
        fixed.mean_delay_ms(1000) > 100.0,
        "{}",
        fixed.mean_delay_ms(1000)
    );
    assert!(
        trimmed.mean_delay_ms(1000) < 30.0,
        "{}",
        trimmed.mean_delay_ms(1000)
    );
    assert!(trimmed.stats.trimmed >= 4, "{:?}", trimmed.stats);
    assert_eq!(trimmed.stats.lost, fixed.stats.lost, "{:?}", trimmed.stats);
    assert_eq!(
        trimmed.stats.played + trimmed.stats.trimmed,
        fixed.stats.played,
        "every packet is played or trimmed"
    );
    // One trim per window at most.
    assert!(trimmed.stats.trimmed <= 1500 / DEFAULT_TRIM_WINDOW_PACKETS as u64);
}

#[test]
fn steady_arrivals_are_never_trimmed_and_jitter_keeps_its_margin() {
    let steady = simulate(settings(DEFAULT_TRIM_WINDOW_PACKETS), 1000, |_| 5);
    assert_eq!(steady.stats.trimmed, 0);
    // The one loss is the tick after the stream ends (the buffer cannot know it ended).
    assert_eq!(steady.stats.lost, 1);
    assert_eq!(steady.stats.played, 1000);
    // Random delays of 0..60 ms (a jittery link): trimming must not cost more losses than the
    // fixed buffer has, because a window with a deep arrival never counts as surplus.
    let mut state = 7u64;
    let delays: Vec<u64> = (0..3000)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % 60
        })
        .collect();
    let fixed = simulate(settings(0), 3000, |i| delays[i as usize]);
    let trimmed = simulate(settings(DEFAULT_TRIM_WINDOW_PACKETS), 3000, |i| {
        delays[i as usize]
    });
    assert!(
        trimmed.stats.lost <= fixed.stats.lost + fixed.stats.lost / 10 + 3,
        "fixed {:?} trimmed {:?}",
        fixed.stats,
        trimmed.stats
    );
    assert!(trimmed.mean_delay_ms(0) <= fixed.mean_delay_ms(0) + 1.0);
}

#[test]
fn settings_are_checked_field_by_field() {
    assert_eq!(JitterSettings::default().check(), Ok(()));
    let with = |depth_packets, max_packets, trim_window_packets| JitterSettings {
        depth_packets,
        max_packets,
        trim_window_packets,
    };
    assert_eq!(with(25, 50, 3000).check(), Ok(()));
    assert_eq!(with(1, 1, 0).check(), Ok(()));
    for (settings, key, message) in [
        (
            with(0, 6, 100),
            "audio.jitter_depth_packets",
            "0 is not in 1..=25",
        ),
        (
            with(26, 50, 100),
            "audio.jitter_depth_packets",
            "26 is not in 1..=25",
        ),
        (
            with(4, 3, 100),
            "audio.jitter_max_packets",
            "3 is not in audio.jitter_depth_packets..=50",
        ),
        (
            with(4, 51, 100),
            "audio.jitter_max_packets",
            "51 is not in audio.jitter_depth_packets..=50",
        ),
        (
            with(1, 6, 4),
            "audio.jitter_trim_window_packets",
            "4 is not 0 (never trim) or in 5..=3000",
        ),
        (
            with(1, 6, 3001),
            "audio.jitter_trim_window_packets",
            "3001 is not 0 (never trim) or in 5..=3000",
        ),
    ] {
        let error = settings.check().unwrap_err();
        assert_eq!((error.key(), error.to_string().as_str()), (key, message));
    }
}
