//! The runtime's messages besides the agents' own (`cotrack_core::wire::NeighborMessage`), and
//! the envelope every message travels in. Field and variant order are part of the protocol
//! (postcard encodes variants by index, fields in order); new variants go at the end.
//!
//! Agents and ticks travel as core's [`AgentId`] and [`Tick`]: postcard encodes a newtype struct
//! as its content, so their bytes are those of a bare `u32` (tested below against the bare
//! layout), and a struct in a newtype variant as its fields.

use cotrack_core::config::Shape;
use cotrack_core::ids::{AgentId, Tick};
use cotrack_core::node::GapCause;
use cotrack_core::toa::Measurement;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Mutex;

/// Every payload on the wire is `Envelope::V1 { run, body }`, postcard-encoded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Envelope<T> {
    /// The first and only version.
    V1 {
        /// The run id: a message of another run is refused.
        run: String,
        /// The message.
        body: T,
    },
}

/// target-sim -> agent: the agent's TOA measurement of `tick`, and how many injected samples
/// the attacker announced for it (so the agent knows how long to wait; it does not tell the
/// estimator anything).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeasurementMsg {
    /// The agent it is for.
    pub agent: AgentId,
    /// The tick it measures.
    pub tick: Tick,
    /// The agent's time of arrival (or a recorded range).
    pub measurement: Measurement,
    /// How many injections the attacker announced for this agent and tick.
    pub injections_expected: u32,
}

/// sensor -> agent: one reading of a ranging sensor outside the project, as JSON (not
/// postcard: any language's JSON library writes it; the run is in the key, not the body).
/// `examples/range.schema.json` is its JSON Schema.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeMsg {
    /// When the sensor measured, Unix seconds on the agent's (synchronised) clock.
    pub t: f64,
    /// The range, metres.
    pub range_m: f64,
    /// Its standard deviation, metres (the dkf's; Algorithms 1 and 2 keep `b_v`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_m: Option<f64>,
}

/// attacker -> victim: data to add to its `y_i`, row-normalised metres, one per row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InjectionMsg {
    /// The victim.
    pub agent: AgentId,
    /// The tick it is for.
    pub tick: Tick,
    /// What to add to each of the victim's rows.
    pub values: Vec<f64>,
}

/// agent -> orchestrator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(
    clippy::large_enum_variant,
    reason = "decoded once per report and moved into the collector's map, not copied around"
)]
pub enum AgentReport {
    /// Start-up done: `f^(0)` known, ready for tick 1.
    Started {
        /// The agent.
        agent: AgentId,
        /// Its `f^(0)`.
        f_hat: f64,
    },
    /// A tick's results.
    Tick(TickReportMsg),
    /// Ticks `first..=last` the agent went on without (it reports none of them), and why.
    Gap {
        /// The agent.
        agent: AgentId,
        /// The first tick it went without.
        first: Tick,
        /// The last tick it went without.
        last: Tick,
        /// Why.
        cause: GapCause,
    },
}

impl AgentReport {
    /// The agent that sent it.
    pub fn agent(&self) -> AgentId {
        match self {
            AgentReport::Started { agent, .. } | AgentReport::Gap { agent, .. } => *agent,
            AgentReport::Tick(r) => r.agent,
        }
    }

    /// The latest tick the agent is done with: 0 for `Started`, a gap's last tick.
    pub fn tick(&self) -> Tick {
        match self {
            AgentReport::Started { .. } => Tick(0),
            AgentReport::Tick(r) => r.tick,
            AgentReport::Gap { last, .. } => *last,
        }
    }
}

