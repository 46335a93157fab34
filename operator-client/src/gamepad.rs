//! Joysticks and pedals through gilrs: Logitech G27-style pedals show up as joystick axes, mapped
//! to the protocol's three pedal axes by the `[gamepad]` config.
//!
//! The mapping from raw axis values (−1..=1) to pedal travel (0..=1) is pure ([`pedal_travel`],
//! [`AxisRef::parse`]); the gilrs polling runs on its own thread (gilrs is not `Send`) and only
//! exists with the `gamepad` feature, which on Linux links libudev.

use asha_protocol::Header;
use asha_protocol::operator_to_robot::PedalFrame;

use crate::config::PedalAxis;

/// Names of the standard gilrs axes accepted in the config.
pub const AXIS_NAMES: [&str; 8] = [
    "LeftStickX",
    "LeftStickY",
    "LeftZ",
    "RightStickX",
    "RightStickY",
    "RightZ",
    "DPadX",
    "DPadY",
];

/// Names of the standard gilrs buttons; bit `i` of [`PedalFrame::buttons`] is button `i`.
pub const BUTTON_NAMES: [&str; 17] = [
    "South",
    "East",
    "North",
    "West",
    "LeftTrigger",
    "LeftTrigger2",
    "RightTrigger",
    "RightTrigger2",
    "Select",
    "Start",
    "Mode",
    "LeftThumb",
    "RightThumb",
    "DPadUp",
    "DPadDown",
    "DPadLeft",
    "DPadRight",
];

/// An axis or button named in the config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisRef {
    /// Index into [`AXIS_NAMES`] or [`BUTTON_NAMES`].
    Named(usize),
    /// A raw platform code (`code:N`), for devices gilrs has no mapping for.
    Code(u32),
}

/// A name that is neither a known axis/button nor `code:N`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {name:?} (expected one of {expected} or code:N)")]
pub struct UnknownInput {
    /// `axis` or `button`.
    pub what: &'static str,
    /// The name given.
    pub name: String,
    /// The accepted names.
    pub expected: String,
}

impl AxisRef {
    /// Parses an axis (`buttons = false`) or button name.
    pub fn parse(name: &str, buttons: bool) -> Result<AxisRef, UnknownInput> {
        let names: &[&str] = if buttons { &BUTTON_NAMES } else { &AXIS_NAMES };
        if let Some(index) = names.iter().position(|candidate| *candidate == name) {
            return Ok(AxisRef::Named(index));
        }
        if let Some(code) = name
            .strip_prefix("code:")
            .and_then(|code| code.parse().ok())
        {
            return Ok(AxisRef::Code(code));
        }
        Err(UnknownInput {
            what: if buttons { "button" } else { "axis" },
            name: name.chars().take(40).collect(),
            expected: names.join(", "),
        })
    }
}

/// Pedal travel `0..=1` from a raw axis value, given the raw values at released and pressed.
pub fn pedal_travel(pedal: &PedalAxis, raw: f64) -> f64 {
    let span = pedal.pressed - pedal.released;
    if !raw.is_finite() || span.abs() < f64::EPSILON {
        return 0.0;
    }
    ((raw - pedal.released) / span).clamp(0.0, 1.0)
}

/// A pedal frame from raw axis values `[left, middle, right]`.
pub fn pedal_frame(
    pedals: &[PedalAxis; 3],
    raw: [f64; 3],
    deadman: bool,
    buttons: u32,
    header: Header,
) -> PedalFrame {
    PedalFrame {
        header,
        axes: [0, 1, 2].map(|index| pedal_travel(&pedals[index], raw[index])),
        deadman,
        buttons,
    }
}

#[cfg(feature = "gamepad")]
mod device {
    //! The gilrs polling thread.

    use std::time::Duration;

    use gilrs::{Axis, Button, Gilrs};
    use tokio::sync::mpsc;

    use super::{AxisRef, pedal_frame};
    use crate::bridge::schema::OperatorSample;
    use crate::config::GamepadSettings;
    use crate::link::now_us;

    const AXES: [Axis; 8] = [
        Axis::LeftStickX,
        Axis::LeftStickY,
        Axis::LeftZ,
        Axis::RightStickX,
        Axis::RightStickY,
        Axis::RightZ,
        Axis::DPadX,
        Axis::DPadY,
    ];

