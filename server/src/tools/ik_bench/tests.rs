//! Tests of `ik_bench`: targets parsing errors, generation round trip, an end-to-end run.

use super::*;
use expect_test::expect;

const OPEN_ARMS: &str = include_str!("../../../../config/open_arms.urdf");

fn chain() -> Chain {
    Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap()
}

fn check_parse_error(text: &str, expected: expect_test::Expect) {
    let error = parse_targets(text, 2).unwrap_err();
    expected.assert_eq(&format!("{error:#}"));
}

#[test]
fn bad_target_rows_give_clear_errors() {
    check_parse_error(
        "0,0,0,0,0,0,1,0\n",
        expect!["line 1: expected 9 values (x,y,z,qx,qy,qz,qw and 2 seed values), got 8"],
    );
    check_parse_error(
        "0,0,0,0,0,0,1,0,0\n0,0,x,0,0,0,1,0,0\n",
        expect!["line 2, column 3: `x` is not a number: invalid float literal"],
    );
    check_parse_error(
        "0,0,0,0,0,0,2,0,0\n",
        expect!["line 1: target quaternion is not unit length (norm 2)"],
    );
    check_parse_error(
        "NaN,0,0,0,0,0,1,0,0\n",
        expect!["line 1: target pose is not finite"],
    );
    check_parse_error(
        "0,0,0,0,0,0,1,0,inf\n",
        expect!["line 1: seed value 2 is not finite"],
    );
    check_parse_error("\n", expect!["no target rows"]);
}

