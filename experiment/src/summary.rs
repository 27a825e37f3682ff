//! `summary.json`, typed: what every run of a results directory measured over its seeds. The
//! simulator and the runtime's collector write it through [`SummaryFile::of`]; `report`, the
//! runtime's tests and anyone else read it back with [`read`].

use crate::runs::{LinkCounts, RunResults, SeedResult};
use anyhow::{Context, Result};
use cotrack_core::algorithm::Algorithm;
use cotrack_core::config::{Config, Profile};
use cotrack_core::metrics::{Detection, Summary};
use cotrack_core::node::GapCause;
use cotrack_core::robustness::Robustness;
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryFile {
    pub scenario: String,
    pub description: String,
    pub profile: Profile,
    pub seeds: Vec<u64>,
    /// By run label (`variant/run`, or `run`).
    pub runs: BTreeMap<String, RunSummary>,
}

/// One run over the seeds. A detection key is absent for a run that does not detect and
/// `null` where it has no sample (no attacked pair, say).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub algorithm: Algorithm,
    pub variant: Option<String>,
    pub profile: Profile,
    pub msee_pos: Option<Summary>,
    pub msee_full: Option<Summary>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub tpr: Option<Option<Summary>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub fpr: Option<Option<Summary>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub fpr_after_warmup: Option<Option<Summary>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub delay_mean: Option<Option<Summary>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub delay_max: Option<Option<Summary>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub episodes: Option<Option<Summary>>,
    #[serde(default, skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub episodes_missed: Option<Option<Summary>>,
    /// Per seed, the agents flagged at least once (detecting runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flagged_agents: Option<Vec<Vec<u32>>>,
    /// Per seed (distributed runs where an agent died).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_agents: Option<Vec<Vec<DeadAgent>>>,
    /// Per seed, every run of ticks an agent went on without and why (where there were any).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gaps: Option<Vec<Vec<GapRecord>>>,
    /// With `[faults]`: what they did, per agent summed, over the seeds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultSummary>,
    /// A detecting run with outlier-hit ranges (case 3): precision and recall on them, and
    /// the flags on clean pairs, after the warm-up and without the attacked pairs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outliers: Option<OutlierSummary>,
    /// Per seed, the agents attacked at least once (ground truth).
    pub attacked_agents: Vec<Vec<u32>>,
    /// Per seed, the compromised agents (ground truth; with `[byzantine]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub byzantine_agents: Option<Vec<Vec<u32>>>,
    /// Per seed, whether the graph meets W-MSR's condition for the run's F (with
    /// `resilient_f` or liars).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robustness: Option<Vec<Robustness>>,
    /// With liars: the honest agents' suspicions, TPR and FPR over (agent, neighbour, tick)
    /// after the warm-up, and per seed who was suspected by whom.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub suspicion: Option<SuspicionSummary>,
    pub config: Config,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeadAgent {
    pub agent: u32,
    pub last_tick: u32,
}