/// One agent's results of one tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TickReportMsg {
    /// The agent.
    pub agent: AgentId,
    /// The tick.
    pub tick: Tick,
    /// Its final estimate (position, velocity).
    pub estimate: [f64; 6],
    /// Its detection statistic, if it had rows to test.
    pub statistic: Option<f64>,
    /// The threshold the statistic was tested against.
    pub threshold: f64,
    /// It flagged its own measurement as attacked.
    pub flagged: bool,
    /// The saturation gain used, if any.
    pub gain: Option<f64>,
    /// The mismatch bound the threshold used.
    pub mismatch_used: f64,
    /// Its error bound `rho` after the tick.
    pub error_bound: f64,
    /// Neighbour messages this tick's stages did without.
    pub messages_missed: u32,
    /// Totals so far: inputs dropped, stages closed without every neighbour.
    pub dropped: u64,
    /// Stages closed by the deadline without every neighbour, so far.
    pub stages_short: u64,
    /// Wall time of each consensus round of this tick at this agent, microseconds (from the
    /// round's start to its close), for `cotrack bench net`.
    pub round_us: Vec<u32>,
    /// The agent process's peak resident set size, KiB.
    pub max_rss_kib: u64,
    /// Totals so far, start-up included: neighbour messages closed stages did without, and
    /// what the run's `[faults]` lost and delayed on their way to this agent.
    pub missed_total: u64,
    /// Messages the run's faults lost on their way to it, so far.
    pub fault_lost: u64,
    /// Messages the run's faults delayed on their way to it, so far.
    pub fault_delayed: u64,
    /// Neighbours whose messages stood out this tick (ascending id).
    pub suspects: Vec<AgentId>,
    /// Ground truth for the collector: this agent lied this tick (a live compromise), and the
    /// first tick of those lies (its messages lie from then on, also in ticks it gave up on
    /// to catch up with the run and so never reported).
    pub lying: bool,
    /// The first tick of its current lies, if it lies.
    pub lying_since: Option<Tick>,
    /// The track was started again from the neighbours' ranges this tick, after a gap.
    pub reacquired: bool,
    /// The dkf's covariance of the estimate, its upper triangle row by row (21 floats); `None`
    /// for Algorithms 1 and 2.
    pub covariance: Option<[f64; 21]>,
    /// Ticks so far whose update went without its own range (an empty sensor window, a range
    /// that was not a number).
    pub unmeasured_total: u64,
}

/// target-sim -> attacker: tick `tick` is next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TickStart {
    /// The tick that is next.
    pub tick: Tick,
}

/// attacker -> target-sim: (victim, injections) for `tick`, after publishing them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Announce {
    /// The tick.
    pub tick: Tick,
    /// Per victim, the injections published for it.
    pub counts: Vec<(AgentId, u32)>,
}

/// target-sim -> orchestrator: the log of a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthMsg {
    /// The tick.
    pub tick: Tick,
    /// The target's true state.
    pub state: [f64; 6],
    /// Every agent's measurement of the tick, in agent order.
    pub measurements: Vec<Measurement>,
}

/// attacker -> orchestrator: ground truth of `tick` (victims with a non-zero injection).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttackLogMsg {
    /// The tick.
    pub tick: Tick,
    /// The victims whose injection this tick was not zero.
    pub attacked: Vec<AgentId>,
}

/// orchestrator -> attacker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum AttackCommand {
    /// From the next tick on; `ticks: None` until stopped; `direction: None` draws one.
    /// Start live attacks.
    Start {
        /// The victims.
        agents: Vec<AgentId>,
        /// The level, metres.
        magnitude: f64,
        /// How the injection evolves.
        shape: Shape,
        /// The spoofed direction; `None` draws one per victim.
        direction: Option<[f64; 3]>,
        /// How many ticks; `None` until stopped.
        ticks: Option<u32>,
    },
    /// Ends live attacks on these agents (all of them when empty).
    /// Stop live attacks.
    Stop {
        /// The victims (every one when empty).
        agents: Vec<AgentId>,
    },
}

/// orchestrator -> one agent: lie from the next tick on, or stop lying.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ByzantineCommand {
    /// Lie from the next tick on.
    Start(cotrack_core::config::Lie),
    /// Stop lying.
    Stop,
}

/// orchestrator -> everyone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Every process ends the run.
    Shutdown,
}

/// The collector's answer to `cotrack status`, which also prints it as JSON: a summary for
/// people and scripts, its agents and ticks bare numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// The run id.
    pub run: String,
    /// `lockstep` or `realtime`.
    pub mode: String,
    /// The latest tick any agent reported.
    pub tick: u32,
    /// The number of agents.
    pub agents: u32,
    /// Agents whose liveliness token is present.
    pub alive: Vec<u32>,
    /// Agents whose latest report, if it is of the last 10 ticks, is flagged.
    pub flagged: Vec<u32>,
    /// Agents under attack at the latest tick of the attacker's log (ground truth).
    pub attacked: Vec<u32>,
    /// (agent, tick) of each flagged agent: the first tick of its flags since it last reported
    /// none, in its own reports' ticks (so the detection delay does not hang on when
    /// `cotrack status` asked).
    pub flagged_since: Vec<(u32, u32)>,
    /// (agent, tick) of each agent under attack at the latest tick of the attacker's log: the
    /// first tick of that attack (ground truth).
    pub attacked_since: Vec<(u32, u32)>,
    /// Agents some neighbour suspected in its latest report, and agents lying (ground truth):
    /// of each agent, its latest report if it is of the last 10 ticks (agents skip ticks).
    pub suspected: Vec<u32>,
    /// Agents lying in their latest report (ground truth).
    pub byzantine: Vec<u32>,
    /// (agent, tick) of each suspected agent: the earliest first tick of the runs of suspicion
    /// of it the honest agents who suspect it now are in; of each compromised agent: the first
    /// tick of its lies (its own report says).
    pub suspected_since: Vec<(u32, u32)>,
    /// (agent, first tick of its lies) of each lying agent.
    pub byzantine_since: Vec<(u32, u32)>,
    /// Mean over agents of the running mean of the squared position error, m^2.
    pub running_msee_pos: Option<f64>,
    /// The honest agents' mean squared position error over the last ticks with a log
    /// (`RECENT_TICKS`; an agent's ticks while it lied left out), m^2: the running mean above
    /// is the start-up's for a long time, this is the network's now.
    pub recent_msee_pos: Option<f64>,
    /// Messages dropped, the collector's and every agent's, so far.
    pub dropped_messages: u64,
    /// False when the ranges come from sensors outside the project: no truth, no MSEE.
    pub ground_truth: bool,
    /// Ticks without the agent's own range so far, summed over the agents' latest reports.
    pub ticks_unmeasured: u64,
    /// The latest tick each agent reported, by agent.
    pub reported: Vec<(u32, u32)>,
    /// Agents that left and came back: when they came back and when they reported again.
    pub rejoins: Vec<Rejoin>,
    /// The latest tick the target-sim started: agents far behind it cannot keep up with dt.
    pub network_tick: u32,
    /// Ticks each agent did not report since its first (by agent; only agents that skipped).
    pub skipped: Vec<(u32, u32)>,
    /// The median over agents of their latest tick's consensus time (the sum of its rounds), ms.
    pub consensus_ms: Option<f64>,
}

