//! Tests of the input assembly: each stream lands in the law's inputs, or ages when unusable.

use std::collections::BTreeMap;

use asha_protocol::Header;
use asha_protocol::geometry::Pose;
use asha_protocol::operator_to_robot::HandFlex;

use super::*;
use crate::config::robot::RobotConfig;
use crate::control::law::LawConfig;

fn law_config() -> LawConfig {
    LawConfig::new(RobotConfig::builtin_demo().unwrap().law).unwrap()
}

fn hand(value: f64, valid: bool) -> HandFlex {
    HandFlex {
        thumb: value,
        index: value,
        middle: value,
        ring: value,
        pinky: value,
        thumb_roll: value,
        spread: value,
        valid,
    }
}

fn gloves(left_valid: bool, right_valid: bool) -> GloveFrame {
    GloveFrame {
        header: Header::new(1, 0),
        left: hand(0.25, left_valid),
        right: hand(0.75, right_valid),
    }
}

fn chest(valid: bool) -> TrackerPose {
    TrackerPose {
        position: [0.0, 0.0, 1.2],
        orientation: [0.0, 0.0, 0.0, 1.0],
        valid,
    }
}

/// A headset yawed 90° about +z, 30 cm above the chest.
fn hmd(valid: bool) -> HmdPose {
    let half = std::f64::consts::FRAC_PI_4;
    HmdPose {
        header: Header::new(1, 0),
        pose: Pose {
            position: [0.0, 0.0, 1.5],
            orientation: [0.0, 0.0, half.sin(), half.cos()],
        },
        valid,
    }
}

fn run(samples: &OperatorSamples<'_>, config: &LawConfig) -> StepInputs {
    let mut inputs = StepInputs::new(config);
    let face_map = face_map(config);
    assemble_streams(samples, &face_map, &mut inputs);
    inputs
}

fn face_map(config: &LawConfig) -> Vec<(FaceChannel, usize)> {
    FaceChannel::ALL
        .iter()
        .enumerate()
        .filter_map(|(idx, channel)| {
            (idx < config.settings().face_weight_names.len()).then_some((*channel, idx))
        })
        .collect()
}

#[test]
fn no_samples_leave_every_stream_without_a_receive_time() {
    let config = law_config();
    let inputs = run(&OperatorSamples::default(), &config);
    for stream in [Stream::Gloves, Stream::Hmd, Stream::Pedals, Stream::Face] {
        assert_eq!(inputs.sample_us[stream.index()], None, "{stream:?}");
    }
}

