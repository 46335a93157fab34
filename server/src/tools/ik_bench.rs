//! `asha-server ik-bench`: benchmark the IK solvers on any serial-arm URDF, and generate target
//! files for it.
//!
//! This is the I/O edge of `ik`: it reads the URDF and the targets CSV, owns the real clock
//! (an [`Instant`]-based [`Stopwatch`]), writes the per-target results CSV and a JSON summary.
//!
//! Targets CSV (no header), one row per target: `x,y,z,qx,qy,qz,qw,s1..sn`, the tip pose in the
//! base frame (metres, unit quaternion) then n seed values (movable joints in chain order).
//! Results CSV (no header), one row per target: `ok,time_us,stage,q1..qn`, with ok = 1 when the
//! tight tolerance was met.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use nalgebra::{Isometry3, Vector3};

use crate::ik::{
    self, Chain, Lookahead, LookaheadConfig, Rng, SolveReport, Solver, SolverConfig, Stage,
    Stopwatch, Tolerance, TrackingConfig, TrackingSolver,
};

/// Solve mode of a benchmark run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Every row from its own seed, with the one-shot solver.
    Oneshot,
    /// Row 0 from its seed, then each row seeded with the previous solution (tracking solver).
    Tracking,
}

/// Flags of `asha-server ik-bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct IkBenchArgs {
    /// The robot URDF.
    #[arg(long)]
    pub urdf: PathBuf,
    /// Base link of the chain.
    #[arg(long)]
    pub base: String,
    /// Tip link of the chain.
    #[arg(long)]
    pub tip: String,
    /// Targets CSV to solve (not with --generate).
    #[arg(long, required_unless_present = "generate")]
    pub targets: Option<PathBuf>,
    /// Solve mode (not with --generate).
    #[arg(long, value_enum, required_unless_present = "generate")]
    pub mode: Option<Mode>,
    /// Time budget per solve in milliseconds.
    #[arg(long, default_value_t = 5.0)]
    pub timeout_ms: f64,
    /// Tight (stage-2) tolerance per axis, metres and radians.
    #[arg(long, default_value_t = 1e-5)]
    pub eps: f64,
    /// Cap on solver iterations per solve.
    #[arg(long, default_value_t = 20_000)]
    pub max_iterations: u32,
    /// Ignore the wall clock inside the solver (the iteration cap alone bounds a solve), for
    /// reproducible solve rates on a loaded machine; times are still measured.
    #[arg(long)]
    pub deterministic: bool,
    /// Tracking: largest change of any joint per step.
    #[arg(long, default_value_t = 0.1)]
    pub max_jump: f64,
    /// Tracking: global descents when a step cannot be met inside the jump box.
    #[arg(long, default_value_t = TrackingConfig::default().recovery_attempts)]
    pub recovery_attempts: u32,
    /// Tracking: weight of the limit margin when ranking recovery solutions.
    #[arg(long, default_value_t = TrackingConfig::default().recovery_margin_weight)]
    pub recovery_margin_weight: f64,
    /// Tracking: before each step, pass the row's seed values to
    /// `TrackingSolver::set_preferred_posture`, as the runtime does with a posture derived from
    /// the operator's measured arm. On `--trajectory` files the seed is the generating
    /// configuration, so this measures tracking with a perfect operator-posture hint (an upper
    /// bound, not the headline tracking number).
    #[arg(long)]
    pub posture_hint: bool,
    /// Tracking: before each step, set the point goal of the self-motion to the origin of joint
    /// `--elbow-joint` in the row's seed configuration, as the runtime does with the
    /// operator's elbow. On `--trajectory` files that is where the generating configuration's
    /// elbow is, so this measures tracking with a perfect elbow tracker.
    #[arg(long)]
    pub elbow_hint: bool,
    /// Tracking: add a slowly varying error to the `--elbow-hint` goal, as an estimated (not
    /// measured) operator elbow has: per axis, the sum of three sinusoids of random frequency
    /// (0.1–1 Hz) and phase, scaled to this RMS (metres); seeded by `--seed`.
    #[arg(long, default_value_t = 0.0, requires = "elbow_hint")]
    pub elbow_noise_m: f64,
    /// Tracking: the `--elbow-hint` goal lags the hand by this many rows (a late elbow
    /// tracker): it is the elbow of the seed configuration of the row that many rows earlier.
    #[arg(long, default_value_t = 0, requires = "elbow_hint")]
    pub elbow_lag_rows: usize,
    /// Tracking: chain index (from 0) of the elbow joint for `--elbow-hint`.
    #[arg(long, default_value_t = 3)]
    pub elbow_joint: usize,
    /// Tracking: weight of the pull towards the preferred posture, the same for every joint
    /// (default: the solver's default).
    #[arg(long)]
    pub posture_weight: Option<f64>,
    /// Tracking: samples the look-ahead simulates ahead along the extrapolated target path
    /// (0 = off: the plain tracking solver).
    #[arg(long, default_value_t = LookaheadConfig::default().horizon_steps)]
    pub lookahead: usize,
    /// Tracking: the look-ahead simulates ahead every this many rows.
    #[arg(long, default_value_t = LookaheadConfig::default().check_every)]
    pub lookahead_every: u32,
    /// Tracking: candidate points (0.1 rad apart) the look-ahead walks along the self-motion in
    /// each direction.
    #[arg(long, default_value_t = LookaheadConfig::default().arc_candidates)]
    pub lookahead_candidates: usize,
    /// Tracking: let the look-ahead see the next `--lookahead` rows of the file instead of
    /// extrapolating (a known path: replay or a planned trajectory, not live teleoperation).
    #[arg(long)]
    pub preview: bool,
    /// Tracking: sample rate of the rows (Hz), for the look-ahead's extrapolation.
    #[arg(long, default_value_t = 100.0)]
    pub rate_hz: f64,
    /// Write a targets file of N samples instead of solving.
    #[arg(long, conflicts_with_all = ["targets", "mode"])]
    pub generate: Option<usize>,
    /// Seed of the generator.
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// Generate a smooth 100 Hz trajectory (q = mid + 0.4·range·sin(2πft + φ)) instead of
    /// independent samples; every row's seed is the true configuration.
    #[arg(long, requires = "generate")]
    pub trajectory: bool,
    /// Generate independent random seeds instead of the middle of the limits.
    #[arg(long, requires = "generate")]
    pub random_seeds: bool,
    /// Generate human-like 100 Hz motion instead: minimum-jerk reaches between random
    /// reachable postures (hand chord peak speed 0.4–1.0 m/s, joints at most 2 rad/s), pauses of
    /// 0.2–1.5 s, and slow wrist turns (only the wrist joints, at most 1 rad/s); every row's
    /// seed is the true configuration.
    #[arg(long, requires = "generate", conflicts_with = "trajectory")]
    pub human: bool,
    /// Tracking with self-collision avoidance: the collision config file (for example
    /// `config/open_arms_collision.toml`). The other arm (the chain with `R_`/`L_` swapped, if
    /// the URDF has it) stands in its zero posture.
    #[arg(long)]
    pub collision: Option<PathBuf>,
    /// The collision model's root link (the body frame).
    #[arg(long, default_value = "torso_link")]
    pub collision_root: String,
    /// Output CSV (results, or the generated targets).
    #[arg(long)]
    pub out: PathBuf,
}

