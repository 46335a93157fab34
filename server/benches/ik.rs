//! IK benchmarks on the Open Arms right arm (`R_clavicle_link` → `R_hand_palm_link`):
//! FK, Jacobian, one-shot and tracking IK, and the `k` crate's Jacobian IK on the same targets
//! as a baseline.
//!
//! Run with `cargo bench -p asha-server --bench ik`. Besides criterion's timings it prints
//! (to stderr) solve rates and medians of both solvers on the same 1000 targets and their ratio.
//! The 10 000-target acceptance numbers come from `asha-server ik-bench` (see docs/ik.md).

use std::hint::black_box;
use std::time::Instant;

use asha_server::ik::{
    Chain, Lookahead, LookaheadConfig, Solver, SolverConfig, Stage, TrackingConfig, TrackingSolver,
};
use asha_server::tools::ik_bench::{InstantStopwatch, generate_samples, generate_trajectory};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Isometry3;

const URDF_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/open_arms.urdf");
const N_TARGETS: usize = 1000;
const BUDGET_US: f64 = 5000.0;

fn chain() -> Chain {
    let urdf = std::fs::read_to_string(URDF_PATH).expect("config/open_arms.urdf is readable");
    Chain::from_urdf_str(&urdf, "R_clavicle_link", "R_hand_palm_link").expect("right arm chain")
}

/// The `k` crate's serial chain for the same joints, with its Jacobian IK in a restart loop
/// until success or the same 5 ms budget (uniform restarts, as TRAC-IK's KDL-RR does).
struct KBaseline {
    arm: k::SerialChain<f64>,
    solver: k::JacobianIkSolver<f64>,
    limits: Vec<(f64, f64)>,
}

impl KBaseline {
    fn new(chain: &Chain) -> KBaseline {
        let robot = k::Chain::<f64>::from_urdf_file(URDF_PATH).expect("k parses the urdf");
        let end = robot
            .find_link("R_hand_palm_link")
            .expect("palm link")
            .clone();
        let root = robot
            .find("R_shoulder_pitch_joint")
            .expect("shoulder pitch")
            .clone();
        let arm = k::SerialChain::new_unchecked(k::Chain::from_end_to_root(&end, &root));
        let limits = chain
            .limits()
            .iter()
            .map(|limits| (limits.lower, limits.upper))
            .collect();
        KBaseline {
            arm,
            solver: k::JacobianIkSolver::new(1e-5, 1e-5, 0.5, 100),
            limits,
        }
    }

