//! The run's telemetry: one JSON message per tick on `cotrack/<run>/telemetry`, published by
//! the collector of a network that stays up, for any zenoh client (the dashboard of
//! `cotrack watch`, a notebook). JSON, not the postcard of the runtime's own messages, so that
//! a reader needs no cotrack code; docs/src/watching.md gives the schema with an example.
//!
//! Ground truth (`truth`, `attacked`, `lying`) is marked as such: it comes from the target-sim,
//! the attacker's log and the compromised agents' own reports, never from an honest agent.

use serde::{Deserialize, Serialize};

/// Bumped when a field changes meaning or goes away (new fields may appear without it).
pub const SCHEMA: u32 = 1;

/// One tick of the run, as the collector saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// The telemetry format's version (1).
    pub schema: u32,
    /// The run id.
    pub run: String,
    /// `alg1`, `alg2` or `dkf`.
    pub algorithm: String,
    /// The tick.
    pub tick: u32,
    /// Seconds of simulated time: `tick * dt`.
    pub time_s: f64,
    /// The true target state [x, y, z, vx, vy, vz] (ground truth, from the target-sim), if its
    /// log of the tick has come in.
    pub truth: Option<[f64; 6]>,
    /// Every agent of the deployment, in id order, whether or not it reported this tick.
    pub agents: Vec<AgentTelemetry>,
    /// Graph edges (i < j), the same every tick.
    pub edges: Vec<[u32; 2]>,
    /// Agents present (their liveliness token is up).
    pub alive: Vec<u32>,
    /// Agents under false data injection this tick (ground truth, from the attacker's log).
    pub attacked: Vec<u32>,
    /// Agents that flagged their own measurement this tick.
    pub flagged: Vec<u32>,
    /// Agents some honest neighbour suspected this tick.
    pub suspected: Vec<u32>,
    /// Agents that lied this tick (ground truth, from their own reports).
    pub byzantine: Vec<u32>,
    /// Mean over agents of each one's running mean squared position error since it started, m².
    pub running_msee_pos: Option<f64>,
    /// Messages dropped so far: malformed or rejected inputs at the agents and the collector.
    pub dropped_messages: u64,
    /// The latest tick the target-sim has started: far ahead of `tick`, the agents cannot keep
    /// up with dt. (Added to schema 1 without a bump: absent in older messages.)
    #[serde(default)]
    pub network_tick: u32,
    /// False when the run's ranges come from sensors outside the project: there is no truth,
    /// no error and no MSEE, only estimates, flags and suspicion. (Added to schema 1 without a
    /// bump: absent, it is true.)
    #[serde(default = "yes")]
    pub ground_truth: bool,
}

fn yes() -> bool {
    true
}

/// One agent at one tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentTelemetry {
    /// The agent's id.
    pub id: u32,
    /// Where the agent sits, metres.
    pub position: [f64; 3],
    /// Whether it reported this tick (the fields below are `null` / false if not).
    pub reported: bool,
    /// Its estimate of the target [x, y, z, vx, vy, vz].
    pub estimate: Option<[f64; 6]>,
    /// Position error |estimate - truth|, metres (needs the truth).
    pub error_m: Option<f64>,
    /// Its detector's statistic and threshold (alg2: innovation norm against the dynamic
    /// threshold; dkf: NIS against the chi-square quantile), `null` without detection.
    pub statistic: Option<f64>,
    /// The threshold its statistic was tested against.
    pub threshold: Option<f64>,
    /// It flagged its own measurement.
    pub flagged: bool,
    /// It was under false data injection (ground truth).
    pub attacked: bool,
    /// It lied this tick (ground truth).
    pub lying: bool,
    /// Neighbours it suspected this tick.
    pub suspects: Vec<u32>,
    /// Inputs it dropped so far.
    pub dropped: u64,
    /// The covariance of its estimate, 6 x 6 row by row (the dkf's; absent for the others).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<Vec<f64>>,
}

impl Telemetry {
    /// As one line of JSON.
    pub fn to_json(&self) -> String {
        // Only finite floats or null reach here (serde_json writes NaN as null), so this holds.
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}

/// The edges (i < j) of an adjacency matrix.
pub fn edges(adjacency: &[Vec<u8>]) -> Vec<[u32; 2]> {
    let mut all = Vec::new();
    for (i, row) in adjacency.iter().enumerate() {
        for (j, &a) in row.iter().enumerate().skip(i + 1) {
            if a != 0 {
                all.push([i as u32, j as u32]);
            }
        }
    }
    all
}