/// Ticks `first..=last` that `agent` did not report, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GapRecord {
    pub agent: u32,
    pub first: u32,
    pub last: u32,
    pub cause: GapCause,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaultSummary {
    pub lost: Option<Summary>,
    pub delayed: Option<Summary>,
    pub stages_closed_by_deadline: Option<Summary>,
    pub messages_missed: Option<Summary>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutlierSummary {
    pub precision: Option<Summary>,
    pub recall: Option<Summary>,
    pub fpr_clean: Option<Summary>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuspicionSummary {
    pub tpr: Option<Summary>,
    pub fpr: Option<Summary>,
    /// Per seed: `(agent, [suspected by])`.
    pub suspected_by: Vec<Vec<(u32, Vec<u32>)>>,
}

/// A key that is present, even as `null`, is `Some`.
fn present<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<Option<Summary>>, D::Error> {
    Option::<Summary>::deserialize(deserializer).map(Some)
}

impl RunSummary {
    fn of(result: &RunResults) -> RunSummary {
        let over = |f: &dyn Fn(&SeedResult) -> Option<f64>| -> Option<Summary> {
            Summary::of(&result.seeds.iter().filter_map(f).collect::<Vec<_>>())
        };
        let detecting = result.seeds.iter().any(|s| s.detection.is_some());
        let detection =
            |f: fn(&Detection) -> Option<f64>| detecting.then(|| over(&|s| s.detection.as_ref().and_then(f)));
        let links = |f: fn(&LinkCounts) -> u64| over(&|s| s.links.as_ref().map(|l| f(l) as f64));
        RunSummary {
            algorithm: result.run.algorithm,
            variant: result.run.variant.clone(),
            profile: result.run.profile,
            msee_pos: over(&|s| Some(s.msee_pos)),
            msee_full: over(&|s| Some(s.msee_full)),
            tpr: detection(|d| d.tpr),
            fpr: detection(|d| d.fpr),
            fpr_after_warmup: detection(|d| d.fpr_after_warmup),
            delay_mean: detection(|d| d.delay_mean),
            delay_max: detection(|d| d.delay_max.map(f64::from)),
            episodes: detection(|d| Some(d.episodes as f64)),
            episodes_missed: detection(|d| Some(d.episodes_missed as f64)),
            flagged_agents: detecting.then(|| {
                result
                    .seeds
                    .iter()
                    .map(|s| s.detection.as_ref().map(|d| d.flagged_agents.clone()).unwrap_or_default())
                    .collect()
            }),
            dead_agents: result.seeds.iter().any(|s| !s.dead_agents.is_empty()).then(|| {
                result
                    .seeds
                    .iter()
                    .map(|s| s.dead_agents.iter().map(|&(agent, last_tick)| DeadAgent { agent, last_tick }).collect())
                    .collect()
            }),
            gaps: result.seeds.iter().any(|s| !s.gaps.is_empty()).then(|| {
                result
                    .seeds
                    .iter()
                    .map(|s| {
                        s.gaps
                            .iter()
                            .map(|g| GapRecord { agent: g.agent.0, first: g.first.0, last: g.last.0, cause: g.cause })
                            .collect()
                    })
                    .collect()
            }),
            faults: result.seeds.iter().any(|s| s.links.is_some()).then(|| FaultSummary {
                lost: links(|l| l.lost),
                delayed: links(|l| l.delayed),
                stages_closed_by_deadline: links(|l| l.stages_closed_by_deadline),
                messages_missed: links(|l| l.messages_missed),
            }),
            outliers: result.seeds.iter().any(|s| s.outliers.is_some()).then(|| OutlierSummary {
                precision: over(&|s| s.outliers.as_ref().and_then(|o| o.precision)),
                recall: over(&|s| s.outliers.as_ref().and_then(|o| o.recall)),
                fpr_clean: over(&|s| s.outliers.as_ref().and_then(|o| o.fpr_clean)),
            }),
            attacked_agents: result.seeds.iter().map(|s| s.network.attacked_agents.clone()).collect(),
            byzantine_agents: result
                .seeds
                .iter()
                .any(|s| !s.network.byzantine_agents.is_empty())
                .then(|| result.seeds.iter().map(|s| s.network.byzantine_agents.clone()).collect()),
            robustness: result.seeds.iter().map(|s| s.robustness.clone()).collect(),
            suspicion: result.seeds.iter().any(|s| !s.network.byzantine_agents.is_empty()).then(|| SuspicionSummary {
                tpr: over(&|s| s.suspicion.as_ref().and_then(|x| x.tpr)),
                fpr: over(&|s| s.suspicion.as_ref().and_then(|x| x.fpr)),
                suspected_by: result
                    .seeds
                    .iter()
                    .map(|s| s.suspicion.as_ref().map(|x| x.suspected_by.clone()).unwrap_or_default())
                    .collect(),
            }),
            config: result.run.config.clone(),
        }
    }
}

impl SummaryFile {
    pub fn of(scenario: &str, description: &str, results: &[RunResults]) -> SummaryFile {
        SummaryFile {
            scenario: scenario.to_string(),
            description: description.to_string(),
            profile: results.first().map_or(Profile::Stable, |r| r.run.profile),
            seeds: results.first().map(|r| r.seeds.iter().map(|s| s.seed).collect()).unwrap_or_default(),
            runs: results.iter().map(|r| (r.run.label.clone(), RunSummary::of(r))).collect(),
        }
    }

    /// The run labelled `label`, or an error that lists the labels there are.
    pub fn run(&self, label: &str) -> Result<&RunSummary> {
        self.runs.get(label).with_context(|| {
            format!(
                "summary of {} has no run `{label}`; it has {}",
                self.scenario,
                self.runs.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })
    }

    /// Writes `dir/summary.json`, keys in alphabetical order as before the file was typed.
    pub fn write(&self, dir: &Path) -> Result<()> {
        crate::output::write_json(&dir.join("summary.json"), &serde_json::to_value(self)?)
    }
}

/// Reads `dir/summary.json`.
pub fn read(dir: &Path) -> Result<SummaryFile> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    // serde_json's message names the field and the line.
    serde_json::from_str(&text).with_context(|| format!("{} is not a cotrack summary", path.display()))
}
