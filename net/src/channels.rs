//! The run's message channels as data: every key a message of the run travels on, the type it
//! carries and how to decode it. A wire recording (`--record-wire`) names its channels' types
//! from here, a recorder subscribes to [`Channel::every`] literal key, and its access-control
//! row is built from the same list, so the three cannot disagree.

use crate::keys::Keys;
use crate::messages::{self, DecodeError};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// One channel of a run: a key and the one message type on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// `measurement/<i>`: target-sim -> agent i.
    Measurement(u32),
    /// `injection/<i>`: attacker -> agent i.
    Injection(u32),
    /// `range/<i>`: sensor i -> agent i (JSON, runs with external measurements).
    Range(u32),
    /// `agent/<i>`: agent i -> its neighbours.
    Neighbour(u32),
    /// `agent/<i>/to/<j>`: agent i -> neighbour j alone (an equivocating agent).
    NeighbourTo(u32, u32),
    /// `report/<i>`: agent i -> the collector and the target-sim.
    Report(u32),
    /// `tick`: target-sim -> attacker.
    Tick,
    /// `announce`: attacker -> target-sim.
    Announce,
    /// `truth`: target-sim -> collector.
    Truth,
    /// `attack/log`: attacker -> collector.
    AttackLog,
    /// `attack/control`: CLI -> attacker.
    AttackControl,
    /// `byzantine/<i>`: CLI -> agent i.
    Byzantine(u32),
    /// `control`: CLI or collector -> everyone.
    Control,
    /// `telemetry`: collector -> CLI (JSON, not postcard).
    Telemetry,
}

/// What a channel's payloads are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MessageType {
    /// The Rust type of the body, as `cotrack_net::messages` or `cotrack_core::wire` name it.
    pub name: &'static str,
    /// `postcard` (inside `Envelope::V1 { run, body }`) or `json`.
    pub encoding: &'static str,
    /// The body's fields in wire order, as the protocol documentation lists them.
    pub layout: &'static str,
}

const fn postcard(name: &'static str, layout: &'static str) -> MessageType {
    MessageType { name, encoding: "postcard", layout }
}

impl Channel {
    /// Every channel of a run whose agents have these neighbours (ascending, as the graph
    /// lists them): the literal keys a recorder subscribes to.
    pub fn every(neighbours: &[Vec<u32>]) -> Vec<Channel> {
        let mut all = Vec::new();
        for (i, around) in neighbours.iter().enumerate() {
            let i = i as u32;
            all.extend([Channel::Measurement(i), Channel::Range(i), Channel::Injection(i), Channel::Neighbour(i)]);
            all.extend(around.iter().map(|&j| Channel::NeighbourTo(i, j)));
            all.extend([Channel::Report(i), Channel::Byzantine(i)]);
        }
        all.extend([
            Channel::Tick,
            Channel::Announce,
            Channel::Truth,
            Channel::AttackLog,
            Channel::AttackControl,
            Channel::Control,
            Channel::Telemetry,
        ]);
        all
    }

    /// Its key in the run of `keys`.
    pub fn key(self, keys: &Keys) -> String {
        match self {
            Channel::Measurement(i) => keys.measurement(i),
            Channel::Injection(i) => keys.injection(i),
            Channel::Range(i) => keys.range(i),
            Channel::Neighbour(i) => keys.neighbour(i),
            Channel::NeighbourTo(i, j) => keys.neighbour_to(i, j),
            Channel::Report(i) => keys.report(i),
            Channel::Tick => keys.tick(),
            Channel::Announce => keys.announce(),
            Channel::Truth => keys.truth(),
            Channel::AttackLog => keys.attack_log(),
            Channel::AttackControl => keys.attack_control(),
            Channel::Byzantine(i) => keys.byzantine(i),
            Channel::Control => keys.control(),
            Channel::Telemetry => keys.telemetry(),
        }
    }