#[test]
fn generated_targets_are_fk_of_samples_within_limits() {
    let chain = chain();
    for (q, seed) in generate_samples(&chain, 50, 1, true) {
        assert!(
            q.iter()
                .zip(chain.limits())
                .all(|(value, limits)| limits.contains(*value))
        );
        assert_eq!(seed.len(), 7);
        assert!(verify(&chain, &chain.fk(&q).unwrap(), &q, 1e-9));
    }
    let path = generate_trajectory(&chain, 200, 1);
    let largest_step = path
        .windows(2)
        .flat_map(|pair| pair[0].0.iter().zip(&pair[1].0).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    assert!(largest_step < 0.02, "{largest_step}");
}

#[test]
fn run_writes_one_result_row_per_target_and_a_summary() {
    let dir = std::env::temp_dir().join(format!("asha-ik-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("arm.urdf");
    std::fs::write(&urdf, OPEN_ARMS).unwrap();
    let targets = dir.join("targets.csv");
    let results = dir.join("results.csv");
    let mut args = IkBenchArgs {
        urdf,
        base: "R_clavicle_link".into(),
        tip: "R_hand_palm_link".into(),
        targets: None,
        mode: None,
        timeout_ms: 5.0,
        eps: 1e-5,
        max_iterations: 20_000,
        deterministic: true,
        max_jump: 0.1,
        recovery_attempts: 24,
        recovery_margin_weight: 0.5,
        posture_hint: false,
        posture_weight: None,
        lookahead: 40,
        lookahead_every: 5,
        lookahead_candidates: 10,
        elbow_hint: false,
        elbow_noise_m: 0.0,
        elbow_lag_rows: 0,
        elbow_joint: 3,
        preview: false,
        rate_hz: 100.0,
        generate: Some(20),
        seed: 3,
        trajectory: true,
        random_seeds: false,
        human: false,
        collision: None,
        collision_root: "torso_link".into(),
        out: targets.clone(),
    };
    let mut summary = Vec::new();
    run(&args, &mut summary).unwrap();
    for mode in [Mode::Oneshot, Mode::Tracking] {
        args.generate = None;
        args.trajectory = false;
        args.targets = Some(targets.clone());
        args.mode = Some(mode);
        args.out = results.clone();
        summary.clear();
        run(&args, &mut summary).unwrap();
        let json: serde_json::Value = serde_json::from_slice(&summary).unwrap();
        assert_eq!(json["targets"], 20);
        assert_eq!(json["solve_rate"], 1.0);
        if mode == Mode::Tracking {
            assert_eq!(json["jump_rad"]["over_limit"], 0);
        }
        let text = std::fs::read_to_string(&results).unwrap();
        assert_eq!(text.lines().count(), 20);
        assert!(
            text.lines()
                .all(|line| line.starts_with("1,") && line.split(',').count() == 10)
        );
    }
    args.base = "nope".into();
    expect!["cannot build chain nope -> R_hand_palm_link: unknown link `nope`"]
        .assert_eq(&format!("{:#}", run(&args, &mut summary).unwrap_err()));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn elbow_noise_is_smooth_with_the_requested_rms() {
    let noise = ElbowNoise::new(7, 0.02);
    let samples: Vec<Vector3<f64>> = (0..100_000)
        .map(|idx| noise.at(idx as f64 * 0.01))
        .collect();
    for axis in 0..3 {
        let mean_square = samples
            .iter()
            .map(|offset| offset[axis].powi(2))
            .sum::<f64>()
            / samples.len() as f64;
        let rms = mean_square.sqrt();
        assert!((rms - 0.02).abs() < 0.004, "axis {axis}: rms {rms}");
    }
    // At most 1 Hz: a 10 ms sample moves it by at most 2π · 1 Hz · 0.01 s · amplitude.
    let largest_step = samples
        .windows(2)
        .map(|pair| (pair[1] - pair[0]).amax())
        .fold(0.0, f64::max);
    assert!(largest_step < std::f64::consts::TAU * 0.01 * 3.0 * 0.02 / 1.5_f64.sqrt());
    assert_eq!(ElbowNoise::new(7, 0.0).at(1.23), Vector3::zeros());
}

/// How a segment test tracks.
#[derive(Clone, Copy, PartialEq)]
enum Tracker {
    Plain,
    Lookahead,
    Preview,
}

/// Tracks `rows` from the first row's true configuration, checking the jump limit, the joint
/// limits and the tolerance of every tight step; returns the rows that missed the tight stage.
fn segment_misses(chain: &Chain, rows: &[(Vec<f64>, Vec<f64>)], tracker: Tracker) -> Vec<usize> {
    let mut solver = TrackingSolver::new(chain.clone(), TrackingConfig::default()).unwrap();
    let mut lookahead = ik::Lookahead::new(chain.dof(), ik::LookaheadConfig::default()).unwrap();
    let horizon = lookahead.config().horizon_steps;
    let targets: Vec<Isometry3<f64>> = rows
        .iter()
        .map(|(truth, _)| chain.fk(truth).unwrap())
        .collect();
    let mut current = rows[0].0.clone();
    let mut out = vec![0.0; chain.dof()];
    let mut misses = Vec::new();
    for (row_idx, target) in targets.iter().enumerate() {
        let time_s = row_idx as f64 * 0.01;
        let preview =
            &targets[(row_idx + 1).min(targets.len())..(row_idx + 1 + horizon).min(targets.len())];
        let report = match tracker {
            Tracker::Plain => solver.solve(target, &current, &mut out, &ik::NoClock),
            Tracker::Lookahead => lookahead.track(
                &mut solver,
                target,
                time_s,
                &current,
                &mut out,
                &ik::NoClock,
            ),
            Tracker::Preview => lookahead.track_with_preview(
                &mut solver,
                target,
                time_s,
                preview,
                &current,
                &mut out,
                &ik::NoClock,
            ),
        }
        .unwrap();
        let jump = out
            .iter()
            .zip(&current)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(jump <= 0.1 + 1e-12, "row {row_idx}: jump {jump}");
        assert!(
            out.iter()
                .zip(chain.limits())
                .all(|(value, limits)| limits.contains(*value)),
            "row {row_idx}: outside the limits"
        );
        if report.stage == Stage::Tight {
            assert!(verify(chain, target, &out, 1e-5), "row {row_idx}");
        } else {
            misses.push(row_idx);
        }
        current.copy_from_slice(&out);
    }
    misses
}

/// Regression on a recorded failure of the benchmark path (seed 7, rows 1594–1609): near the
/// shoulder gimbal (roll ≈ 90°) the exact solution sweeps the shoulder pitch by 1.6 rad, faster
/// than the jump limit allows. The plain tracker must stay within the jump limit on every step,
/// regain the tight stage right after, and keep its misses on the first 1700 rows bounded (63
/// with this solver, so the bound guards against a regression).
#[test]
fn recorded_gimbal_segment_stays_jump_limited_and_recovers() {
    let chain = chain();
    let rows = generate_trajectory(&chain, 1700, 7);
    let misses = segment_misses(&chain, &rows, Tracker::Plain);
    assert!(misses.contains(&1600), "the recorded miss is reproduced");
    assert!(
        misses.iter().all(|row| !(1612..1630).contains(row)),
        "tight again after the sweep: {misses:?}"
    );
    assert!(misses.len() <= 70, "{} misses: {misses:?}", misses.len());
}

/// The same segment with the look-ahead: extrapolating the hand path and steering the elbow
/// away from the vanishing arc avoids part of the misses (37 of 63); given the true coming
/// targets (a known path) it avoids all of them. Still never a jump beyond the limit.
#[test]
fn lookahead_avoids_misses_on_the_recorded_segment() {
    let chain = chain();
    let rows = generate_trajectory(&chain, 1700, 7);
    let plain = segment_misses(&chain, &rows, Tracker::Plain).len();
    let predicted = segment_misses(&chain, &rows, Tracker::Lookahead).len();
    let known = segment_misses(&chain, &rows, Tracker::Preview);
    assert!(
        predicted + 15 <= plain,
        "look-ahead {predicted} vs plain {plain} misses"
    );
    assert!(known.is_empty(), "with the true preview: {known:?}");
}

#[test]
fn human_motion_is_smooth_reachable_and_pauses() {
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let rows = generate_human(&chain, 3000, 5);
    assert_eq!(rows.len(), 3000);
    let mut still = 0;
    let mut peak_hand_speed: f64 = 0.0;
    for pair in rows.windows(2) {
        let (a, b) = (&pair[0].0, &pair[1].0);
        let step = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        // At most 2 rad/s (×1.0 margin for the discretisation) at 100 Hz.
        assert!(step <= 0.0201, "joint step {step}");
        if step == 0.0 {
            still += 1;
        }
        let hand = |q: &[f64]| chain.fk(q).unwrap().translation.vector;
        peak_hand_speed = peak_hand_speed.max((hand(b) - hand(a)).norm() / 0.01);
        for (value, limits) in b.iter().zip(chain.limits()) {
            assert!(limits.contains(*value));
        }
    }
    assert!(still > 300, "pauses: {still} still rows");
    // The chord of each reach peaks at 0.4–1.0 m/s; the joint-space path is curved and faster.
    assert!(
        peak_hand_speed <= 1.6 && peak_hand_speed > 0.2,
        "{peak_hand_speed} m/s"
    );
}

#[test]
fn tracking_with_the_collision_model_reports_it() {
    let dir = std::env::temp_dir().join(format!("asha-ik-bench-collision-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("arm.urdf");
    std::fs::write(&urdf, OPEN_ARMS).unwrap();
    let collision = dir.join("collision.toml");
    std::fs::write(&collision, crate::ik::collision_tests_config()).unwrap();
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let targets = dir.join("targets.csv");
    write_targets(&chain, &targets, &generate_human(&chain, 50, 1)).unwrap();
    let args = IkBenchArgs {
        urdf,
        base: "R_clavicle_link".into(),
        tip: "R_hand_palm_link".into(),
        targets: Some(targets),
        mode: Some(Mode::Tracking),
        timeout_ms: 5.0,
        eps: 1e-5,
        max_iterations: 20_000,
        deterministic: true,
        max_jump: 0.1,
        recovery_attempts: 24,
        recovery_margin_weight: 0.5,
        posture_hint: false,
        posture_weight: None,
        lookahead: 40,
        lookahead_every: 5,
        lookahead_candidates: 10,
        elbow_hint: false,
        elbow_noise_m: 0.0,
        elbow_lag_rows: 0,
        elbow_joint: 3,
        preview: false,
        rate_hz: 100.0,
        generate: None,
        seed: 3,
        trajectory: false,
        random_seeds: false,
        human: false,
        collision: Some(collision),
        collision_root: "torso_link".into(),
        out: dir.join("results.csv"),
    };
    let mut summary = Vec::new();
    run(&args, &mut summary).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&summary).unwrap();
    assert!(json["collision"]["collision_limited"].is_u64(), "{json}");
    std::fs::remove_dir_all(&dir).ok();
}
