//! The header every structured message carries: version, sequence number and source timestamp.

use serde::{Deserialize, Serialize};

use crate::validate::{ValidationError, check_stamp};
use crate::version::{ProtocolVersion, VERSION};

/// Common header of every structured message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Header {
    /// Protocol version the sender speaks.
    pub version: ProtocolVersion,
    /// Per-stream sequence number, incremented by one for every sample the sender publishes.
    /// Receivers use it to count gaps and to drop samples that arrive out of order.
    pub seq: u64,
    /// Source timestamp: microseconds since the Unix epoch on the sender's clock, taken when the
    /// data was captured (a tracker sample) or produced (a joint state).
    pub stamp_us: u64,
}

impl Header {
    /// A header of the current [`VERSION`].
    pub fn new(seq: u64, stamp_us: u64) -> Self {
        Self {
            version: VERSION,
            seq,
            stamp_us,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), ValidationError> {
        check_stamp(self.stamp_us)
    }
}