    /// The channel of a key of the run of `keys`; `None` for any other key.
    pub fn of_key(keys: &Keys, key: &str) -> Option<Channel> {
        let rest = key.strip_prefix("cotrack/")?.strip_prefix(keys.run())?.strip_prefix('/')?;
        let parts: Vec<&str> = rest.split('/').collect();
        let id = |s: &str| s.parse::<u32>().ok();
        Some(match parts.as_slice() {
            ["measurement", i] => Channel::Measurement(id(i)?),
            ["injection", i] => Channel::Injection(id(i)?),
            ["range", i] => Channel::Range(id(i)?),
            ["agent", i] => Channel::Neighbour(id(i)?),
            ["agent", i, "to", j] => Channel::NeighbourTo(id(i)?, id(j)?),
            ["report", i] => Channel::Report(id(i)?),
            ["byzantine", i] => Channel::Byzantine(id(i)?),
            ["tick"] => Channel::Tick,
            ["announce"] => Channel::Announce,
            ["truth"] => Channel::Truth,
            ["attack", "log"] => Channel::AttackLog,
            ["attack", "control"] => Channel::AttackControl,
            ["control"] => Channel::Control,
            ["telemetry"] => Channel::Telemetry,
            _ => return None,
        })
    }

    /// The type of its payloads.
    pub fn message(self) -> MessageType {
        match self {
            Channel::Measurement(_) => postcard(
                "cotrack_net::messages::MeasurementMsg",
                "{ agent: u32, tick: u32, measurement: Toa { emitted_s: f64, arrival_s: f64 } | Range { metres: f64 }, injections_expected: u32 }",
            ),
            Channel::Injection(_) => postcard(
                "cotrack_net::messages::InjectionMsg",
                "{ agent: u32, tick: u32, values: [f64] }",
            ),
            Channel::Range(_) => MessageType {
                name: "cotrack_net::messages::RangeMsg",
                encoding: "json",
                layout: "{ t: f64, range_m: f64, sigma_m?: f64 } (examples/range.schema.json)",
            },
            Channel::Neighbour(_) | Channel::NeighbourTo(..) => postcard(
                "cotrack_core::wire::NeighborMessage",
                "{ sender: u32, tick: u32, body: Startup { round: u32, estimate: [f64; 6], hull } | Ranges { range: Option<f64>, previous: [f64; 6], as_of: u32, stale: bool } | Consensus { round: u32, estimate: [f64; 6], hull: Option<hull> } | Information { round: u32, vector: [f64; 6], matrix: [f64; 21] } }",
            ),
            Channel::Report(_) => postcard(
                "cotrack_net::messages::AgentReport",
                "Started { agent: u32, f_hat: f64 } | Tick(TickReportMsg) | Gap { agent: u32, first: u32, last: u32, cause }",
            ),
            Channel::Tick => postcard("cotrack_net::messages::TickStart", "{ tick: u32 }"),
            Channel::Announce => postcard("cotrack_net::messages::Announce", "{ tick: u32, counts: [(u32, u32)] }"),
            Channel::Truth => postcard(
                "cotrack_net::messages::TruthMsg",
                "{ tick: u32, state: [f64; 6], measurements: [Measurement] }",
            ),
            Channel::AttackLog => postcard("cotrack_net::messages::AttackLogMsg", "{ tick: u32, attacked: [u32] }"),
            Channel::AttackControl => postcard(
                "cotrack_net::messages::AttackCommand",
                "Start { agents: [u32], magnitude: f64, shape, direction: Option<[f64; 3]>, ticks: Option<u32> } | Stop { agents: [u32] }",
            ),
            Channel::Byzantine(_) => postcard("cotrack_net::messages::ByzantineCommand", "Start(Lie) | Stop"),
            Channel::Control => postcard("cotrack_net::messages::Control", "Shutdown"),
            Channel::Telemetry => MessageType {
                name: "cotrack_net::telemetry::Telemetry",
                encoding: "json",
                layout: "the telemetry's JSON (docs: Watching a network)",
            },
        }
    }

