//! Tests of the endpoint syntax and the WAV source and sink.

use super::*;

fn check(text: &str, expected: Option<Endpoint>) {
    assert_eq!(text.parse::<Endpoint>().ok(), expected, "{text}");
}

#[test]
fn endpoint_none() {
    check("none", Some(Endpoint::None));
}
#[test]
fn endpoint_tone() {
    check("tone:440", Some(Endpoint::Tone(440.0)));
}
#[test]
fn endpoint_tone_out_of_range() {
    check("tone:5", None);
}
#[test]
fn endpoint_wav() {
    check("wav:a.wav", Some(Endpoint::Wav("a.wav".into())));
}
#[test]
fn endpoint_device_named() {
    check("device:hw:1", Some(Endpoint::Device(Some("hw:1".into()))));
}
#[test]
fn endpoint_garbage() {
    check("speaker", None);
}

#[test]
fn wav_sink_then_source_round_trips_and_resamples() {
    let dir = std::env::temp_dir().join(format!("asha-wav-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tone.wav");
    let mut tone = ToneSource::new(1000.0);
    let mut sink = WavSink::create(&path).unwrap();
    let mut frame = frame_buffer();
    for _ in 0..5 {
        tone.read_frame(&mut frame).unwrap();
        sink.write_frame(&frame).unwrap();
    }
    sink.finish().unwrap();
    let samples = read_wav(&path).unwrap();
    assert_eq!(samples.len(), 5 * FRAME_SAMPLES);
    assert!((samples[12] - frame_at(12)).abs() < 1e-3);
    let half = resample_linear(&samples, 48_000, 24_000);
    assert_eq!(half.len(), samples.len() / 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn frame_at(idx: usize) -> f32 {
    (0.3 * (std::f64::consts::TAU * 1000.0 * idx as f64 / 48_000.0).sin()) as f32
}

#[test]
fn missing_wav_names_the_file() {
    let error = read_wav(Path::new("/nonexistent/speech.wav")).unwrap_err();
    assert!(error.to_string().contains("/nonexistent/speech.wav"));
}

#[cfg(not(feature = "device"))]
#[test]
fn device_without_the_feature_says_so() {
    let error = open_source(&Endpoint::Device(Some("hw:3".into())))
        .err()
        .unwrap();
    assert!(error.to_string().contains("hw:3"), "{error}");
    assert!(error.to_string().contains("audio-device"), "{error}");
}
