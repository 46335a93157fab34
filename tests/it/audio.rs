//! Audio and lip sync end to end: the station sends a WAV of (synthesised) speech on
//! `operator/audio`, the robot plays it and its jaw follows the syllables in `robot/joint_state`
//! and rests in silence; the robot's `robot/audio` reaches the station's WAV sink.

use std::time::Duration;

use asha_operator::media::audio::codec::FRAME_SAMPLES;
use asha_operator::media::audio::source::{AudioSink, WavSink, read_wav};
use asha_protocol::robot_to_operator::{JointState, Status};
use asha_tests::{Client, Proc};

const WAIT: Duration = Duration::from_secs(20);
const RATE: f64 = 48_000.0;

/// An "a" (F1 730 Hz, F2 1090 Hz): a 120 Hz pulse train through two resonators.
fn vowel_a(n_samples: usize) -> Vec<f32> {
    let period = (RATE / 120.0) as usize;
    let mut out = vec![0.0f64; n_samples];
    for (formant, bandwidth, weight) in [(730.0, 80.0, 1.0), (1090.0, 100.0, 0.6)] {
        let r = (-std::f64::consts::PI * bandwidth / RATE).exp();
        let a1 = 2.0 * r * (std::f64::consts::TAU * formant / RATE).cos();
        let (mut y1, mut y2) = (0.0, 0.0);
        for (idx, out) in out.iter_mut().enumerate() {
            let x = if idx % period == 0 { 1.0 } else { 0.0 };
            let y = (1.0 - r) * x + a1 * y1 - r * r * y2;
            y2 = y1;
            y1 = y;
            *out += weight * y;
        }
    }
    let rms = (out.iter().map(|v| v * v).sum::<f64>() / n_samples as f64).sqrt();
    out.iter().map(|v| (v / rms * 0.1) as f32).collect()
}

/// 1 s of silence, three 0.5 s syllables "a" with 0.3 s closures, then 4 s of silence.
fn write_speech(path: &std::path::Path) {
    let mut samples = vec![0.0f32; 48_000];
    for _ in 0..3 {
        samples.extend(vowel_a(24_000));
        samples.extend(vec![0.0f32; 14_400]);
    }
    samples.extend(vec![0.0f32; 4 * 48_000]);
    let mut sink = WavSink::create(path).unwrap();
    for frame in samples.chunks(FRAME_SAMPLES) {
        sink.write_frame(frame).unwrap();
    }
    sink.finish().unwrap();
}

fn jaw(state: &JointState) -> Option<f64> {
    state
        .joints
        .iter()
        .find(|joint| joint.name == "jaw_joint")
        .map(|joint| joint.position)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn station_speech_moves_the_jaw_and_robot_audio_reaches_the_station() {
    let _serial = asha_tests::serial().await;
    let dir = std::env::temp_dir().join(format!("asha-audio-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let speech = dir.join("speech.wav");
    let heard = dir.join("heard.wav");
    write_speech(&speech);

    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    let observer = Client::connect(&endpoint, "audio-observer").await.unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    assert!(statuses.latest(WAIT).is_some(), "robot status");
    let joints = observer.subscribe::<JointState>().await.unwrap();

    let config = format!("{}/../config/operator.toml", env!("CARGO_MANIFEST_DIR"));
    let speech_arg = speech.to_str().unwrap().to_owned();
    let heard_arg = heard.to_str().unwrap().to_owned();
    let mut station = Proc::spawn(
        "asha-operator",
        &[
            "run",
            "--config",
            &config,
            "--connect",
            &endpoint,
            "--robot",
            asha_tests::DEMO_ROBOT,
            "--client-id",
            "audio-station",
            "--no-tui",
            "--source-all",
            "scripted",
            "--source",
            "face=off",
            "--script",
            "wave",
            "--audio-in",
            &speech_arg,
            "--audio-out",
            &heard_arg,
            "--duration-s",
            "14",
        ],
    );
    let opened = joints.wait_for(WAIT, |state| jaw(state).is_some_and(|jaw| jaw > 0.1));
    assert!(
        opened.is_some(),
        "the jaw opens while the station speaks; station log:\n{}",
        station.output()
    );
    let rested = joints.wait_for(WAIT, |state| jaw(state).is_some_and(|jaw| jaw.abs() < 0.01));
    assert!(
        rested.is_some(),
        "the jaw rests in the silence after the speech"
    );
    // The robot's status counts the pilot's audio (docs/protocol.md §7.6 AudioStatus).
    let counted = statuses.wait_for(WAIT, |status| {
        status
            .audio
            .as_ref()
            .is_some_and(|audio| audio.received > 100 && audio.played > 100 && audio.sent > 100)
    });
    let audio = counted
        .and_then(|status| status.audio)
        .expect("the status counts operator/audio and robot/audio");
    assert_eq!(audio.rejected, 0, "{audio:?}");
    assert_eq!(audio.decode_errors, 0, "{audio:?}");
    let exit = station
        .wait_exit(WAIT)
        .expect("the station stops after its duration");
    assert!(exit.success(), "station log:\n{}", station.output());
    let output = station.output();
    assert!(output.contains("audio"), "{output}");
    let samples = read_wav(&heard).unwrap();
    assert!(
        samples.len() >= 5 * 48_000,
        "robot audio reached the station's wav sink: {} samples",
        samples.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