#[test]
fn a_glove_frame_counts_when_one_hand_is_valid_and_fills_only_that_hand() {
    let config = law_config();
    let frame = gloves(false, true);
    let samples = OperatorSamples {
        gloves: Some(Sample {
            value: &frame,
            rx_us: 42,
        }),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(inputs.sample_us[Stream::Gloves.index()], Some(42));
    assert_eq!(inputs.gloves[Side::Right.index()].raw, [0.75; 7]);
    assert_eq!(inputs.gloves[Side::Left.index()], GloveInput::default());
}

#[test]
fn a_glove_frame_with_no_valid_hand_ages_the_stream() {
    let config = law_config();
    let frame = gloves(false, false);
    let samples = OperatorSamples {
        gloves: Some(Sample {
            value: &frame,
            rx_us: 42,
        }),
        ..OperatorSamples::default()
    };
    assert_eq!(
        run(&samples, &config).sample_us[Stream::Gloves.index()],
        None
    );
}

#[test]
fn the_head_is_taken_relative_to_the_chest() {
    let config = law_config();
    let (frame, chest) = (hmd(true), chest(true));
    let samples = OperatorSamples {
        hmd: Some(Sample {
            value: &frame,
            rx_us: 7,
        }),
        chest: Some(&chest),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(inputs.sample_us[Stream::Hmd.index()], Some(7));
    let [w, x, y, z] = inputs.hmd.orientation_wxyz;
    let half = std::f64::consts::FRAC_PI_4;
    assert!((w - half.cos()).abs() < 1e-12 && (z - half.sin()).abs() < 1e-12);
    assert!(x.abs() < 1e-12 && y.abs() < 1e-12);
}

#[test]
fn the_head_needs_a_valid_headset_and_a_valid_chest() {
    let config = law_config();
    for (hmd_valid, chest_valid, with_chest) in [
        (false, true, true),
        (true, false, true),
        (true, true, false),
    ] {
        let (frame, chest) = (hmd(hmd_valid), chest(chest_valid));
        let samples = OperatorSamples {
            hmd: Some(Sample {
                value: &frame,
                rx_us: 7,
            }),
            chest: with_chest.then_some(&chest),
            ..OperatorSamples::default()
        };
        let inputs = run(&samples, &config);
        assert_eq!(inputs.sample_us[Stream::Hmd.index()], None);
        assert_eq!(inputs.hmd.orientation_wxyz, [1.0, 0.0, 0.0, 0.0]);
    }
}

#[test]
fn pedals_and_their_deadman_pass_through() {
    let config = law_config();
    let frame = PedalFrame {
        header: Header::new(1, 0),
        axes: [0.5, 0.0, 0.25],
        deadman: true,
        buttons: 0,
    };
    let samples = OperatorSamples {
        pedals: Some(Sample {
            value: &frame,
            rx_us: 9,
        }),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(inputs.sample_us[Stream::Pedals.index()], Some(9));
    assert_eq!(inputs.pedals.axes, [0.5, 0.0, 0.25]);
    assert!(inputs.pedals.deadman);
}

#[test]
fn face_weights_land_at_their_mapped_index_and_unmapped_channels_are_ignored() {
    let config = law_config();
    let map = face_map(&config);
    let (mapped_channel, mapped_idx) = map[0];
    let mut weights = BTreeMap::new();
    weights.insert(mapped_channel, 0.8);
    let frame = FaceFrame {
        header: Header::new(1, 0),
        weights,
    };
    let samples = OperatorSamples {
        face: Some(Sample {
            value: &frame,
            rx_us: 11,
        }),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(inputs.sample_us[Stream::Face.index()], Some(11));
    assert_eq!(inputs.face_weights[mapped_idx], 0.8);
    assert_eq!(
        inputs
            .face_weights
            .iter()
            .filter(|weight| **weight != 0.0)
            .count(),
        1
    );
}

#[test]
fn feedback_marks_driver_faults_but_not_open_loop_joints() {
    let readings = [
        JointReading {
            position_rad: Some(0.5),
            temperature_c: Some(40.0),
            load: Some(0.1),
            fault: true,
            ..JointReading::default()
        },
        JointReading {
            position_rad: Some(0.2),
            fault: true,
            open_loop: true,
            ..JointReading::default()
        },
    ];
    let mut feedback = [JointFeedback::default(); 2];
    feedback_from_readings(&readings, &mut feedback);
    assert_eq!(
        feedback[0],
        JointFeedback {
            position_rad: Some(0.5),
            temperature_c: Some(40.0),
            load: Some(0.1),
            driver_fault: true,
        }
    );
    assert!(!feedback[1].driver_fault);
    assert_eq!(feedback[1].position_rad, Some(0.2));
}

fn weight_of(config: &LawConfig, inputs: &StepInputs, channel: FaceChannel) -> f64 {
    let (_, idx) = face_map(config)
        .into_iter()
        .find(|(mapped, _)| *mapped == channel)
        .unwrap();
    inputs.face_weights[idx]
}

fn open_lips() -> LipFrame {
    LipFrame {
        viseme: None,
        jaw_open: 0.7,
        lip_pucker: 0.2,
        lip_corner: 0.1,
    }
}

fn tracker_frame(channels: &[(FaceChannel, f64)]) -> FaceFrame {
    FaceFrame {
        header: Header::new(1, 0),
        weights: channels.iter().copied().collect(),
    }
}

#[test]
fn lip_sync_alone_drives_jaw_and_lips_and_feeds_the_face_watchdog() {
    let config = law_config();
    let lips = open_lips();
    let samples = OperatorSamples {
        lips: Some(Sample {
            value: &lips,
            rx_us: 500,
        }),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(inputs.sample_us[Stream::Face.index()], Some(500));
    assert_eq!(weight_of(&config, &inputs, FaceChannel::JawOpen), 0.7);
    assert_eq!(weight_of(&config, &inputs, FaceChannel::LipPucker), 0.2);
    assert_eq!(weight_of(&config, &inputs, FaceChannel::LipCornerLeft), 0.1);
}

#[test]
fn a_fresh_tracker_wins_and_lip_sync_fills_only_what_it_leaves_out() {
    let config = law_config();
    let lips = open_lips();
    let frame = tracker_frame(&[(FaceChannel::JawOpen, 0.1), (FaceChannel::BlinkLeft, 0.5)]);
    let samples = OperatorSamples {
        face: Some(Sample {
            value: &frame,
            rx_us: 1_000_000,
        }),
        lips: Some(Sample {
            value: &lips,
            rx_us: 1_050_000,
        }),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(inputs.sample_us[Stream::Face.index()], Some(1_000_000));
    assert_eq!(weight_of(&config, &inputs, FaceChannel::JawOpen), 0.1);
    assert_eq!(weight_of(&config, &inputs, FaceChannel::BlinkLeft), 0.5);
    assert_eq!(weight_of(&config, &inputs, FaceChannel::LipPucker), 0.2);
}

#[test]
fn a_stale_tracker_gives_way_to_lip_sync() {
    let config = law_config();
    let lips = open_lips();
    let frame = tracker_frame(&[(FaceChannel::JawOpen, 0.1)]);
    let samples = OperatorSamples {
        face: Some(Sample {
            value: &frame,
            rx_us: 1_000_000,
        }),
        lips: Some(Sample {
            value: &lips,
            rx_us: 1_000_000 + FACE_TRACKER_WINS_US + 1,
        }),
        ..OperatorSamples::default()
    };
    let inputs = run(&samples, &config);
    assert_eq!(
        inputs.sample_us[Stream::Face.index()],
        Some(1_000_000 + FACE_TRACKER_WINS_US + 1)
    );
    assert_eq!(weight_of(&config, &inputs, FaceChannel::JawOpen), 0.7);
}
