//! asha-operator: the operator station's bridge to the robot.
//!
//! Pure cores: [`script`] (scripted motions), [`haptics`] (pressure to glove intensity),
//! [`calibration`] (body measurements), the bridge schema in [`bridge::schema`], [`clock`] (round trip
//! and clock offset), [`link::monitor`] (link state), [`rate`], [`replay`] parsing and the views of
//! [`tui`].
//! [`report`] formats logs and errors for both binaries.
//! I/O adapters: [`link`] (zenoh), [`media`] (video decoding, the VR hand-off, audio), [`bridge`] sockets, [`gamepad`] (gilrs) and [`station`] (the run
//! loop that ties them together).

pub mod bridge;
pub mod calibration;
pub mod clock;
pub mod config;
pub mod gamepad;
pub mod haptics;
pub mod link;
#[cfg(feature = "media")]
pub mod media;
pub mod rate;
pub mod replay;
pub mod report;
pub mod script;
pub mod station;
pub mod tui;
