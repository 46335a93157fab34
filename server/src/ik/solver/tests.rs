//! Tests of `ik::solver`: reported solutions are within limits and tolerance (property tests on
//! three arms), determinism, stages and flags, budgets, and bad inputs.

use super::*;
use crate::ik::model::tests::{GEN3, IIWA, OPEN_ARMS, PANDA, UR5};
use crate::ik::pose_error_target_frame;
use expect_test::expect;
use proptest::prelude::{ProptestConfig, prop_assert, proptest};

pub(crate) fn open_arms_right() -> Chain {
    Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap()
}

fn sample(chain: &Chain, rng: &mut Rng) -> Vec<f64> {
    chain
        .limits()
        .iter()
        .map(|limits| {
            let (lower, upper) = limits.sampling_range();
            rng.uniform(lower, upper)
        })
        .collect()
}

fn mid(chain: &Chain) -> Vec<f64> {
    chain.mid_limits().as_slice()[..chain.dof()].to_vec()
}

/// Checks the solver's claims independently: limits always, tolerance when it says Tight.
fn check_claims(chain: &Chain, target: &Isometry3<f64>, q: &[f64], report: &SolveReport, eps: f64) {
    for (value, limits) in q.iter().zip(chain.limits()) {
        assert!(limits.contains(*value), "{value} outside {limits:?}");
    }
    if report.stage == Stage::Tight {
        let error = pose_error_target_frame(target, &chain.fk(q).unwrap());
        assert!(
            error.iter().all(|component| component.abs() <= eps),
            "{error:?}"
        );
    }
}

fn solve_rate(chain: Chain, n_targets: usize) -> f64 {
    let solver = Solver::new(chain, SolverConfig::default()).unwrap();
    let chain = solver.chain();
    let mut rng = Rng::new(7);
    let seed = mid(chain);
    let mut out = vec![0.0; chain.dof()];
    let mut solved = 0;
    for _ in 0..n_targets {
        let target = chain.fk(&sample(chain, &mut rng)).unwrap();
        let report = solver.solve(&target, &seed, &mut out, &NoClock).unwrap();
        check_claims(chain, &target, &out, &report, 1e-5);
        solved += usize::from(report.stage == Stage::Tight);
    }
    solved as f64 / n_targets as f64
}