/// An agent that left the run and joined it again (a restarted process, a healed partition).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejoin {
    /// The agent.
    pub agent: u32,
    /// The last tick it reported before it left.
    pub left_after: u32,
    /// The network's tick when its presence was seen again.
    pub back_at: u32,
    /// Its first report after coming back.
    pub reported_at: Option<u32>,
}

/// Why bytes on a key are not the message expected there.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    /// The bytes are not a message of the type.
    #[error("{0}")]
    Wire(#[from] cotrack_core::wire::WireError),
    /// The message is of another run.
    #[error("message of run {found:?}, expected {expected:?}")]
    WrongRun {
        /// This run.
        expected: String,
        /// The run it names.
        found: String,
    },
    /// The message names another sender than its key.
    #[error("sender {claimed} is not {expected}, whose key it came on")]
    WrongSender {
        /// The key's agent.
        expected: AgentId,
        /// The sender it names.
        claimed: AgentId,
    },
}

impl DecodeError {
    /// A short name for counting.
    pub fn kind(&self) -> &'static str {
        match self {
            DecodeError::Wire(cotrack_core::wire::WireError::TrailingBytes(_)) => "trailing bytes",
            DecodeError::Wire(_) => "malformed",
            DecodeError::WrongRun { .. } => "wrong run",
            DecodeError::WrongSender { .. } => "wrong sender",
        }
    }
}

/// The borrowed form of [`Envelope`], for encoding without a copy: the same bytes.
#[derive(Serialize)]
enum EnvelopeRef<'a, T> {
    V1 { run: &'a str, body: &'a T },
}

/// `Envelope::V1 { run, body }`, postcard-encoded.
pub fn encode<T: Serialize>(run: &str, body: &T) -> Result<Vec<u8>, cotrack_core::wire::WireError> {
    cotrack_core::wire::encode(&EnvelopeRef::V1 { run, body })
}

/// Strict: exactly one envelope, of this run.
pub fn decode<T: DeserializeOwned>(run: &str, bytes: &[u8]) -> Result<T, DecodeError> {
    let Envelope::V1 { run: found, body } = cotrack_core::wire::decode::<Envelope<T>>(bytes)?;
    if found != run {
        return Err(DecodeError::WrongRun { expected: run.to_string(), found });
    }
    Ok(body)
}

/// Checks that a message claiming `claimed` came on the key of `expected`.
pub fn check_sender(expected: Option<AgentId>, claimed: AgentId) -> Result<(), DecodeError> {
    match expected {
        Some(expected) if expected != claimed => Err(DecodeError::WrongSender { expected, claimed }),
        _ => Ok(()),
    }
}

/// Counts dropped messages by kind, logging the first of each kind only.
#[derive(Debug, Default)]
pub struct Drops {
    counts: Mutex<BTreeMap<String, u64>>,
}

impl Drops {
    /// Counts one drop of `kind` and logs it if it is the first of its kind.
    pub fn record(&self, kind: &str, detail: &dyn std::fmt::Display) {
        let mut counts = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        let count = counts.entry(kind.to_string()).or_insert(0);
        *count += 1;
        if *count == 1 {
            tracing::warn!(kind, "dropping a message: {detail} (further drops of this kind are counted, not logged)");
        }
    }