/// Wall-clock stopwatch for the solvers.
#[derive(Debug, Clone, Copy)]
pub struct InstantStopwatch(Instant);

impl InstantStopwatch {
    /// Starts now.
    pub fn start() -> InstantStopwatch {
        InstantStopwatch(Instant::now())
    }
}

impl Stopwatch for InstantStopwatch {
    fn elapsed_us(&self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e6
    }
}

fn solver_clock(stopwatch: &InstantStopwatch, deterministic: bool) -> &dyn Stopwatch {
    if deterministic {
        &ik::NoClock
    } else {
        stopwatch
    }
}

/// One parsed target row.
#[derive(Debug, Clone)]
pub struct TargetRow {
    /// Tip pose in the base frame.
    pub pose: Isometry3<f64>,
    /// Seed joint values.
    pub seed: Vec<f64>,
}

/// Runs the command; the JSON summary goes to `summary`.
pub fn run(args: &IkBenchArgs, summary: &mut dyn Write) -> anyhow::Result<()> {
    let urdf = std::fs::read_to_string(&args.urdf)
        .with_context(|| format!("cannot read {}", args.urdf.display()))?;
    let chain = Chain::from_urdf_str(&urdf, &args.base, &args.tip)
        .with_context(|| format!("cannot build chain {} -> {}", args.base, args.tip))?;
    if let Some(count) = args.generate {
        let rows = if args.human {
            generate_human(&chain, count, args.seed)
        } else if args.trajectory {
            generate_trajectory(&chain, count, args.seed)
        } else {
            generate_samples(&chain, count, args.seed, args.random_seeds)
        };
        write_targets(&chain, &args.out, &rows)?;
        let json = serde_json::json!({
            "generated": rows.len(),
            "dof": chain.dof(),
            "joints": chain.joint_names(),
            "trajectory": args.trajectory,
            "human": args.human,
            "out": args.out.display().to_string(),
        });
        writeln!(summary, "{json}")?;
        return Ok(());
    }
    let (Some(targets_path), Some(mode)) = (&args.targets, args.mode) else {
        bail!("--targets and --mode are required unless --generate is given");
    };
    if !(args.timeout_ms.is_finite() && args.timeout_ms > 0.0) {
        bail!("--timeout-ms must be a positive number");
    }
    if !(args.eps.is_finite() && args.eps > 0.0) {
        bail!("--eps must be a positive number");
    }
    let text = std::fs::read_to_string(targets_path)
        .with_context(|| format!("cannot read {}", targets_path.display()))?;
    let rows = parse_targets(&text, chain.dof())
        .with_context(|| format!("in {}", targets_path.display()))?;
    let solver_config = SolverConfig {
        tight: Tolerance::uniform(args.eps),
        budget_us: args.timeout_ms * 1000.0,
        max_iterations: args.max_iterations,
        ..SolverConfig::default()
    };
    let mut lookahead_json = serde_json::Value::Null;
    let results = match mode {
        Mode::Oneshot => run_oneshot(
            Solver::new(chain.clone(), solver_config)?,
            &rows,
            args.deterministic,
        )?,
        Mode::Tracking => {
            let config = TrackingConfig {
                solver: solver_config,
                max_jump: args.max_jump,
                recovery_attempts: args.recovery_attempts,
                recovery_margin_weight: args.recovery_margin_weight,
                posture_weights: args.posture_weight.map(|weight| vec![weight; chain.dof()]),
                ..TrackingConfig::default()
            };
            let lookahead = LookaheadConfig {
                horizon_steps: args.lookahead,
                check_every: args.lookahead_every,
                arc_candidates: args.lookahead_candidates,
                ..LookaheadConfig::default()
            };
            let mut lookahead = Lookahead::new(chain.dof(), lookahead)?;
            let mut solver = TrackingSolver::new(chain.clone(), config)?;
            if let Some(path) = &args.collision {
                solver.set_collision(Some(collision_view(&urdf, path, args)?));
            }
            let results = run_tracking(solver, &mut lookahead, &rows, args)?;
            let stats = lookahead.stats();
            lookahead_json = serde_json::json!({
                "horizon_steps": args.lookahead,
                "known_future": args.preview,
                "checks": stats.checks,
                "explorations": stats.explorations,
                "detours": stats.detours,
            });
            results
        }
    };
    write_results(&args.out, &results)?;
    let mut json = summarize(&chain, &rows, &results, mode, args.eps, args.max_jump);
    if !lookahead_json.is_null() {
        json["lookahead"] = lookahead_json;
    }
    if args.collision.is_some() {
        let limited = results
            .iter()
            .filter(|result| result.report.collision_limited)
            .count();
        let closest = results
            .iter()
            .filter_map(|result| result.report.closest.map(|pair| pair.distance_m))
            .fold(f64::INFINITY, f64::min);
        json["collision"] = serde_json::json!({
            "collision_limited": limited,
            "rows_within_activation": results.iter().filter(|result| result.report.closest.is_some()).count(),
            "min_closest_m": if closest.is_finite() { serde_json::json!(closest) } else { serde_json::Value::Null },
        });
    }
    writeln!(summary, "{json}")?;
    Ok(())
}

