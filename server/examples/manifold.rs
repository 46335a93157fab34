//! Scratch: explore the self-motion manifold at one target row.
use asha_server::ik::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let row: usize = args[1].parse().unwrap();
    let urdf = std::fs::read_to_string("config/open_arms.urdf").unwrap();
    let chain = Chain::from_urdf_str(&urdf, "R_clavicle_link", "R_hand_palm_link").unwrap();
    let text = std::fs::read_to_string("/tmp/ikb/traj.csv").unwrap();
    let line = text.lines().nth(row).unwrap();
    let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
    let target = target_from_parts([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]]).unwrap();
    let mut sols: Vec<Vec<f64>> = Vec::new();
    let lim = chain.limits().to_vec();
    for k in 0..3000u64 {
        let solver = Solver::new(chain.clone(), SolverConfig { rng_seed: k, ..SolverConfig::default() }).unwrap();
        let mut seed = vec![0.0; 7];
        let mut s = k.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        for j in 0..7 { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); let u = (s >> 11) as f64 / (1u64 << 53) as f64; seed[j] = lim[j].lower + u * (lim[j].upper - lim[j].lower); }
        let mut out = vec![0.0; 7];
        let r = solver.solve(&target, &seed, &mut out, &NoClock).unwrap();
        if r.stage == Stage::Tight { sols.push(out.iter().zip(&lim).map(|(x, l)| (x - l.lower) / (l.upper - l.lower)).collect()); }
    }
    sols.sort_by(|a, b| a[2].partial_cmp(&b[2]).unwrap());
    let mut last = -1.0;
    for s in &sols { if s[2] - last > 0.01 { last = s[2]; println!("{}", s.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(" ")); } }
}
