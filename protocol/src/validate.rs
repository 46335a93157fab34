//! Value checks shared by all messages: finite numbers, ranges, unit quaternions, timestamps, sizes.
//!
//! Every decoded message is validated before it is returned, so nothing out of range reaches a
//! consumer; encoders validate too, so a sender cannot publish what a receiver would reject.

/// Tolerance on the norm of a unit quaternion: `|‖q‖ − 1| ≤ QUATERNION_NORM_TOLERANCE`.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Earliest accepted source timestamp: 2001-09-09T01:46:40Z (10⁹ s after the epoch), in microseconds.
pub const MIN_STAMP_US: u64 = 1_000_000_000_000_000;

/// Latest accepted source timestamp: 2100-01-01T00:00:00Z, in microseconds.
pub const MAX_STAMP_US: u64 = 4_102_444_800_000_000;

/// A value that breaks the protocol's rules.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ValidationError {
    /// A number is NaN or infinite.
    #[error("field {field} is not a finite number")]
    NonFinite {
        /// Dotted path of the field.
        field: &'static str,
    },
    /// A number is outside its documented range.
    #[error("field {field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Dotted path of the field.
        field: &'static str,
        /// The value received.
        value: f64,
        /// Inclusive lower bound.
        min: f64,
        /// Inclusive upper bound.
        max: f64,
    },
    /// A quaternion's norm differs from one by more than [`QUATERNION_NORM_TOLERANCE`].
    #[error("field {field} is not a unit quaternion (norm {norm})")]
    NonUnitQuaternion {
        /// Dotted path of the field.
        field: &'static str,
        /// The norm received.
        norm: f64,
    },
    /// A timestamp outside [`MIN_STAMP_US`, `MAX_STAMP_US`].
    #[error("timestamp {stamp_us} us is not between 2001 and 2100")]
    AbsurdTimestamp {
        /// The timestamp received.
        stamp_us: u64,
    },
    /// A list or string is longer than allowed.
    #[error("field {field} has {len} elements, at most {max} are allowed")]
    TooLong {
        /// Dotted path of the field.
        field: &'static str,
        /// Length received.
        len: usize,
        /// Maximum allowed.
        max: usize,
    },
    /// An identifier is empty or contains a character outside `[A-Za-z0-9_-]`.
    #[error("field {field} is not a valid identifier (1-64 characters of A-Z a-z 0-9 _ -)")]
    BadIdentifier {
        /// Dotted path of the field.
        field: &'static str,
    },
}

pub(crate) fn check_finite(field: &'static str, value: f64) -> Result<(), ValidationError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::NonFinite { field })
    }
}

pub(crate) fn check_range(
    field: &'static str,
    value: f64,
    min: f64,
    max: f64,
) -> Result<(), ValidationError> {
    check_finite(field, value)?;
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ValidationError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    }
}

pub(crate) fn check_stamp(stamp_us: u64) -> Result<(), ValidationError> {
    if (MIN_STAMP_US..=MAX_STAMP_US).contains(&stamp_us) {
        Ok(())
    } else {
        Err(ValidationError::AbsurdTimestamp { stamp_us })
    }
}

pub(crate) fn check_len(
    field: &'static str,
    len: usize,
    max: usize,
) -> Result<(), ValidationError> {
    if len <= max {
        Ok(())
    } else {
        Err(ValidationError::TooLong { field, len, max })
    }
}

/// Whether `text` is a valid identifier: 1–64 characters of `A-Z a-z 0-9 _ -`.
pub fn is_identifier(text: &str) -> bool {
    (1..=64).contains(&text.len())
        && text
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

pub(crate) fn check_identifier(field: &'static str, text: &str) -> Result<(), ValidationError> {
    if is_identifier(text) {
        Ok(())
    } else {
        Err(ValidationError::BadIdentifier { field })
    }
}