/// The bench arm's collision view: the model of `--collision` with this arm and, when the URDF
/// has it, the mirrored arm (`R_` and `L_` swapped) in its zero posture.
fn collision_view(urdf: &str, path: &Path, args: &IkBenchArgs) -> anyhow::Result<ik::ArmCollision> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let config = crate::config::collision::parse(path, &text)?;
    let swap = |name: &str| {
        if let Some(rest) = name.strip_prefix("R_") {
            format!("L_{rest}")
        } else if let Some(rest) = name.strip_prefix("L_") {
            format!("R_{rest}")
        } else {
            name.to_owned()
        }
    };
    let (other_base, other_tip) = (swap(&args.base), swap(&args.tip));
    let other = (other_base != args.base)
        .then(|| Chain::from_urdf_str(urdf, &other_base, &other_tip).ok())
        .flatten();
    let mut arms = vec![(args.base.as_str(), args.tip.as_str())];
    if other.is_some() {
        arms.push((other_base.as_str(), other_tip.as_str()));
    }
    let model = ik::CollisionModel::new(urdf, &args.collision_root, &arms, config)?;
    let mut view = model
        .arm(0)
        .context("collision model without the bench arm")?;
    if let (Some(other_chain), Some(other_view)) = (other, model.arm(1)) {
        let mut shapes =
            vec![ik::Capsule::sphere(Default::default(), 0.0); other_view.shape_count()];
        other_view.posed_in_root(&other_chain, &vec![0.0; other_chain.dof()], &mut shapes);
        view.set_other_arms(&shapes);
    }
    Ok(view)
}