#[test]
fn solves_random_reachable_targets_on_five_arms() {
    // Not a benchmark (see benches/ik.rs); a deterministic sanity check with the iteration cap.
    assert!(solve_rate(open_arms_right(), 300) >= 0.99);
    assert!(solve_rate(Chain::from_urdf_str(IIWA, "world", "tool0").unwrap(), 300) >= 0.99);
    assert!(solve_rate(Chain::from_urdf_str(PANDA, "base", "tool0").unwrap(), 300) >= 0.99);
    assert!(solve_rate(Chain::from_urdf_str(GEN3, "base", "tool0").unwrap(), 300) >= 0.99);
    assert!(
        solve_rate(
            Chain::from_urdf_str(UR5, "base_link", "ee_link").unwrap(),
            300
        ) >= 0.99
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn solutions_respect_limits_and_tolerance(
        q in proptest::collection::vec(0.0f64..1.0, 7),
        seed in proptest::collection::vec(-4.0f64..4.0, 7),
        offset in proptest::collection::vec(-0.3f64..0.3, 3),
    ) {
        let chain = open_arms_right();
        let q: Vec<f64> = q.iter().zip(chain.limits()).map(|(u, l)| l.lower + u * (l.upper - l.lower)).collect();
        let mut target = chain.fk(&q).unwrap();
        // Some targets are moved off the reachable set on purpose.
        target.translation.vector += Vector3::new(offset[0], offset[1], offset[2]);
        let solver = Solver::new(chain.clone(), SolverConfig { max_iterations: 2000, ..SolverConfig::default() }).unwrap();
        let mut out = vec![0.0; 7];
        let report = solver.solve(&target, &seed, &mut out, &NoClock).unwrap();
        check_claims(&chain, &target, &out, &report, 1e-5);
        prop_assert!(report.iterations <= 2000);
    }
}

#[test]
fn solves_are_deterministic() {
    let chain = open_arms_right();
    let solver = Solver::new(chain.clone(), SolverConfig::default()).unwrap();
    let mut rng = Rng::new(3);
    for _ in 0..20 {
        let target = chain.fk(&sample(&chain, &mut rng)).unwrap();
        let seed = sample(&chain, &mut rng);
        let mut first = vec![0.0; 7];
        let mut second = vec![0.0; 7];
        let report_first = solver.solve(&target, &seed, &mut first, &NoClock).unwrap();
        let report_second = solver.solve(&target, &seed, &mut second, &NoClock).unwrap();
        assert_eq!(first, second);
        assert_eq!(report_first, report_second);
    }
}

#[test]
fn unreachable_target_returns_best_effort_within_limits() {
    let chain = open_arms_right();
    let solver = Solver::new(
        chain.clone(),
        SolverConfig {
            max_iterations: 3000,
            ..SolverConfig::default()
        },
    )
    .unwrap();
    let target = Isometry3::translation(2.0, 0.0, 0.0);
    let mut out = vec![0.0; 7];
    let report = solver
        .solve(&target, &mid(&chain), &mut out, &NoClock)
        .unwrap();
    assert_eq!(report.stage, Stage::None);
    assert!(report.position_error_m > 1.0);
    assert_eq!(report.iterations, 3000);
    check_claims(&chain, &target, &out, &report, 1e-5);
}

#[test]
fn loose_stage_is_reported_when_tight_tolerance_is_out_of_reach() {
    // The zero pose has the elbow straight, on its limit: a target 2 mm further out along the
    // shoulder-to-palm line meets a 5 mm loose tolerance but never 1e-5.
    let chain = open_arms_right();
    let zero = [0.0; 7];
    let mut target = chain.fk(&zero).unwrap();
    let shoulder = Vector3::new(0.0, -0.1428, 0.0);
    let outward = (target.translation.vector - shoulder).normalize();
    target.translation.vector += outward * 0.002;
    let config = SolverConfig {
        loose: Tolerance::new(5e-3, 1e-2),
        max_iterations: 3000,
        ..SolverConfig::default()
    };
    let solver = Solver::new(chain, config).unwrap();
    let mut out = vec![0.0; 7];
    let report = solver.solve(&target, &zero, &mut out, &NoClock).unwrap();
    assert_eq!(report.stage, Stage::Loose);
    assert!(report.position_error_m < 5e-3 * 3f64.sqrt());
}

/// A stopwatch that advances 10 ms at every reading.
struct FastClock(std::cell::Cell<f64>);

impl Stopwatch for FastClock {
    fn elapsed_us(&self) -> f64 {
        let now = self.0.get();
        self.0.set(now + 10_000.0);
        now
    }
}

#[test]
fn time_budget_stops_the_solve_after_the_minimum_iterations() {
    let chain = open_arms_right();
    let solver = Solver::new(chain.clone(), SolverConfig::default()).unwrap();
    let mut out = vec![0.0; 7];
    let clock = FastClock(std::cell::Cell::new(0.0));
    let report = solver
        .solve(
            &Isometry3::translation(2.0, 0.0, 0.0),
            &mid(&chain),
            &mut out,
            &clock,
        )
        .unwrap();
    assert!(report.timed_out);
    assert!(report.iterations <= SolverConfig::default().min_iterations + 4);
}

#[test]
fn seed_outside_limits_is_clamped_and_flagged() {
    let chain = open_arms_right();
    let solver = Solver::new(chain.clone(), SolverConfig::default()).unwrap();
    let target = chain.fk(&mid(&chain)).unwrap();
    let mut out = vec![0.0; 7];
    let report = solver
        .solve(
            &target,
            &[9.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
            &mut out,
            &NoClock,
        )
        .unwrap();
    assert!(report.seed_clamped);
    assert_eq!(report.stage, Stage::Tight);
}

fn check_solve_error(
    target: Isometry3<f64>,
    seed: &[f64],
    out_len: usize,
    expected: expect_test::Expect,
) {
    let solver = Solver::new(open_arms_right(), SolverConfig::default()).unwrap();
    let mut out = vec![0.0; out_len];
    let error = solver.solve(&target, seed, &mut out, &NoClock).unwrap_err();
    expected.assert_eq(&error.to_string());
}

#[test]
fn bad_inputs_give_clear_errors() {
    let seed = [0.0; 7];
    check_solve_error(
        Isometry3::translation(f64::NAN, 0.0, 0.0),
        &seed,
        7,
        expect!["target pose is not finite"],
    );
    let stretched = Isometry3::from_parts(
        nalgebra::Translation3::identity(),
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(2.0, 0.0, 0.0, 0.0)),
    );
    check_solve_error(
        stretched,
        &seed,
        7,
        expect!["target quaternion is not unit length (norm 2)"],
    );
    check_solve_error(
        Isometry3::identity(),
        &[0.0; 6],
        7,
        expect!["invalid seed: expected 7 joint values, got 6"],
    );
    check_solve_error(
        Isometry3::identity(),
        &seed,
        5,
        expect!["output has 5 values, the chain has 7 joints"],
    );
    let mut nan_seed = seed;
    nan_seed[2] = f64::NAN;
    check_solve_error(
        Isometry3::identity(),
        &nan_seed,
        7,
        expect!["invalid seed: joint value 2 is not finite"],
    );
    expect!["target quaternion is not unit length (norm 1.4142135623730951)"].assert_eq(
        &target_from_parts([0.0; 3], [1.0, 0.0, 0.0, 1.0])
            .unwrap_err()
            .to_string(),
    );
    let bad_config = SolverConfig {
        budget_us: -1.0,
        ..SolverConfig::default()
    };
    expect!["invalid solver configuration: budget_us must be finite and positive"].assert_eq(
        &Solver::new(open_arms_right(), bad_config)
            .unwrap_err()
            .to_string(),
    );
}

#[test]
fn limit_margin_is_one_mid_range_and_zero_on_a_limit() {
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let mid = chain.mid_limits();
    assert!((limit_margin(&chain, &mid) - 1.0).abs() < 1e-12);
    let mut on_limit = mid;
    on_limit[5] = chain.limits()[5].upper;
    assert!(limit_margin(&chain, &on_limit).abs() < 1e-12);
    let mut quarter = mid;
    quarter[6] = 0.5 * (mid[6] + chain.limits()[6].lower);
    assert!((limit_margin(&chain, &quarter) - 0.5).abs() < 1e-12);
}

#[test]
fn nearest_solution_prefers_nearby_solutions_to_global_ones() {
    let chain = Chain::from_urdf_str(OPEN_ARMS, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let mut rng = Rng::new(9);
    let tight = Tolerance::uniform(1e-5);
    let mut total = [0.0; 2];
    for _ in 0..20 {
        let truth = chain.joint_vector(&sample(&chain, &mut rng)).unwrap();
        let target = Target::new(&chain.fk_frame(&truth).to_isometry());
        // Start 0.2 rad away from a known solution.
        let mut start = truth;
        for joint_idx in 0..7 {
            let sign = if joint_idx % 2 == 0 { 1.0 } else { -1.0 };
            start[joint_idx] = chain.limits()[joint_idx].clamp(truth[joint_idx] + 0.2 * sign);
        }
        for (slot, local_radius) in [0.25, 0.0].into_iter().enumerate() {
            let mut budget = Budget {
                stopwatch: &NoClock,
                start_us: 0.0,
                budget_us: 1.0,
                iterations: 0,
                max_iterations: 100_000,
                min_iterations: 0,
                timed_out: false,
            };
            let search = NearestSearch {
                attempts: 8,
                local_radius,
                margin_weight: 0.0,
                warm: None,
            };
            let found = nearest_solution(
                &chain,
                &target,
                &start,
                &tight,
                &mut budget,
                &mut rng,
                &search,
            )
            .expect("a solution exists");
            assert!(
                target
                    .error(&chain.fk_frame(&found))
                    .within(&tight.as_vector())
            );
            assert!(limit_margin(&chain, &found) >= 0.0);
            let distance = (found - start).amax();
            if local_radius > 0.0 {
                assert!(distance <= 0.5, "local-first search went far: {distance}");
            }
            total[slot] += distance;
        }
    }
    assert!(
        total[0] < total[1],
        "local {} vs global {}",
        total[0],
        total[1]
    );
}