    const BUTTONS: [Button; 17] = [
        Button::South,
        Button::East,
        Button::North,
        Button::West,
        Button::LeftTrigger,
        Button::LeftTrigger2,
        Button::RightTrigger,
        Button::RightTrigger2,
        Button::Select,
        Button::Start,
        Button::Mode,
        Button::LeftThumb,
        Button::RightThumb,
        Button::DPadUp,
        Button::DPadDown,
        Button::DPadLeft,
        Button::DPadRight,
    ];

    /// Starts the polling thread; it sends pedal frames at the configured rate while a device is
    /// connected and stops when `tx` closes.
    pub fn spawn(
        settings: GamepadSettings,
        tx: mpsc::Sender<OperatorSample>,
    ) -> Option<std::thread::JoinHandle<()>> {
        let axes: Vec<AxisRef> = settings
            .pedals
            .iter()
            .filter_map(|pedal| match AxisRef::parse(&pedal.axis, false) {
                Ok(axis) => Some(axis),
                Err(error) => {
                    tracing::error!(%error, "gamepad pedal axis");
                    None
                }
            })
            .collect();
        let deadman = match settings.deadman.as_str() {
            "always" => None,
            name => match AxisRef::parse(name, true) {
                Ok(button) => Some(button),
                Err(error) => {
                    tracing::error!(%error, "gamepad deadman");
                    return None;
                }
            },
        };
        if axes.len() != 3 {
            return None;
        }
        let period = Duration::from_secs_f64(1.0 / settings.rate_hz);
        std::thread::Builder::new()
            .name("asha-gamepad".into())
            .spawn(move || {
                let mut gilrs = match Gilrs::new() {
                    Ok(gilrs) => gilrs,
                    Err(error) => {
                        tracing::error!(%error, "cannot open joysticks");
                        return;
                    }
                };
                let mut warned = false;
                let mut seq = 0;
                loop {
                    while gilrs.next_event().is_some() {}
                    let gamepad = gilrs
                        .gamepads()
                        .find(|(_, gamepad)| gamepad.name().contains(settings.device.as_str()))
                        .map(|(_, gamepad)| gamepad);
                    match gamepad {
                        None if !warned => {
                            tracing::warn!(
                                device = settings.device,
                                "no joystick found; pedals not sent"
                            );
                            warned = true;
                        }
                        None => {}
                        Some(gamepad) => {
                            warned = false;
                            let value = |axis: AxisRef| -> f64 {
                                match axis {
                                    AxisRef::Named(index) => f64::from(gamepad.value(AXES[index])),
                                    AxisRef::Code(code) => gamepad
                                        .state()
                                        .axes()
                                        .find(|(candidate, _)| candidate.into_u32() == code)
                                        .map_or(0.0, |(_, data)| f64::from(data.value())),
                                }
                            };
                            let pressed = |button: AxisRef| match button {
                                AxisRef::Named(index) => gamepad.is_pressed(BUTTONS[index]),
                                AxisRef::Code(code) => {
                                    gamepad.state().buttons().any(|(candidate, data)| {
                                        candidate.into_u32() == code && data.is_pressed()
                                    })
                                }
                            };
                            let buttons = BUTTONS
                                .iter()
                                .enumerate()
                                .filter(|(_, button)| gamepad.is_pressed(**button))
                                .fold(0u32, |mask, (index, _)| mask | (1 << index));
                            let raw = [value(axes[0]), value(axes[1]), value(axes[2])];
                            let deadman = deadman.is_none_or(pressed);
                            let header = asha_protocol::Header::new(seq, now_us());
                            seq += 1;
                            let frame =
                                pedal_frame(&settings.pedals, raw, deadman, buttons, header);
                            if tx.blocking_send(OperatorSample::Pedals(frame)).is_err() {
                                return;
                            }
                        }
                    }
                    if tx.is_closed() {
                        return;
                    }
                    std::thread::sleep(period);
                }
            })
            .ok()
    }
}

#[cfg(feature = "gamepad")]
pub use device::spawn;

#[cfg(test)]
mod tests;