/// One solve's outcome in a benchmark.
#[derive(Debug, Clone)]
pub struct BenchResult {
    /// Solver report.
    pub report: SolveReport,
    /// Wall time of the call in microseconds.
    pub time_us: f64,
    /// Joint values returned.
    pub q: Vec<f64>,
}

fn run_oneshot(
    solver: Solver,
    rows: &[TargetRow],
    deterministic: bool,
) -> anyhow::Result<Vec<BenchResult>> {
    let mut out = vec![0.0; solver.chain().dof()];
    let mut results = Vec::with_capacity(rows.len());
    for (row_idx, row) in rows.iter().enumerate() {
        let stopwatch = InstantStopwatch::start();
        let report = solver
            .solve(
                &row.pose,
                &row.seed,
                &mut out,
                solver_clock(&stopwatch, deterministic),
            )
            .with_context(|| format!("row {}", row_idx + 1))?;
        let time_us = stopwatch.elapsed_us();
        results.push(BenchResult {
            report,
            time_us,
            q: out.clone(),
        });
    }
    Ok(results)
}

fn run_tracking(
    mut solver: TrackingSolver,
    lookahead: &mut Lookahead,
    rows: &[TargetRow],
    args: &IkBenchArgs,
) -> anyhow::Result<Vec<BenchResult>> {
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0) {
        bail!("--rate-hz must be positive");
    }
    let mut out = vec![0.0; solver.chain().dof()];
    let mut results: Vec<BenchResult> = Vec::with_capacity(rows.len());
    let mut preview: Vec<Isometry3<f64>> = Vec::with_capacity(args.lookahead);
    if !(args.elbow_noise_m.is_finite() && args.elbow_noise_m >= 0.0) {
        bail!("--elbow-noise-m must be a non-negative length");
    }
    let elbow_noise = ElbowNoise::new(args.seed, args.elbow_noise_m);
    for (row_idx, row) in rows.iter().enumerate() {
        let seed = match results.last() {
            Some(previous) => previous.q.clone(),
            None => row.seed.clone(),
        };
        if args.elbow_hint {
            let lagged = &rows[row_idx.saturating_sub(args.elbow_lag_rows)].seed;
            let point = solver
                .chain()
                .joint_point(lagged, args.elbow_joint)
                .with_context(|| format!("row {}", row_idx + 1))?;
            solver.set_point_goal(Some(ik::PointGoal {
                joint: args.elbow_joint,
                point: point + elbow_noise.at(row_idx as f64 / args.rate_hz),
            }))?;
        }
        if args.posture_hint {
            solver
                .set_preferred_posture(&row.seed)
                .with_context(|| format!("row {}", row_idx + 1))?;
        }
        if args.preview {
            let end = (row_idx + 1 + args.lookahead).min(rows.len());
            preview.clear();
            preview.extend(rows[row_idx + 1..end].iter().map(|later| later.pose));
        }
        let time_s = row_idx as f64 / args.rate_hz;
        let stopwatch = InstantStopwatch::start();
        let clock = solver_clock(&stopwatch, args.deterministic);
        let report = if args.lookahead > 0 && args.preview {
            lookahead.track_with_preview(
                &mut solver,
                &row.pose,
                time_s,
                &preview,
                &seed,
                &mut out,
                clock,
            )
        } else if args.lookahead > 0 {
            lookahead.track(&mut solver, &row.pose, time_s, &seed, &mut out, clock)
        } else {
            solver.solve(&row.pose, &seed, &mut out, clock)
        }
        .with_context(|| format!("row {}", row_idx + 1))?;
        let time_us = stopwatch.elapsed_us();
        results.push(BenchResult {
            report,
            time_us,
            q: out.clone(),
        });
    }
    Ok(results)
}

