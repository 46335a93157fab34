//! Every structured protocol message's decoder on the same input (so each execution exercises
//! all of them), plus the command-request peek. A message that decodes must re-encode (the
//! encoder refuses only what the decoder rejects, and unknown enumeration values) and decode
//! again to the same value.
#![no_main]

use asha_protocol::Message;
use asha_protocol::codec::peek_request;
use asha_protocol::operator_to_robot::{
    Calibration, CommandRequest, FaceFrame, GloveFrame, Heartbeat, HmdPose, OperatorHello,
    PedalFrame, TrackerFrame,
};
use asha_protocol::robot_to_operator::{
    BaseCommand, BaseState, CommandReply, Event, FingertipPressure, IkStatus, JointState, Status,
};
use asha_protocol::{EncodeError, decode, encode};
use libfuzzer_sys::fuzz_target;

fn check<M: Message + PartialEq + std::fmt::Debug>(data: &[u8]) {
    if let Ok(message) = decode::<M>(data) {
        match encode(&message) {
            Ok(bytes) => {
                let again = decode::<M>(&bytes).expect("a re-encoded message decodes");
                assert_eq!(message, again);
            }
            // By design (docs/protocol.md §12.1): an unknown enumeration value decodes to
            // `Unknown`, which the encoder refuses; and a message just under its size limit can
            // re-encode longer (`1e2` becomes `100.0`).
            Err(EncodeError::Serialize { .. } | EncodeError::Oversized { .. }) => {}
            Err(error) => panic!("a decoded message does not re-encode: {error}"),
        }
    }
}

fuzz_target!(|data: &[u8]| {
    check::<TrackerFrame>(data);
    check::<HmdPose>(data);
    check::<GloveFrame>(data);
    check::<PedalFrame>(data);
    check::<FaceFrame>(data);
    check::<OperatorHello>(data);
    check::<Heartbeat>(data);
    check::<Calibration>(data);
    check::<CommandRequest>(data);
    check::<JointState>(data);
    check::<FingertipPressure>(data);
    check::<IkStatus>(data);
    check::<BaseState>(data);
    check::<BaseCommand>(data);
    check::<Status>(data);
    check::<Event>(data);
    check::<CommandReply>(data);
    let _ = peek_request(data);
});
