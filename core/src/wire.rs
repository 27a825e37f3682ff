//! Messages between agents, and the one strict postcard encoding every driver uses.
//!
//! Field and variant order are part of the protocol: postcard encodes a variant by its index
//! and fields in declaration order. New variants go at the end.

use crate::consensus::Hull;
use crate::ids::{AgentId, Round, Tick};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What an agent sends to each of its neighbours. Every message carries its sender, tick and
/// (for consensus) round, so a receiver can check and place it without trusting arrival order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeighborMessage {
    /// Who sent it.
    pub sender: AgentId,
    /// The tick it belongs to (0: the start-up phase).
    pub tick: Tick,
    /// What it says.
    pub body: Body,
}

/// What a neighbour message carries, by stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Body {
    /// The start-up phase (tick 0): the initial estimate and the max/min hull, round by round.
    Startup {
        /// The round, 1..=L.
        round: Round,
        /// The sender's estimate.
        estimate: [f64; 6],
        /// Its max/min hull.
        hull: Box<Hull>,
    },
    /// The first exchange of tick k >= 1: the sender's range this tick (`None` if it had no
    /// valid measurement) and its latest final estimate (for `delta_{k-1}`, eq. 12), which is
    /// of tick `as_of`: k-1 unless the sender missed ticks (an outage, a skip).
    Ranges {
        /// The sender's range this tick.
        range: Option<f64>,
        /// Its final estimate of `as_of`.
        previous: [f64; 6],
        /// The tick of `previous`.
        as_of: Tick,
        /// The sender is back from a gap and its track has not yet been started again from a
        /// fix nor caught up with live neighbours': a receiver whose own track is live leaves
        /// its estimates out of this tick's consensus (Algorithms 1 and 2) rather than be
        /// pulled towards where the target was.
        stale: bool,
    },
    /// Consensus round `round` of tick k: the sender's estimate after round-1 and, in the last
    /// D rounds, its max/min hull. (Boxed: only D of the L rounds carry one, and a small
    /// message is cheaper to move; postcard encodes a box as its contents.)
    Consensus {
        /// The round, 1..=L.
        round: Round,
        /// The sender's estimate after the round before.
        estimate: [f64; 6],
        /// Its max/min hull, in the last D rounds.
        hull: Option<Box<Hull>>,
    },
    /// Round `round` of the `dkf`'s consensus on information, in the start-up phase (tick 0)
    /// or tick k: the sender's information vector and packed matrix after round-1 (27 floats).
    /// (The matrix boxed, as the hull: unboxed it would make every message of every algorithm
    /// 224 bytes to move instead of 64; postcard encodes the box as its contents.)
    Information {
        /// The round, 1..=L.
        round: Round,
        /// The information vector.
        vector: [f64; 6],
        /// The packed information matrix.
        matrix: Box<[f64; crate::information::PACKED]>,
    },
}

impl NeighborMessage {
    /// The position of this message in the tick's sequence of exchanges: 0 for `Ranges`, the
    /// round for the others.
    pub fn stage(&self) -> u32 {
        match &self.body {
            Body::Ranges { .. } => 0,
            Body::Startup { round, .. } | Body::Consensus { round, .. } | Body::Information { round, .. } => round.0,
        }
    }

    /// Every float in it is finite.
    pub fn is_finite(&self) -> bool {
        use crate::consensus::all_finite;
        match &self.body {
            Body::Startup { estimate, hull, .. } => all_finite(estimate) & hull.is_finite(),
            Body::Ranges { range, previous, .. } => range.is_none_or(f64::is_finite) & all_finite(previous),
            Body::Consensus { estimate, hull, .. } => {
                all_finite(estimate) & hull.as_ref().is_none_or(|h| h.is_finite())
            }
            Body::Information { vector, matrix, .. } => all_finite(vector) & all_finite(&matrix[..]),
        }
    }
}

/// Why bytes are not a message, or a message is not bytes.
#[derive(Debug, Error, PartialEq)]
pub enum WireError {
    /// The bytes do not decode as the type.
    #[error("malformed message: {0}")]
    Malformed(String),
    /// A message decoded and bytes were left over.
    #[error("{0} trailing bytes after the message")]
    TrailingBytes(usize),
    /// The message cannot be written (a bug, not bad input).
    #[error("cannot encode the message: {0}")]
    Encode(String),
}

/// Encodes one value. Plain data into a growable buffer does not fail, but a type postcard
/// cannot write (a map of unknown length, say) is an error, never an empty message.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, WireError> {
    postcard::to_stdvec(value).map_err(|e| WireError::Encode(e.to_string()))
}

/// Decodes exactly one value: trailing bytes are an error, not ignored.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, WireError> {
    let (value, rest) = postcard::take_from_bytes(bytes).map_err(|e| WireError::Malformed(e.to_string()))?;
    if rest.is_empty() {
        Ok(value)
    } else {
        Err(WireError::TrailingBytes(rest.len()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dkf's round message is 27 floats (a 6-vector and a packed symmetric 6x6) behind a
    /// 4-byte header (sender, tick, variant and round, one varint byte each when small).
    #[test]
    fn an_information_message_is_27_floats() {
        let m = NeighborMessage {
            sender: AgentId(3),
            tick: Tick(7),
            body: Body::Information {
                round: Round(2),
                vector: [1.0; 6],
                matrix: Box::new([2.0; crate::information::PACKED]),
            },
        };
        let bytes = encode(&m).expect("encodes");
        assert_eq!(bytes.len(), 4 + 27 * 8);
        assert_eq!(decode::<NeighborMessage>(&bytes), Ok(m));
    }

    #[test]
    fn a_message_with_any_infinite_or_nan_float_is_not_finite() {
        // 18 floats: the estimate, then the hull's maxima and minima.
        let consensus = |f: [f64; 18]| NeighborMessage {
            sender: AgentId(1),
            tick: Tick(2),
            body: Body::Consensus {
                round: Round(1),
                estimate: f[..6].try_into().expect("6"),
                hull: Some(Box::new(Hull {
                    max: f[6..12].try_into().expect("6"),
                    min: f[12..].try_into().expect("6"),
                })),
            },
        };
        assert!(consensus([-f64::MAX; 18]).is_finite());
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in 0..18 {
                let mut f = [0.5; 18];
                f[at] = bad;
                assert!(!consensus(f).is_finite(), "{bad} at {at}");
            }
        }
        let ranges = |range: Option<f64>| NeighborMessage {
            sender: AgentId(1),
            tick: Tick(2),
            body: Body::Ranges { range, previous: [f64::MAX; 6], as_of: Tick(1), stale: false },
        };
        assert!(ranges(None).is_finite() && ranges(Some(f64::MAX)).is_finite());
        assert!(!ranges(Some(f64::NAN)).is_finite() && !ranges(Some(f64::NEG_INFINITY)).is_finite());
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        let m = NeighborMessage {
            sender: AgentId(3),
            tick: Tick(7),
            body: Body::Ranges { range: Some(1.5), previous: [0.0; 6], as_of: Tick(6), stale: true },
        };
        let mut bytes = encode(&m).expect("encodes");
        assert_eq!(decode::<NeighborMessage>(&bytes), Ok(m));
        bytes.push(0);
        assert_eq!(decode::<NeighborMessage>(&bytes), Err(WireError::TrailingBytes(1)));
        assert!(matches!(decode::<NeighborMessage>(&bytes[..3]), Err(WireError::Malformed(_))));
    }
}
