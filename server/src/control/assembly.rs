//! The law's inputs assembled from the operator's latest samples and the measured joints (pure).
//!
//! The control thread reads the input hub's slots and the devices once per step and hands them
//! here; everything between "what arrived" and [`StepInputs`] is a plain function of values, so it
//! is tested without threads, devices or Zenoh.
//! Tracker samples are not here: they go through the per-arm IK, which keeps state
//! ([`super::arm`]).

use asha_protocol::operator_to_robot::{
    FaceChannel, FaceFrame, GloveFrame, HmdPose, PedalFrame, TrackerPose,
};

use super::arm::isometry;
use super::law::{GloveInput, JointFeedback, Side, StepInputs, Stream};
use crate::devices::robot::map::JointReading;
use crate::media::lips::LipFrame;

/// One received sample: the value and its receive time (µs, the step clock).
#[derive(Debug)]
pub struct Sample<'a, T> {
    /// The decoded, validated message.
    pub value: &'a T,
    /// When it arrived, monotonic µs.
    pub rx_us: u64,
}

impl<T> Clone for Sample<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Sample<'_, T> {}

/// The latest sample of every operator stream but the trackers, as read for one step.
#[derive(Debug, Clone, Copy, Default)]
pub struct OperatorSamples<'a> {
    /// Glove flex.
    pub gloves: Option<Sample<'a, GloveFrame>>,
    /// Headset pose.
    pub hmd: Option<Sample<'a, HmdPose>>,
    /// The chest tracker of the latest tracker frame (the head is relative to it).
    pub chest: Option<&'a TrackerPose>,
    /// Pedals.
    pub pedals: Option<Sample<'a, PedalFrame>>,
    /// Face weights.
    pub face: Option<Sample<'a, FaceFrame>>,
    /// Lip-sync weights from the pilot's speech.
    pub lips: Option<Sample<'a, LipFrame>>,
}

/// The face tracker wins over lip sync while its latest frame is at most this much older than
/// the latest lip frame, µs.
pub const FACE_TRACKER_WINS_US: u64 = 200_000;

/// Copies the measured joints into the law's feedback (same order, same length).
/// An open-loop actuator's "fault" is not a driver fault: it has no feedback to lose.
pub fn feedback_from_readings(readings: &[JointReading], feedback: &mut [JointFeedback]) {
    for (feedback, reading) in feedback.iter_mut().zip(readings) {
        *feedback = JointFeedback {
            position_rad: reading.position_rad,
            temperature_c: reading.temperature_c,
            load: reading.load,
            driver_fault: reading.fault && !reading.open_loop,
        };
    }
}

/// Fills the gloves, head, pedals and face of `inputs` from `samples`.
///
/// A stream without a usable sample gets no receive time (its watchdog ages); its last values
/// stay in `inputs`, as the law holds them. `face_map` maps face channels to the law's face
/// weight indices.
pub fn assemble_streams(
    samples: &OperatorSamples<'_>,
    face_map: &[(FaceChannel, usize)],
    inputs: &mut StepInputs,
) {
    inputs.sample_us[Stream::Gloves.index()] = None;
    if let Some(gloves) = samples.gloves {
        let mut any_valid = false;
        for (side, hand) in [
            (Side::Left, &gloves.value.left),
            (Side::Right, &gloves.value.right),
        ] {
            if hand.valid {
                any_valid = true;
                inputs.gloves[side.index()] = GloveInput { raw: hand.values() };
            }
        }
        if any_valid {
            inputs.sample_us[Stream::Gloves.index()] = Some(gloves.rx_us);
        }
    }
    inputs.sample_us[Stream::Hmd.index()] = None;
    if let (Some(hmd), Some(chest)) = (samples.hmd, samples.chest)
        && hmd.value.valid
        && chest.valid
    {
        let chest = isometry(chest.position, chest.orientation);
        let head = isometry(hmd.value.pose.position, hmd.value.pose.orientation);
        let relative = (chest.inverse() * head).rotation;
        let q = relative.quaternion();
        inputs.hmd.orientation_wxyz = [q.w, q.i, q.j, q.k];
        inputs.sample_us[Stream::Hmd.index()] = Some(hmd.rx_us);
    }
    inputs.sample_us[Stream::Pedals.index()] = None;
    if let Some(pedals) = samples.pedals {
        inputs.pedals.axes = pedals.value.axes;
        inputs.pedals.deadman = pedals.value.deadman;
        inputs.sample_us[Stream::Pedals.index()] = Some(pedals.rx_us);
    }
    assemble_face(samples.face, samples.lips, face_map, inputs);
}

/// The face weights: the tracker's frame, with lip sync on the jaw and lip channels the tracker
/// frame leaves out; once the tracker is stale (older than the lip frame by more than
/// [`FACE_TRACKER_WINS_US`]) or absent, lip sync drives the jaw and lips on its own, and its
/// receive time feeds the face watchdog (silence rests the lips; no lip frames, the face stream
/// ages like any other input).
fn assemble_face(
    face: Option<Sample<'_, FaceFrame>>,
    lips: Option<Sample<'_, LipFrame>>,
    face_map: &[(FaceChannel, usize)],
    inputs: &mut StepInputs,
) {
    inputs.sample_us[Stream::Face.index()] = None;
    let tracker_fresh = face.is_some_and(|face| {
        lips.is_none_or(|lips| face.rx_us.saturating_add(FACE_TRACKER_WINS_US) >= lips.rx_us)
    });
    let set = |channel: FaceChannel, weight: f64, inputs: &mut StepInputs| {
        for (mapped, weight_idx) in face_map {
            if *mapped == channel
                && let Some(slot) = inputs.face_weights.get_mut(*weight_idx)
            {
                *slot = weight;
            }
        }
    };
    if let Some(face) = face
        && tracker_fresh
    {
        for (channel, weight) in &face.value.weights {
            set(*channel, *weight, inputs);
        }
        inputs.sample_us[Stream::Face.index()] = Some(face.rx_us);
    }
    if let Some(lips) = lips {
        let mut used = false;
        for (channel, weight) in lips.value.weights() {
            let tracker_has =
                tracker_fresh && face.is_some_and(|face| face.value.weights.contains_key(&channel));
            if !tracker_has {
                set(channel, weight, inputs);
                used = true;
            }
        }
        if used && !tracker_fresh {
            inputs.sample_us[Stream::Face.index()] = Some(lips.rx_us);
        }
    }
}

#[cfg(test)]
mod tests;
