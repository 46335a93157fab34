//! Tests of the viseme estimator on synthesised vowels, murmurs, noise and silence.

use super::*;

const RATE: u32 = 48_000;
const BLOCK: usize = 960;

/// A two-pole resonator at `frequency_hz` with `bandwidth_hz`.
fn resonate(input: &[f64], frequency_hz: f64, bandwidth_hz: f64) -> Vec<f64> {
    let rate = f64::from(RATE);
    let r = (-std::f64::consts::PI * bandwidth_hz / rate).exp();
    let a1 = 2.0 * r * (std::f64::consts::TAU * frequency_hz / rate).cos();
    let a2 = -r * r;
    let gain = 1.0 - r;
    let (mut y1, mut y2) = (0.0, 0.0);
    input
        .iter()
        .map(|x| {
            let y = gain * x + a1 * y1 + a2 * y2;
            y2 = y1;
            y1 = y;
            y
        })
        .collect()
}

/// A synthetic vowel: a 120 Hz pulse train through formant resonators (F1, F2, F3 = 2500 Hz),
/// normalised to `level` RMS.
fn vowel(f1_hz: f64, f2_hz: f64, n_samples: usize, level: f64) -> Vec<f32> {
    let period = (f64::from(RATE) / 120.0) as usize;
    let pulses: Vec<f64> = (0..n_samples)
        .map(|i| if i % period == 0 { 1.0 } else { 0.0 })
        .collect();
    let mut signal = resonate(&pulses, f1_hz, 80.0);
    for (formant, bandwidth) in [(f2_hz, 100.0), (2500.0, 150.0)] {
        let filtered = resonate(&pulses, formant, bandwidth);
        let weight = 700.0 / formant;
        for (out, value) in signal.iter_mut().zip(filtered) {
            *out += weight * value;
        }
    }
    normalise(&signal, level)
}

/// A nasal murmur: the pulse train through one 250 Hz resonance.
fn murmur(n_samples: usize, level: f64) -> Vec<f32> {
    let period = (f64::from(RATE) / 120.0) as usize;
    let pulses: Vec<f64> = (0..n_samples)
        .map(|i| if i % period == 0 { 1.0 } else { 0.0 })
        .collect();
    normalise(
        &resonate(&resonate(&pulses, 250.0, 60.0), 250.0, 60.0),
        level,
    )
}

/// White noise (an "s").
fn hiss(n_samples: usize, level: f64) -> Vec<f32> {
    let mut rng = fastrand::Rng::with_seed(7);
    let noise: Vec<f64> = (0..n_samples).map(|_| rng.f64() * 2.0 - 1.0).collect();
    normalise(&noise, level)
}

fn normalise(signal: &[f64], level: f64) -> Vec<f32> {
    let rms = (signal.iter().map(|v| v * v).sum::<f64>() / signal.len() as f64).sqrt();
    signal.iter().map(|v| (v / rms * level) as f32).collect()
}

fn silence(n_samples: usize) -> Vec<f32> {
    vec![0.0; n_samples]
}

/// The viseme of the middle block of `signal`.
fn viseme_of(signal: &[f32]) -> Viseme {
    let mid = signal.len() / 2 / BLOCK * BLOCK;
    classify(
        &features(&signal[mid..mid + BLOCK], RATE),
        &LipSettings::default(),
    )
    .0
}

fn check(signal: Vec<f32>, expected: Viseme) {
    let mid = signal.len() / 2 / BLOCK * BLOCK;
    assert_eq!(
        viseme_of(&signal),
        expected,
        "{:?}",
        features(&signal[mid..mid + BLOCK], RATE)
    );
}

#[test]
fn a_is_open() {
    check(vowel(730.0, 1090.0, 4 * BLOCK, 0.1), Viseme::Open);
}
#[test]
fn o_is_rounded() {
    check(vowel(570.0, 840.0, 4 * BLOCK, 0.1), Viseme::Rounded);
}
#[test]
fn u_is_rounded() {
    check(vowel(300.0, 870.0, 4 * BLOCK, 0.1), Viseme::Rounded);
}
#[test]
fn e_is_spread() {
    check(vowel(530.0, 1840.0, 4 * BLOCK, 0.1), Viseme::Spread);
}
#[test]
fn i_is_spread() {
    check(vowel(270.0, 2290.0, 4 * BLOCK, 0.1), Viseme::Spread);
}
#[test]
fn murmur_is_closed() {
    check(murmur(4 * BLOCK, 0.1), Viseme::Closed);
}
#[test]
fn hiss_is_spread() {
    check(hiss(4 * BLOCK, 0.05), Viseme::Spread);
}
#[test]
fn silence_is_rest() {
    check(silence(4 * BLOCK), Viseme::Rest);
}
#[test]
fn quiet_noise_is_rest() {
    check(hiss(4 * BLOCK, 0.001), Viseme::Rest);
}

