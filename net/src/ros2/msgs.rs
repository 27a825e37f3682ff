//! The ROS 2 messages an agent publishes, as serde types serialised to CDR (little endian, with
//! the 4-byte encapsulation header ROS 2 puts before every payload) by `cdr-encoding`. Field
//! order and types are those of the Jazzy message definitions; CDR has no field names, so the
//! order is the format.

// Each field is the message definition's field of the same name, documented there.
#![allow(missing_docs)]

use byteorder::LittleEndian;
use serde::ser::{SerializeTuple, Serializer};
use serde::Serialize;

/// CDR, little endian, no options: what rmw_zenoh writes and reads.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// The time `unix_ns` nanoseconds after the Unix epoch.
    pub fn from_unix_ns(unix_ns: i64) -> Time {
        Time { sec: unix_ns.div_euclid(1_000_000_000) as i32, nanosec: unix_ns.rem_euclid(1_000_000_000) as u32 }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `float64[36]`: a fixed array is a CDR tuple (no length), and serde's derive stops at 32.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance36(pub [f64; 36]);

impl Serialize for Covariance36 {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut t = serializer.serialize_tuple(36)?;
        for x in &self.0 {
            t.serialize_element(x)?;
        }
        t.end()
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`: the covariance over (x, y, z, rotation about x, y,
/// z), row by row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance36,
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: PoseWithCovariance,
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`; `level` is its `byte` (OK 0, WARN 1, ERROR 2, STALE 3).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

/// A CDR payload could not be written (a string or sequence too long for CDR's lengths).
#[derive(Debug, thiserror::Error)]
#[error("writing a ROS 2 message as CDR: {0}")]
pub struct CdrError(String);

/// `message` as a ROS 2 payload: the encapsulation header, then the message in CDR.
pub fn to_cdr<T: Serialize>(message: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(message).map_err(|e| CdrError(e.to_string()))?;
    let mut out = Vec::with_capacity(CDR_LE_HEADER.len() + body.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header { stamp: Time { sec: 1_766_600_000, nanosec: 250_000_000 }, frame_id: "map".into() }
    }

    #[test]
    fn a_pose_with_covariance_is_laid_out_as_cdr_aligns_it() {
        let m = PoseWithCovarianceStamped {
            header: header(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point { x: 1.5, y: -2.0, z: 30.25 },
                    orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
                },
                covariance: Covariance36(std::array::from_fn(|i| i as f64)),
            },
        };
        let b = to_cdr(&m).expect("cdr");
        // header 4; stamp 8; "map" as length 4 + 3 bytes + NUL; the pose starts 8-aligned.
        assert_eq!(b.len(), 4 + 8 + 8 + 7 * 8 + 36 * 8);
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(&b[4..8], &1_766_600_000i32.to_le_bytes());
        assert_eq!(&b[12..16], &4u32.to_le_bytes());
        assert_eq!(&b[16..20], b"map\0");
        assert_eq!(&b[20..28], &1.5f64.to_le_bytes());
        assert_eq!(&b[b.len() - 8..], &35.0f64.to_le_bytes());
    }

    #[test]
    fn a_diagnostic_array_writes_its_strings_and_sequences_with_lengths() {
        let m = DiagnosticArray {
            header: header(),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::WARN,
                name: "n".into(),
                message: String::new(),
                hardware_id: "h".into(),
                values: vec![KeyValue { key: "k".into(), value: "v".into() }],
            }],
        };
        let b = to_cdr(&m).expect("cdr");
        // After the header (4 + 16): one status, its level byte, then "n" 4-aligned.
        assert_eq!(&b[20..24], &1u32.to_le_bytes());
        assert_eq!(b[24], 1);
        assert_eq!(&b[28..32], &2u32.to_le_bytes());
        assert_eq!(&b[32..34], b"n\0");
    }

    #[test]
    fn times_before_and_after_the_epoch_split_into_seconds_and_nanoseconds() {
        assert_eq!(Time::from_unix_ns(1_500_000_001), Time { sec: 1, nanosec: 500_000_001 });
        assert_eq!(Time::from_unix_ns(-1), Time { sec: -1, nanosec: 999_999_999 });
    }
}
