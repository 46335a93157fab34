//! Grasp detection from depth (the GGR-CNN of the `asha-grasp` crate) at the server's edge:
//! `args` (the `asha-server grasp …` command lines, always built so a binary without the `grasp`
//! feature can say so), `cli` (feature `grasp`: the commands themselves, file I/O and reports),
//! `settings` (`[grasp]` of robot.toml, always built so the config is checked in every build) and
//! `runtime` (feature `grasp`: live detection on the robot, published on `robot/grasp`).

pub mod args;
#[cfg(feature = "grasp")]
pub mod cli;
#[cfg(feature = "grasp")]
pub mod runtime;
pub mod settings;

/// Runs a `grasp` subcommand, writing its report to `out`.
pub fn run(command: &args::GraspCommand, out: &mut dyn std::io::Write) -> anyhow::Result<()> {
    #[cfg(feature = "grasp")]
    {
        cli::run(command, out)
    }
    #[cfg(not(feature = "grasp"))]
    {
        let _ = (command, out);
        anyhow::bail!(
            "this asha-server was built without the `grasp` feature (cargo build --features grasp)"
        )
    }
}