    /// All drops, every kind.
    pub fn total(&self) -> u64 {
        self.counts.lock().unwrap_or_else(|p| p.into_inner()).values().sum()
    }

    /// The drops so far by kind.
    pub fn snapshot(&self) -> BTreeMap<String, u64> {
        self.counts.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotrack_core::wire::NeighborMessage;
    use proptest::prelude::*;

    #[test]
    fn run_and_sender_are_checked() {
        let m = TickStart { tick: Tick(4) };
        let bytes = encode("a", &m).expect("encodes");
        assert_eq!(decode::<TickStart>("a", &bytes), Ok(m));
        assert!(matches!(decode::<TickStart>("b", &bytes), Err(DecodeError::WrongRun { .. })));
        assert!(
            check_sender(Some(AgentId(3)), AgentId(4)).is_err() && check_sender(Some(AgentId(3)), AgentId(3)).is_ok()
        );
        let mut long = bytes.clone();
        long.push(1);
        assert_eq!(decode::<TickStart>("a", &long).map_err(|e| e.kind()), Err("trailing bytes"));
    }

    proptest! {
        /// Random bytes never panic the decoder of any message type.
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
            let _ = decode::<NeighborMessage>("r", &bytes);
            let _ = decode::<MeasurementMsg>("r", &bytes);
            let _ = decode::<InjectionMsg>("r", &bytes);
            let _ = decode::<AgentReport>("r", &bytes);
            let _ = decode::<TickStart>("r", &bytes);
            let _ = decode::<Announce>("r", &bytes);
            let _ = decode::<TruthMsg>("r", &bytes);
            let _ = decode::<AttackLogMsg>("r", &bytes);
            let _ = decode::<AttackCommand>("r", &bytes);
            let _ = decode::<Control>("r", &bytes);
            let _ = decode::<Status>("r", &bytes);
        }

        /// A valid envelope with random bytes appended or cut is an error, not a panic.
        #[test]
        fn damaged_envelopes_are_errors(tick in any::<u32>(), cut in 0usize..12, tail in proptest::collection::vec(any::<u8>(), 1..8)) {
            let bytes = encode("run-1", &AgentReport::Started { agent: AgentId(3), f_hat: f64::from(tick) }).expect("encodes");
            let mut longer = bytes.clone();
            longer.extend(&tail);
            prop_assert!(decode::<AgentReport>("run-1", &longer).is_err());
            let shorter = &bytes[..bytes.len().saturating_sub(cut + 1)];
            prop_assert!(decode::<AgentReport>("run-1", shorter).is_err());
        }
    }

    #[test]
    fn the_borrowed_envelope_writes_the_same_bytes_as_the_owned_one() {
        let body = TickStart { tick: Tick(42) };
        let owned =
            cotrack_core::wire::encode(&Envelope::V1 { run: "r-1".to_string(), body: body.clone() }).expect("encodes");
        assert_eq!(encode("r-1", &body).expect("encodes"), owned);
    }

    /// The typed messages write the bytes of their bare-`u32` layout, which the wire format is.
    #[test]
    fn typed_ids_write_the_bytes_of_bare_integers() {
        #[derive(Serialize)]
        struct BareMeasurement {
            agent: u32,
            tick: u32,
            measurement: Measurement,
            injections_expected: u32,
        }
        #[derive(Serialize)]
        enum BareAttackCommand {
            #[allow(dead_code)]
            Start,
            Stop {
                agents: Vec<u32>,
            },
        }
        #[derive(Serialize)]
        enum BareByzantineCommand {
            Start { strategy: cotrack_core::config::Strategy, magnitude: f64, pull_ticks: u32 },
        }
        let measurement = Measurement::Toa { emitted_s: 1.5, arrival_s: 1.5 + 1.25e-7 };
        let typed = MeasurementMsg { agent: AgentId(300), tick: Tick(70_000), measurement, injections_expected: 2 };
        let bare = BareMeasurement { agent: 300, tick: 70_000, measurement, injections_expected: 2 };
        assert_eq!(encode("r", &typed).expect("encodes"), encode("r", &bare).expect("encodes"));
        let typed = AttackCommand::Stop { agents: vec![AgentId(5), AgentId(17)] };
        let bare = BareAttackCommand::Stop { agents: vec![5, 17] };
        assert_eq!(encode("r", &typed).expect("encodes"), encode("r", &bare).expect("encodes"));
        let lie = cotrack_core::config::Lie::default();
        let typed = ByzantineCommand::Start(lie);
        let bare = BareByzantineCommand::Start {
            strategy: lie.strategy,
            magnitude: lie.magnitude,
            pull_ticks: lie.pull_ticks,
        };
        assert_eq!(encode("r", &typed).expect("encodes"), encode("r", &bare).expect("encodes"));
    }
}