    fn fk(&self, q: &[f64]) -> Isometry3<f64> {
        self.arm.set_joint_positions_clamped(q);
        let pose = self.arm.end_transform();
        Isometry3::from_parts(
            nalgebra::Translation3::new(pose.translation.x, pose.translation.y, pose.translation.z),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                pose.rotation.w,
                pose.rotation.i,
                pose.rotation.j,
                pose.rotation.k,
            )),
        )
    }

    fn solve(&self, target: &Isometry3<f64>, seed: &[f64], rng: &mut fastrand::Rng) -> bool {
        let target = k::Isometry3::from_parts(
            k::Translation3::new(
                target.translation.x,
                target.translation.y,
                target.translation.z,
            ),
            k::UnitQuaternion::from_quaternion(k::nalgebra::Quaternion::new(
                target.rotation.w,
                target.rotation.i,
                target.rotation.j,
                target.rotation.k,
            )),
        );
        let start = Instant::now();
        self.arm.set_joint_positions_clamped(seed);
        loop {
            if k::InverseKinematicsSolver::solve(&self.solver, &self.arm, &target).is_ok() {
                return true;
            }
            if start.elapsed().as_secs_f64() * 1e6 >= BUDGET_US {
                return false;
            }
            let restart: Vec<f64> = self
                .limits
                .iter()
                .map(|(lower, upper)| lower + (upper - lower) * rng.f64())
                .collect();
            self.arm.set_joint_positions_clamped(&restart);
        }
    }
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// One timed pass of both solvers over the same targets, printed as a baseline ratio.
fn report_baseline(chain: &Chain, samples: &[(Vec<f64>, Vec<f64>)], baseline: &KBaseline) {
    let solver = Solver::new(chain.clone(), SolverConfig::default()).expect("solver");
    let mut out = vec![0.0; chain.dof()];
    let mut ours = Vec::new();
    let mut ours_solved = 0;
    let mut theirs = Vec::new();
    let mut theirs_solved = 0;
    let mut rng = fastrand::Rng::with_seed(0x9e37_79b9_7f4a_7c15);
    for (q, seed) in samples {
        let target = chain.fk(q).expect("fk");
        let stopwatch = InstantStopwatch::start();
        let report = solver
            .solve(&target, seed, &mut out, &stopwatch)
            .expect("solve");
        ours.push(asha_server::ik::Stopwatch::elapsed_us(&stopwatch));
        ours_solved += usize::from(report.stage == Stage::Tight);
        let k_target = baseline.fk(q);
        let start = Instant::now();
        theirs_solved += usize::from(baseline.solve(&k_target, seed, &mut rng));
        theirs.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let (ours_median, theirs_median) = (median(ours), median(theirs));
    eprintln!(
        "baseline on {} targets: asha {:.2}% solved, median {:.1} us; k {:.2}% solved, median {:.1} us; k/asha median ratio {:.1}",
        samples.len(),
        100.0 * ours_solved as f64 / samples.len() as f64,
        ours_median,
        100.0 * theirs_solved as f64 / samples.len() as f64,
        theirs_median,
        theirs_median / ours_median
    );
}

fn benches(c: &mut Criterion) {
    let chain = chain();
    let samples = generate_samples(&chain, N_TARGETS, 42, false);
    let targets: Vec<Isometry3<f64>> = samples
        .iter()
        .map(|(q, _)| chain.fk(q).expect("fk"))
        .collect();
    let baseline = KBaseline::new(&chain);
    let k_targets: Vec<Isometry3<f64>> = samples.iter().map(|(q, _)| baseline.fk(q)).collect();
    report_baseline(&chain, &samples, &baseline);

    let q = samples[0].0.clone();
    c.bench_function("fk", |b| b.iter(|| chain.fk(black_box(&q))));
    let mut jacobian = asha_server::ik::Jacobian::zeros();
    c.bench_function("jacobian", |b| {
        b.iter(|| chain.fk_with_jacobian(black_box(&q), &mut jacobian))
    });

    let solver = Solver::new(chain.clone(), SolverConfig::default()).expect("solver");
    let mut out = vec![0.0; chain.dof()];
    let mut index = 0;
    c.bench_function("ik_oneshot", |b| {
        b.iter(|| {
            index = (index + 1) % N_TARGETS;
            let stopwatch = InstantStopwatch::start();
            solver.solve(&targets[index], &samples[index].1, &mut out, &stopwatch)
        })
    });

    let path = generate_trajectory(&chain, N_TARGETS, 42);
    let path_targets: Vec<Isometry3<f64>> =
        path.iter().map(|(q, _)| chain.fk(q).expect("fk")).collect();
    let mut tracker =
        TrackingSolver::new(chain.clone(), TrackingConfig::default()).expect("tracker");
    let mut current = path[0].0.clone();
    let mut step = 0;
    c.bench_function("ik_tracking_step", |b| {
        b.iter(|| {
            step += 1;
            if step == N_TARGETS {
                step = 0;
                current.copy_from_slice(&path[0].0);
            }
            let stopwatch = InstantStopwatch::start();
            let report = tracker.solve(&path_targets[step], &current, &mut out, &stopwatch);
            current.copy_from_slice(&out);
            report
        })
    });

    // The same path through the look-ahead (the runtime's tracker): the time includes the
    // shadow runs every 5th step and the explorations.
    let mut lookahead = Lookahead::new(chain.dof(), LookaheadConfig::default()).expect("lookahead");
    current.copy_from_slice(&path[0].0);
    step = 0;
    c.bench_function("ik_tracking_step_lookahead", |b| {
        b.iter(|| {
            step += 1;
            if step == N_TARGETS {
                step = 0;
                current.copy_from_slice(&path[0].0);
                lookahead.reset();
            }
            let stopwatch = InstantStopwatch::start();
            let time_s = step as f64 * 0.01;
            let report = lookahead.track(
                &mut tracker,
                &path_targets[step],
                time_s,
                &current,
                &mut out,
                &stopwatch,
            );
            current.copy_from_slice(&out);
            report
        })
    });

    let mut k_index = 0;
    let mut rng = fastrand::Rng::with_seed(0x2545_f491_4f6c_dd1d);
    c.bench_function("k_jacobian_ik_oneshot", |b| {
        b.iter(|| {
            k_index = (k_index + 1) % N_TARGETS;
            baseline.solve(&k_targets[k_index], &samples[k_index].1, &mut rng)
        })
    });
}

criterion_group! {
    name = ik;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(ik);