fn run(estimator: &mut LipEstimator, signal: &[f32]) -> Vec<LipFrame> {
    signal
        .chunks(BLOCK)
        .map(|block| estimator.estimate(Some(block), RATE))
        .collect()
}

#[test]
fn a_opens_the_jaw_wider_than_i() {
    let mut estimator = LipEstimator::new(LipSettings::default());
    let a = run(&mut estimator, &vowel(730.0, 1090.0, 10 * BLOCK, 0.1));
    let mut estimator = LipEstimator::new(LipSettings::default());
    let i = run(&mut estimator, &vowel(270.0, 2290.0, 10 * BLOCK, 0.1));
    let (a, i) = (a.last().unwrap(), i.last().unwrap());
    assert!(a.jaw_open > 0.6, "{a:?}");
    assert!(a.jaw_open > 2.0 * i.jaw_open, "{a:?} {i:?}");
    assert!(i.lip_corner > 0.4, "{i:?}");
}

#[test]
fn u_puckers() {
    let mut estimator = LipEstimator::new(LipSettings::default());
    let u = run(&mut estimator, &vowel(300.0, 870.0, 10 * BLOCK, 0.1));
    assert!(u.last().unwrap().lip_pucker > 0.6, "{:?}", u.last());
}

/// "ba-pa-ma": a stop closure (silence), a vowel, a closure, a vowel, a murmur, a vowel, then
/// silence; the jaw opens in every vowel and closes in every closure, and rests at the end.
#[test]
fn syllables_open_and_close_the_jaw_in_step_and_rest_in_silence() {
    let mut signal = Vec::new();
    let segments: [(&str, Vec<f32>); 7] = [
        ("closure", silence(5 * BLOCK)),
        ("a", vowel(730.0, 1090.0, 8 * BLOCK, 0.1)),
        ("closure", silence(5 * BLOCK)),
        ("a", vowel(730.0, 1090.0, 8 * BLOCK, 0.1)),
        ("m", murmur(5 * BLOCK, 0.05)),
        ("a", vowel(730.0, 1090.0, 8 * BLOCK, 0.1)),
        ("silence", silence(20 * BLOCK)),
    ];
    let mut bounds = Vec::new();
    for (name, segment) in &segments {
        let from = signal.len() / BLOCK;
        signal.extend_from_slice(segment);
        bounds.push((*name, from, signal.len() / BLOCK));
    }
    let mut estimator = LipEstimator::new(LipSettings::default());
    let frames = run(&mut estimator, &signal);
    for (name, from, to) in bounds {
        // The last block of a segment shows where the smoothing has settled.
        let settled = frames[to - 1];
        match name {
            "a" => assert!(settled.jaw_open > 0.6, "{name} at {from}: {settled:?}"),
            _ => assert!(settled.jaw_open < 0.1, "{name} at {from}: {settled:?}"),
        }
    }
    assert!(frames.last().unwrap().at_rest(), "{:?}", frames.last());
}

#[test]
fn no_block_rests() {
    let mut estimator = LipEstimator::new(LipSettings::default());
    run(&mut estimator, &vowel(730.0, 1090.0, 5 * BLOCK, 0.1));
    for _ in 0..20 {
        estimator.estimate(None, RATE);
    }
    assert!(estimator.current().at_rest());
}

#[test]
fn odd_blocks_never_panic() {
    let mut estimator = LipEstimator::new(LipSettings::default());
    for block in [vec![], vec![1.0], vec![f32::NAN; 480], vec![1e30; 960]] {
        let frame = estimator.estimate(Some(&block), RATE);
        assert!(frame.jaw_open.is_finite());
    }
    let frame = estimator.estimate(Some(&[0.5; 480]), 0);
    assert!(frame.jaw_open.is_finite());
}

