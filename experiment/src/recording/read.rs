//! Reading a recording back, every message parsed and checked as it is read.

use super::messages::{AgentTicks, Inputs, Metrics, Setup, Truth};
use anyhow::{bail, Context, Result};
use std::path::Path;

/// A run as a recording gives it back.
#[derive(Clone, Debug, Default)]
pub struct RecordedRun {
    pub setup: Option<Setup>,
    pub inputs: Vec<Inputs>,
    pub truth: Vec<Truth>,
    pub agents: Vec<AgentTicks>,
    pub metrics: Vec<Metrics>,
    /// The run's wire (`--record-wire`), in log-time order.
    pub wire: Vec<super::wire::RecordedWire>,
}

/// A recording read back: its runs in the order they were written.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    pub runs: Vec<(String, RecordedRun)>,
}

fn parse<T: serde::de::DeserializeOwned>(data: &[u8], topic: &str, time: u64) -> Result<T> {
    serde_json::from_slice(data).with_context(|| format!("the message on {topic} at {time} ns does not parse"))
}

/// Reads a recording; a message that does not parse, or a file that is not MCAP, is an error
/// that names it.
pub fn read(path: &Path) -> Result<Recording> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    read_bytes(&bytes).with_context(|| format!("in recording {}", path.display()))
}

pub fn read_bytes(bytes: &[u8]) -> Result<Recording> {
    let mut recording = Recording::default();
    let stream = mcap::MessageStream::new(bytes).context("not an MCAP file")?;
    for message in stream {
        let message = message.context("the MCAP file is damaged")?;
        let channel = &message.channel;
        let Some(run) = channel.metadata.get("run") else { continue };
        let index = match recording.runs.iter().position(|(name, _)| name == run) {
            Some(index) => index,
            None => {
                recording.runs.push((run.clone(), RecordedRun::default()));
                recording.runs.len() - 1
            }
        };
        let entry = &mut recording.runs[index].1;
        let (topic, time, data) = (channel.topic.as_str(), message.log_time, &message.data[..]);
        if let (Some(run_id), Some(key)) = (channel.metadata.get("run_id"), channel.metadata.get("key")) {
            let Some(name) = key.strip_prefix(&format!("cotrack/{run_id}/")) else {
                bail!("{topic}: key {key} is not of run {run_id}");
            };
            entry.wire.push(super::wire::RecordedWire {
                name: name.to_string(),
                run_id: run_id.clone(),
                nanos: time,
                bytes: data.to_vec(),
            });
            continue;
        }
        let schema = channel.schema.as_ref().map_or("", |s| s.name.as_str());
        match schema {
            "cotrack.Setup" => {
                if entry.setup.is_some() {
                    bail!("{topic}: a second setup message at {time} ns");
                }
                entry.setup = Some(parse(data, topic, time)?);
            }
            "cotrack.Inputs" => entry.inputs.push(parse(data, topic, time)?),
            "cotrack.Truth" => entry.truth.push(parse(data, topic, time)?),
            "cotrack.AgentTicks" => entry.agents.push(parse(data, topic, time)?),
            "cotrack.Metrics" => entry.metrics.push(parse(data, topic, time)?),
            _ => {}
        }
    }
    for (_, run) in &mut recording.runs {
        run.wire.sort_by_key(|w| w.nanos);
    }
    if recording.runs.is_empty() {
        bail!("it holds no cotrack run (no channel with a `run` in its metadata)");
    }
    Ok(recording)
}
