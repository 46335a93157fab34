//! JSON Schemas of the structured messages, generated from the types (feature `schema`).
//!
//! The schemas are draft-07 with every subschema inlined (no `$ref`), the form the Foxglove app
//! reads; recordings store one per channel (schema encoding `jsonschema`).

use schemars::JsonSchema;
use schemars::generate::SchemaSettings;

use crate::key::Stream;
use crate::operator_to_robot::{
    Calibration, CommandRequest, FaceFrame, GloveFrame, Heartbeat, HmdPose, OperatorHello,
    PedalFrame, TrackerFrame,
};
use crate::robot_to_operator::{
    BaseCommand, BaseState, CommandReply, Event, FingertipPressure, GraspDetections, IkStatus,
    JointState, Status,
};

/// A message type's schema: its name (`asha.<Type>`) and the JSON Schema text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageSchema {
    /// `asha.<Type>`, e.g. `asha.JointState`.
    pub name: String,
    /// The JSON Schema document.
    pub json: String,
}

/// The schema of `T`, named `asha.<T's schema name>`.
pub fn of<T: JsonSchema>() -> MessageSchema {
    let generator = SchemaSettings::draft07()
        .with(|settings| settings.inline_subschemas = true)
        .into_generator();
    let schema = generator.into_root_schema_for::<T>();
    MessageSchema {
        name: format!("asha.{}", T::schema_name()),
        json: schema.as_value().to_string(),
    }
}

/// The schema of the structured messages of `stream`; `None` for the binary media streams
/// (and for streams this version does not know).
pub fn for_stream(stream: Stream) -> Option<MessageSchema> {
    Some(match stream {
        Stream::Trackers => of::<TrackerFrame>(),
        Stream::Hmd => of::<HmdPose>(),
        Stream::Gloves => of::<GloveFrame>(),
        Stream::Pedals => of::<PedalFrame>(),
        Stream::Face => of::<FaceFrame>(),
        Stream::Hello => of::<OperatorHello>(),
        Stream::Heartbeat => of::<Heartbeat>(),
        Stream::Calibration => of::<Calibration>(),
        Stream::Command => of::<CommandRequest>(),
        Stream::JointState => of::<JointState>(),
        Stream::Pressure => of::<FingertipPressure>(),
        Stream::Ik => of::<IkStatus>(),
        Stream::Base => of::<BaseState>(),
        Stream::BaseCommand => of::<BaseCommand>(),
        Stream::Status => of::<Status>(),
        Stream::Events => of::<Event>(),
        Stream::CommandReply => of::<CommandReply>(),
        Stream::Grasp => of::<GraspDetections>(),
        Stream::OperatorAudio
        | Stream::Video
        | Stream::Depth
        | Stream::Preview
        | Stream::RobotAudio => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_structured_stream_has_an_inlined_object_schema() {
        for stream in Stream::ALL {
            let Some(schema) = for_stream(stream) else {
                continue;
            };
            assert!(
                schema.name.starts_with("asha."),
                "{stream}: {}",
                schema.name
            );
            let value: serde_json::Value = serde_json::from_str(&schema.json).unwrap();
            assert_eq!(value["type"], "object", "{stream}");
            assert!(value["properties"]["header"].is_object(), "{stream}");
            assert!(!schema.json.contains("$ref"), "{stream} has a $ref");
        }
    }

    #[test]
    fn schemas_describe_the_wire_field_names() {
        let schema: serde_json::Value =
            serde_json::from_str(&for_stream(Stream::JointState).unwrap().json).unwrap();
        let sample = &schema["properties"]["joints"]["items"]["properties"];
        assert!(sample["position"].is_object());
        assert!(sample["name"].is_object());
    }
}