/// Real speech: espeak-ng (Debian's `espeak-ng`, which `./test.sh` installs) says "pa pa pa.
/// ma ma ma." at 22.05 kHz, read at 48 kHz as the robot plays it. The syllables are found from the
/// sound alone (blocks within 12 dB of the loudest, gaps of one block merged); the jaw must open
/// in each of them and close between them (the stops' closures and the murmurs of `m`, which
/// must show as closed lips), and rest in the silence after.
#[cfg(feature = "media")]
#[test]
fn espeak_speech_opens_and_closes_the_jaw_in_step_and_rests_after() {
    let dir = std::env::temp_dir().join(format!("asha-lips-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let wav = dir.join("pa-ma.wav");
    let status = std::process::Command::new("espeak-ng")
        .args(["-v", "en", "-s", "130", "-w"])
        .arg(&wav)
        .arg("pa pa pa. ma ma ma.")
        .status()
        .expect("espeak-ng runs (apt-get install espeak-ng; ./test.sh installs it)");
    assert!(status.success(), "espeak-ng: {status}");
    let mut speech = asha_audio::source::read_wav(&wav).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    speech.extend(silence(50 * BLOCK));

    let levels: Vec<f64> = speech
        .chunks(BLOCK)
        .map(|block| features(block, RATE).level_db)
        .collect();
    let loudest = levels.iter().copied().fold(f64::MIN, f64::max);
    let loud: Vec<bool> = levels.iter().map(|level| *level > loudest - 12.0).collect();
    // Syllables: runs of loud blocks, a one-block gap merged.
    let mut syllables: Vec<(usize, usize)> = Vec::new();
    for (idx, is_loud) in loud.iter().enumerate() {
        if !is_loud {
            continue;
        }
        match syllables.last_mut() {
            Some((_, end)) if idx <= *end + 2 => *end = idx + 1,
            _ => syllables.push((idx, idx + 1)),
        }
    }
    let mut estimator = LipEstimator::new(LipSettings::default());
    let frames = run(&mut estimator, &speech);
    let trace: Vec<String> = frames
        .iter()
        .zip(&levels)
        .map(|(frame, level)| format!("{level:.0}dB {:.2} {:?}", frame.jaw_open, frame.viseme))
        .collect();
    if std::env::var_os("ASHA_LIPS_TRACE").is_some() {
        for (idx, block) in speech.chunks(BLOCK).enumerate() {
            eprintln!("{idx}: {} {:?}", trace[idx], features(block, RATE));
        }
    }
    assert_eq!(syllables.len(), 6, "syllables {syllables:?}\n{trace:#?}");
    // Open in every syllable (the smoothing lags by a block or two) ...
    for &(from, to) in &syllables {
        let peak = frames[from..(to + 2).min(frames.len())]
            .iter()
            .map(|frame| frame.jaw_open)
            .fold(0.0, f64::max);
        assert!(
            peak > 0.4,
            "syllable {from}..{to} opened to {peak:.2}\n{trace:#?}"
        );
    }
    // ... and closing between them: at least halfway down from the smaller neighbouring peak.
    for pair in syllables.windows(2) {
        let (first, second) = (pair[0], pair[1]);
        let peak_of = |(from, to): (usize, usize)| {
            frames[from..to]
                .iter()
                .map(|frame| frame.jaw_open)
                .fold(0.0, f64::max)
        };
        let gap = frames[first.1..second.0 + 1]
            .iter()
            .map(|frame| frame.jaw_open)
            .fold(1.0, f64::min);
        let around = peak_of(first).min(peak_of(second));
        assert!(
            gap < 0.5 * around,
            "between {first:?} and {second:?} the jaw stayed at {gap:.2} (peaks {around:.2})\n{trace:#?}"
        );
    }
    // The murmur of each `m` (before the 4th, 5th and 6th syllables) closes the lips.
    for pair in syllables.windows(2).skip(2) {
        assert!(
            frames[pair[0].1..pair[1].0 + 1]
                .iter()
                .any(|frame| frame.viseme == Some(Viseme::Closed)),
            "no closed lips between {:?} and {:?}\n{trace:#?}",
            pair[0],
            pair[1]
        );
    }
    assert!(frames.last().unwrap().at_rest(), "{:?}", frames.last());
}
