//! Tests of the jitter buffer: ordering, loss, lateness, overflow, underrun and restart.

use super::*;

fn buffer(depth_packets: usize, max_packets: usize) -> JitterBuffer {
    JitterBuffer::new(JitterSettings {
        depth_packets,
        max_packets,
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