/// The slowly varying error `--elbow-noise-m` adds to the elbow goal.
struct ElbowNoise {
    /// Per axis, three (frequency Hz, phase rad) pairs.
    terms: [[(f64, f64); 3]; 3],
    scale: f64,
}

impl ElbowNoise {
    fn new(seed: u64, rms_m: f64) -> ElbowNoise {
        let mut rng = Rng::new(seed ^ 0x0065_6c62_6f77);
        let mut terms = [[(0.0, 0.0); 3]; 3];
        for axis in terms.iter_mut() {
            for term in axis.iter_mut() {
                *term = (
                    rng.uniform(0.1, 1.0),
                    rng.uniform(0.0, std::f64::consts::TAU),
                );
            }
        }
        // The sum of three unit sinusoids has an RMS of √(3/2).
        ElbowNoise {
            terms,
            scale: rms_m / 1.5_f64.sqrt(),
        }
    }

    /// The error at `time_s` (metres, per axis).
    fn at(&self, time_s: f64) -> Vector3<f64> {
        Vector3::from_fn(|axis, _| {
            self.terms[axis]
                .iter()
                .map(|(frequency, phase)| {
                    (std::f64::consts::TAU * frequency * time_s + phase).sin()
                })
                .sum::<f64>()
                * self.scale
        })
    }
}

/// Parses a targets CSV for a chain of `dof` joints.
pub fn parse_targets(text: &str, dof: usize) -> anyhow::Result<Vec<TargetRow>> {
    let mut rows = Vec::new();
    for (line_idx, line) in text.lines().enumerate() {
        let line_no = line_idx + 1;
        if line.trim().is_empty() {
            continue;
        }
        let values: Vec<f64> = line
            .split(',')
            .enumerate()
            .map(|(column, field)| {
                field.trim().parse::<f64>().with_context(|| {
                    format!(
                        "line {line_no}, column {}: `{}` is not a number",
                        column + 1,
                        field.trim()
                    )
                })
            })
            .collect::<anyhow::Result<_>>()?;
        if values.len() != 7 + dof {
            bail!(
                "line {line_no}: expected {} values (x,y,z,qx,qy,qz,qw and {dof} seed values), got {}",
                7 + dof,
                values.len()
            );
        }
        let pose = ik::target_from_parts(
            [values[0], values[1], values[2]],
            [values[3], values[4], values[5], values[6]],
        )
        .with_context(|| format!("line {line_no}"))?;
        let seed = values[7..].to_vec();
        if let Some(index) = seed.iter().position(|value| !value.is_finite()) {
            bail!("line {line_no}: seed value {} is not finite", index + 1);
        }
        rows.push(TargetRow { pose, seed });
    }
    if rows.is_empty() {
        bail!("no target rows");
    }
    Ok(rows)
}

fn sample_configuration(chain: &Chain, rng: &mut Rng) -> Vec<f64> {
    chain
        .limits()
        .iter()
        .map(|limits| {
            let (lower, upper) = limits.sampling_range();
            rng.uniform(lower, upper)
        })
        .collect()
}

/// `count` targets from uniform random configurations within the limits; seeds at mid-limits,
/// or independent uniform samples.
pub fn generate_samples(
    chain: &Chain,
    count: usize,
    seed: u64,
    random_seeds: bool,
) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = Rng::new(seed);
    let mid: Vec<f64> = chain.mid_limits().as_slice()[..chain.dof()].to_vec();
    (0..count)
        .map(|_| {
            let q = sample_configuration(chain, &mut rng);
            let seed_q = if random_seeds {
                sample_configuration(chain, &mut rng)
            } else {
                mid.clone()
            };
            (q, seed_q)
        })
        .collect()
}

