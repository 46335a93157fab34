//! Which operator commands the control thread applies, and the outcome it answers.
//!
//! The transport has already checked who may send what (the pilot, or anyone for `e_stop`);
//! here the command meets the robot's state: while the e-stop is latched, motion commands
//! (`torque_on`, `set_mode`) are refused with `estop_latched`, a `release` is refused while an
//! e-stop is still requested, and commands this robot cannot carry out are `unsupported`.
//! Pure: it maps a command and the latch onto the law's [`Commands`] and an outcome.

#[cfg(test)]
mod tests;

use asha_protocol::operator_to_robot::{Command, RequestedMode};
use asha_protocol::robot_to_operator::CommandOutcome;

use super::law::{Commands, TorqueRequest};

/// Why the control thread refuses a command.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CommandRefusal {
    /// The e-stop is latched (or requested in the same step).
    #[error("the e-stop is latched: send release first")]
    EStopLatched,
    /// The release cannot take effect: an e-stop is requested or asserted in this step.
    #[error("an e-stop is still requested or asserted")]
    EStopAsserted,
    /// This robot does not know or carry out the command.
    #[error("{0} is not supported by this robot")]
    Unsupported(&'static str),
}

impl CommandRefusal {
    /// The reply's `code`.
    pub fn code(&self) -> &'static str {
        match self {
            CommandRefusal::EStopLatched | CommandRefusal::EStopAsserted => "estop_latched",
            CommandRefusal::Unsupported(_) => "unsupported",
        }
    }

    /// The reply for this refusal.
    pub fn outcome(&self) -> CommandOutcome {
        CommandOutcome::Rejected {
            code: self.code().to_owned(),
            reason: self.to_string(),
        }
    }
}

/// The e-stop as the control thread sees it before this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EStopState {
    /// The law's latch is set.
    pub latched: bool,
    /// A level-triggered e-stop input (hardware button) is asserted.
    pub asserted: bool,
}

/// Adds `command` to this step's `commands` if the robot can apply it now.
/// Commands are admitted in arrival order, so an `e_stop` or `release` earlier in the same step
/// counts. `calibrate` is the control thread's own business and is not handled here.
pub fn admit(
    command: &Command,
    estop: EStopState,
    commands: &mut Commands,
) -> Result<(), CommandRefusal> {
    let estop_requested = estop.asserted || commands.estop;
    let latched_after_release = estop_requested || (estop.latched && !commands.release);
    match command {
        Command::EStop => commands.estop = true,
        Command::Release if estop_requested => return Err(CommandRefusal::EStopAsserted),
        Command::Release => commands.release = true,
        Command::TorqueOff => commands.torque = Some(TorqueRequest::Off),
        Command::TorqueOn | Command::SetMode { .. } if latched_after_release => {
            return Err(CommandRefusal::EStopLatched);
        }
        Command::TorqueOn => commands.torque = Some(TorqueRequest::On),
        Command::SetMode { mode } => match mode {
            RequestedMode::Teleop => commands.resume = true,
            RequestedMode::Hold => commands.hold = true,
            RequestedMode::Park => commands.park = true,
            _ => return Err(CommandRefusal::Unsupported("this set_mode mode")),
        },
        _ => return Err(CommandRefusal::Unsupported("this command")),
    }
    Ok(())
}