    /// A payload of this channel in run `run`, decoded strictly (as a receiver would) and
    /// shown as JSON; a sender field that is not the key's agent is refused, as receivers do.
    pub fn decode(self, run: &str, bytes: &[u8]) -> Result<serde_json::Value, DecodeError> {
        use crate::messages as m;
        let json = match self {
            Channel::Measurement(_) => as_json::<m::MeasurementMsg>(run, bytes)?,
            Channel::Injection(_) => as_json::<m::InjectionMsg>(run, bytes)?,
            Channel::Range(_) => serde_json::from_slice::<m::RangeMsg>(bytes)
                .map(|r| to_json(&r))
                .map_err(|e| DecodeError::Wire(cotrack_core::wire::WireError::Malformed(e.to_string())))?,
            Channel::Neighbour(i) | Channel::NeighbourTo(i, _) => {
                let message: cotrack_core::wire::NeighborMessage = messages::decode(run, bytes)?;
                if message.sender.0 != i {
                    return Err(DecodeError::WrongSender {
                        expected: cotrack_core::ids::AgentId(i),
                        claimed: message.sender,
                    });
                }
                to_json(&message)
            }
            Channel::Report(_) => as_json::<m::AgentReport>(run, bytes)?,
            Channel::Tick => as_json::<m::TickStart>(run, bytes)?,
            Channel::Announce => as_json::<m::Announce>(run, bytes)?,
            Channel::Truth => as_json::<m::TruthMsg>(run, bytes)?,
            Channel::AttackLog => as_json::<m::AttackLogMsg>(run, bytes)?,
            Channel::AttackControl => as_json::<m::AttackCommand>(run, bytes)?,
            Channel::Byzantine(_) => as_json::<m::ByzantineCommand>(run, bytes)?,
            Channel::Control => as_json::<m::Control>(run, bytes)?,
            Channel::Telemetry => serde_json::from_slice::<crate::telemetry::Telemetry>(bytes)
                .map(|t| to_json(&t))
                .map_err(|e| DecodeError::Wire(cotrack_core::wire::WireError::Malformed(e.to_string())))?,
        };
        Ok(json)
    }
}

impl std::fmt::Display for Channel {
    /// The key below `cotrack/<run>/`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let keys = Keys::new("r").expect("a valid run id");
        let key = self.key(&keys);
        f.write_str(key.strip_prefix("cotrack/r/").unwrap_or(&key))
    }
}

fn to_json<T: Serialize>(value: &T) -> serde_json::Value {
    serde_json::to_value(value).unwrap_or(serde_json::Value::Null)
}

fn as_json<T: DeserializeOwned + Serialize>(run: &str, bytes: &[u8]) -> Result<serde_json::Value, DecodeError> {
    let body: T = messages::decode(run, bytes)?;
    Ok(to_json(&body))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_round_trips_through_its_key_and_names_a_type() {
        let keys = Keys::new("run-1").expect("keys");
        let neighbours = vec![vec![1, 2], vec![0], vec![0]];
        let every = Channel::every(&neighbours);
        // 3 agents x (measurement, range, injection, agent, report, byzantine), 4 directed edges, 7 run-wide.
        assert_eq!(every.len(), 3 * 6 + 4 + 7);
        for channel in every {
            let key = channel.key(&keys);
            assert_eq!(Channel::of_key(&keys, &key), Some(channel), "{key}");
            assert!(key.ends_with(&channel.to_string()), "{key} vs {channel}");
            assert!(!channel.message().name.is_empty());
        }
        assert_eq!(Channel::of_key(&keys, "cotrack/run-2/tick"), None, "another run's key");
        assert_eq!(Channel::of_key(&keys, "cotrack/run-1/agent/x"), None);
        assert_eq!(Channel::of_key(&keys, "cotrack/run-1/status"), None, "a queryable, not a channel");
    }

    #[test]
    fn a_payload_decodes_as_its_channels_type_and_a_forged_sender_is_refused() {
        let tick = messages::encode("r", &messages::TickStart { tick: cotrack_core::ids::Tick(7) }).expect("encodes");
        assert_eq!(Channel::Tick.decode("r", &tick).expect("decodes"), serde_json::json!({ "tick": 7 }));
        assert!(Channel::Tick.decode("other", &tick).is_err(), "another run's message");
        assert!(Channel::Truth.decode("r", &tick).is_err(), "a tick is no truth");
        let message = cotrack_core::wire::NeighborMessage {
            sender: cotrack_core::ids::AgentId(2),
            tick: cotrack_core::ids::Tick(1),
            body: cotrack_core::wire::Body::Ranges {
                range: Some(3.0),
                previous: [0.0; 6],
                as_of: cotrack_core::ids::Tick(0),
                stale: false,
            },
        };
        let bytes = messages::encode("r", &message).expect("encodes");
        assert_eq!(Channel::Neighbour(2).decode("r", &bytes).expect("decodes")["sender"], 2);
        assert!(matches!(Channel::Neighbour(3).decode("r", &bytes), Err(DecodeError::WrongSender { .. })));
    }
}