/// A smooth 100 Hz trajectory of `count` steps: `q_j(t) = mid_j + 0.4·range_j·sin(2π f_j t + φ_j)`
/// with `f_j ~ U[0.05, 0.25] Hz` and `φ_j ~ U[0, 2π)`. The seed of each row is its true value.
pub fn generate_trajectory(chain: &Chain, count: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = Rng::new(seed);
    let waves: Vec<(f64, f64, f64, f64)> = chain
        .limits()
        .iter()
        .map(|limits| {
            let (lower, upper) = limits.sampling_range();
            let frequency = rng.uniform(0.05, 0.25);
            let phase = rng.uniform(0.0, std::f64::consts::TAU);
            (0.5 * (lower + upper), upper - lower, frequency, phase)
        })
        .collect();
    (0..count)
        .map(|step| {
            let t = step as f64 * 0.01;
            let q: Vec<f64> = waves
                .iter()
                .map(|(mid, range, frequency, phase)| {
                    mid + 0.4 * range * (std::f64::consts::TAU * frequency * t + phase).sin()
                })
                .collect();
            (q.clone(), q)
        })
        .collect()
}

/// Human-like motion at 100 Hz, `count` rows: minimum-jerk reaches between random postures
/// (within the middle 80 % of every range, so every pose is reachable), timed so that the hand
/// would peak at 0.4–1.0 m/s on the straight line between the two poses (the joint-space path is
/// curved: up to about 1.3 m/s) and no joint exceeds 2 rad/s; pauses of 0.2–1.5 s between them; and
/// one segment in three a slow wrist turn (only the wrist joints, the last three, at most
/// 1 rad/s). Minimum jerk: `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, peak speed 1.875 × distance / duration.
/// The seed of each row is its true configuration.
pub fn generate_human(chain: &Chain, count: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    const DT: f64 = 0.01;
    let mut rng = Rng::new(seed);
    let dof = chain.dof();
    let posture = |rng: &mut Rng| -> Vec<f64> {
        chain
            .limits()
            .iter()
            .map(|limits| {
                let (lower, upper) = limits.sampling_range();
                let mid = 0.5 * (lower + upper);
                mid + 0.8 * (upper - lower) * (rng.uniform(0.0, 1.0) - 0.5)
            })
            .collect()
    };
    let hand = |q: &[f64]| chain.fk(q).map(|pose| pose.translation.vector).ok();
    let mut rows = Vec::with_capacity(count);
    let mut current = posture(&mut rng);
    while rows.len() < count {
        let wrist_turn = rng.uniform(0.0, 1.0) < 1.0 / 3.0 && dof >= 3;
        let next: Vec<f64> = if wrist_turn {
            let fresh = posture(&mut rng);
            current
                .iter()
                .zip(&fresh)
                .enumerate()
                .map(|(joint, (now, new))| if joint + 3 >= dof { *new } else { *now })
                .collect()
        } else {
            posture(&mut rng)
        };
        let joint_distance = current
            .iter()
            .zip(&next)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let (peak_joint_speed, hand_time) = if wrist_turn {
            (1.0, 0.0)
        } else {
            let hand_distance = match (hand(&current), hand(&next)) {
                (Some(a), Some(b)) => (a - b).norm(),
                _ => 0.0,
            };
            (2.0, 1.875 * hand_distance / rng.uniform(0.4, 1.0))
        };
        let duration = (1.875 * joint_distance / peak_joint_speed)
            .max(hand_time)
            .max(0.3);
        let steps = (duration / DT).ceil() as usize;
        for step in 1..=steps {
            let tau = step as f64 / steps as f64;
            let blend = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            let q: Vec<f64> = current
                .iter()
                .zip(&next)
                .map(|(a, b)| a + (b - a) * blend)
                .collect();
            rows.push((q.clone(), q));
        }
        let pause = (rng.uniform(0.2, 1.5) / DT) as usize;
        for _ in 0..pause {
            rows.push((next.clone(), next.clone()));
        }
        current = next;
    }
    rows.truncate(count);
    rows
}

