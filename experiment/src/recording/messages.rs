//! The messages of a recording, one struct per channel, serialised as JSON. Floats are written
//! as the shortest text that reads back to the same bits, and a number that has none (an
//! estimate in a gap, a statistic an agent could not compute) is `null`, so that a reader in
//! any language gets the run's values exactly.

use crate::runs::TickRow;
use cotrack_core::node::GapCause;
use serde::{Deserialize, Serialize};

/// What a run's channels are named after: `/<run>/<kind>`.
pub fn topic(run: &str, kind: &str) -> String {
    // A run's label may be `variant/run`; spaces and `=` (sweep variants) would make topics
    // awkward to type in a tool's topic box.
    let clean: String =
        run.chars().map(|c| if c.is_ascii_alphanumeric() || "/-_.".contains(c) { c } else { '_' }).collect();
    format!("/{clean}/{kind}")
}

/// The channel kinds of a run, with the schema name each carries.
pub const SETUP: (&str, &str) = ("setup", "cotrack.Setup");
pub const INPUTS: (&str, &str) = ("inputs", "cotrack.Inputs");
pub const TRUTH: (&str, &str) = ("truth", "cotrack.Truth");
pub const AGENTS: (&str, &str) = ("agents", "cotrack.AgentTicks");
pub const METRICS: (&str, &str) = ("metrics", "cotrack.Metrics");
pub const SCENE: (&str, &str) = ("scene", "foxglove.SceneUpdate");

/// Once per run, at time 0: everything the run is besides its per-tick inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setup {
    /// The scenario's name and description.
    pub scenario: String,
    pub description: String,
    /// The run's label as `ticks.csv` writes it.
    pub run: String,
    pub variant: Option<String>,
    pub algorithm: String,
    pub profile: String,
    pub seed: u64,
    /// Every scenario key of the run, resolved.
    pub config: serde_json::Value,
    /// Metres.
    pub positions: Vec<[f64; 3]>,
    pub adjacency: Vec<Vec<u8>>,
    /// Each agent's estimate before the start-up phase.
    pub x0: Vec<[f64; 6]>,
    /// The target's state at tick 0.
    pub truth_at_start: [f64; 6],
    /// The compromised agents (ground truth).
    pub liars: Vec<u32>,
}

/// A tick's inputs as the agents take them: what a replay runs from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    pub tick: u32,
    /// Each agent's range in metres, `null` where its measurement was not a number.
    pub ranges: Vec<Option<f64>>,
    /// `[n][deg_i]`: what was added to each agent's row-normalised measurement rows, metres, in
    /// ascending neighbour order (zeros without an attack); in a dkf run, which observes its
    /// range, `[n][1]`: the metres added to each agent's range.
    pub injection: Vec<Vec<f64>>,
    /// Agents under attack this tick (ground truth, never shown to an agent).
    pub attacked: Vec<u32>,
    /// Agents whose range carries an outlier this tick (ground truth).
    pub outliers: Vec<u32>,
}

/// A point for tools that plot fields by name.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Xyz {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// The target's true state at a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub tick: u32,
    /// `[x, y, z, vx, vy, vz]`.
    pub state: [f64; 6],
    pub position: Xyz,
    pub velocity: Xyz,
}

/// One agent's tick, the same fields as a row of `ticks.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentRow {
    /// `null` for the centralised filter's single row.
    pub agent: Option<u32>,
    /// `null` in a gap.
    pub estimate: Option<[f64; 6]>,
    pub err_pos: Option<f64>,
    pub err_full: Option<f64>,
    pub statistic: Option<f64>,
    pub threshold: Option<f64>,
    pub flagged: bool,
    pub attacked: bool,
    pub byzantine: bool,
    pub suspects: Vec<u32>,
    pub reacquired: bool,
    /// Why the agent has no estimate: `outage`, `no_measurement`, `behind`, `rejoined`.
    pub gap: Option<String>,
    /// The dkf's covariance of `estimate`, 6 x 6 row by row over [x, y, z, vx, vy, vz] (m², m²/s,
    /// m²/s²); `null` for the algorithms that keep none.
    #[serde(default)]
    pub covariance: Option<Vec<f64>>,
}

impl AgentRow {
    /// The row of `ticks.csv` as a recording writes it: what has no number is `None`.
    pub fn of(row: &TickRow) -> AgentRow {
        let finite = |x: f64| x.is_finite().then_some(x);
        AgentRow {
            agent: row.agent,
            estimate: row.gap.is_none().then_some(row.estimate),
            err_pos: finite(row.err_pos),
            err_full: finite(row.err_full),
            statistic: row.statistic,
            threshold: row.threshold,
            flagged: row.flagged,
            attacked: row.attacked,
            byzantine: row.byzantine,
            suspects: row.suspects.clone(),
            reacquired: row.reacquired,
            gap: row.gap.map(|g| g.name().to_string()),
            covariance: row
                .covariance
                .as_deref()
                .map(|p| cotrack_core::information::unpack(p).transpose().as_slice().to_vec()),
        }
    }

    /// The row of `ticks.csv` it was written from (`NaN` where it has no number).
    pub fn to_tick_row(&self, tick: u32) -> TickRow {
        TickRow {
            tick,
            agent: self.agent,
            estimate: self.estimate.unwrap_or([f64::NAN; 6]),
            err_pos: self.err_pos.unwrap_or(f64::NAN),
            err_full: self.err_full.unwrap_or(f64::NAN),
            statistic: self.statistic,
            threshold: self.threshold,
            flagged: self.flagged,
            attacked: self.attacked,
            byzantine: self.byzantine,
            suspects: self.suspects.clone(),
            reacquired: self.reacquired,
            gap: self.gap.as_deref().and_then(GapCause::parse),
            covariance: self
                .covariance
                .as_ref()
                .filter(|c| c.len() == 36)
                .map(|c| Box::new(cotrack_core::information::pack(&nalgebra::Matrix6::from_row_slice(c)))),
        }
    }
}

/// Every agent's tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentTicks {
    pub tick: u32,
    pub agents: Vec<AgentRow>,
}

/// What a plot of the run shows over time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub tick: u32,
    /// The MSEE over ticks 1..=tick (honest agents' reports), m²: at the last tick, the run's.
    pub msee_pos: Option<f64>,
    pub msee_full: Option<f64>,
    /// This tick's mean squared position error, m².
    pub err_pos_mean: Option<f64>,
    /// Agents flagged, attacked (ground truth) and suspected by a neighbour this tick.
    pub flagged: u32,
    pub attacked: u32,
    pub suspected: u32,
}
