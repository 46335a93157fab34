//! Audio on the station: the shared audio core (`asha_audio`: codec, jitter buffer, sources and
//! sinks, threads), re-exported, and [`station`], which ties it to the link.

pub use asha_audio::{codec, jitter, pipeline, source};
pub mod station;