fn write_targets(chain: &Chain, path: &Path, rows: &[(Vec<f64>, Vec<f64>)]) -> anyhow::Result<()> {
    let mut text = String::with_capacity(rows.len() * 300);
    for (q, seed) in rows {
        let pose = chain.fk(q)?;
        let position = pose.translation.vector;
        let quaternion = pose.rotation.as_ref().coords;
        text.push_str(&format!(
            "{},{},{},{},{},{},{}",
            position.x,
            position.y,
            position.z,
            quaternion.x,
            quaternion.y,
            quaternion.z,
            quaternion.w
        ));
        for value in seed {
            text.push_str(&format!(",{value}"));
        }
        text.push('\n');
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn write_results(path: &Path, results: &[BenchResult]) -> anyhow::Result<()> {
    let mut text = String::with_capacity(results.len() * 160);
    for result in results {
        let ok = u8::from(result.report.stage == Stage::Tight);
        text.push_str(&format!(
            "{ok},{:.3},{}",
            result.time_us,
            result.report.stage.as_u8()
        ));
        for value in &result.q {
            text.push_str(&format!(",{value}"));
        }
        text.push('\n');
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Independent check of a result: FK re-evaluated, every target-frame axis within `eps`
/// (plus 1e-12 for rounding), and every joint within its limits.
pub fn verify(chain: &Chain, target: &Isometry3<f64>, q: &[f64], eps: f64) -> bool {
    let Ok(pose) = chain.fk(q) else {
        return false;
    };
    let error = ik::pose_error_target_frame(target, &pose);
    let within_limits = q
        .iter()
        .zip(chain.limits())
        .all(|(value, limits)| limits.contains(*value));
    within_limits && error.iter().all(|component| component.abs() <= eps + 1e-12)
}

fn summarize(
    chain: &Chain,
    rows: &[TargetRow],
    results: &[BenchResult],
    mode: Mode,
    eps: f64,
    max_jump: f64,
) -> serde_json::Value {
    let count = results.len() as f64;
    let solved = results
        .iter()
        .filter(|result| result.report.stage == Stage::Tight)
        .count();
    let loose = results
        .iter()
        .filter(|result| result.report.stage == Stage::Loose)
        .count();
    let verified = results
        .iter()
        .zip(rows)
        .filter(|(result, row)| {
            result.report.stage == Stage::Tight && verify(chain, &row.pose, &result.q, eps)
        })
        .count();
    let mut times: Vec<f64> = results.iter().map(|result| result.time_us).collect();
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / count;
    // Per-step jump: against the previous output in tracking, against the row's seed in oneshot.
    let mut jumps: Vec<f64> = Vec::with_capacity(results.len());
    for (row_idx, result) in results.iter().enumerate() {
        let reference: &[f64] = match mode {
            Mode::Tracking if row_idx > 0 => &results[row_idx - 1].q,
            _ => &rows[row_idx].seed,
        };
        let jump = result
            .q
            .iter()
            .zip(reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        jumps.push(jump);
    }
    let over_limit = jumps
        .iter()
        .filter(|jump| **jump > max_jump + 1e-12)
        .count();
    let smooth = results
        .iter()
        .zip(&jumps)
        .filter(|(result, jump)| result.report.stage == Stage::Tight && **jump <= max_jump + 1e-12)
        .count();
    let restarts: u64 = results
        .iter()
        .map(|result| u64::from(result.report.restarts))
        .sum();
    let iterations: u64 = results
        .iter()
        .map(|result| u64::from(result.report.iterations))
        .sum();
    let mut sorted_jumps = jumps.clone();
    sorted_jumps.sort_by(f64::total_cmp);
    serde_json::json!({
        "mode": match mode { Mode::Oneshot => "oneshot", Mode::Tracking => "tracking" },
        "chain": { "base": chain.base(), "tip": chain.tip(), "dof": chain.dof() },
        "targets": results.len(),
        "eps": eps,
        "solve_rate": solved as f64 / count,
        "verified_rate": verified as f64 / count,
        "stage1_only": loose,
        "failed": results.len() - solved - loose,
        "time_us": {
            "mean": mean,
            "median": crate::telemetry::latency::percentile(&times, 0.5),
            "p99": crate::telemetry::latency::percentile(&times, 0.99),
            "max": times.last().copied().unwrap_or(f64::NAN),
        },
        "jump_rad": {
            "reference": match mode { Mode::Oneshot => "seed", Mode::Tracking => "previous output" },
            "median": crate::telemetry::latency::percentile(&sorted_jumps, 0.5),
            "p99": crate::telemetry::latency::percentile(&sorted_jumps, 0.99),
            "max": sorted_jumps.last().copied().unwrap_or(f64::NAN),
            "limit": max_jump,
            "over_limit": over_limit,
        },
        "smooth_rate": smooth as f64 / count,
        "mean_restarts": restarts as f64 / count,
        "mean_iterations": iterations as f64 / count,
    })
}

#[cfg(test)]
mod tests;
