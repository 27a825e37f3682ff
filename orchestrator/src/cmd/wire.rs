//! `cotrack wire FILE.mcap`: the wire of a recording (`--record-wire`) decoded, one JSON line
//! per message, or counted per key; a payload that does not decode as its key's type is named
//! and makes the command fail.

use anyhow::{bail, Result};
use clap::Args;
use cotrack_experiment::recording;
use cotrack_net::channels::Channel;
use cotrack_net::keys::Keys;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct WireArgs {
    /// An MCAP recording written with --record-wire.
    pub recording: PathBuf,
    /// Only this run (its label: alg2, dkf, ...).
    #[arg(long)]
    pub run: Option<String>,
    /// Only keys that start with this (below cotrack/<run-id>/): agent/3, report, measurement/.
    #[arg(long)]
    pub key: Option<String>,
    /// Print each run's count of messages per key (JSON) instead of the messages.
    #[arg(long)]
    pub counts: bool,
}

pub fn run(args: WireArgs) -> Result<()> {
    let recorded = recording::read(&args.recording)?;
    let mut out = std::io::stdout().lock();
    let (mut shown, mut bad) = (0u64, Vec::new());
    let mut counts: BTreeMap<&str, BTreeMap<&str, u64>> = BTreeMap::new();
    for (label, run) in &recorded.runs {
        if args.run.as_ref().is_some_and(|r| r != label) || run.wire.is_empty() {
            continue;
        }
        for message in &run.wire {
            if args.key.as_ref().is_some_and(|k| !message.name.starts_with(k.as_str())) {
                continue;
            }
            let keys = Keys::new(&message.run_id)?;
            let key = format!("cotrack/{}/{}", message.run_id, message.name);
            let decoded = match Channel::of_key(&keys, &key) {
                Some(channel) => channel.decode(&message.run_id, &message.bytes).map_err(|e| e.to_string()),
                None => Err("not a key of the run's protocol".to_string()),
            };
            *counts.entry(label).or_default().entry(&message.name).or_default() += 1;
            shown += 1;
            match decoded {
                Ok(json) if !args.counts => {
                    let line = serde_json::json!({ "run": label, "key": message.name, "t_ns": message.nanos, "message": json });
                    writeln!(out, "{line}")?;
                }
                Ok(_) => {}
                Err(e) => bad.push(format!("{label}: {} at {} ns: {e}", message.name, message.nanos)),
            }
        }
    }
    if args.counts {
        writeln!(out, "{}", serde_json::to_string_pretty(&counts)?)?;
    }
    if shown == 0 {
        bail!("{}: no wire messages (was it recorded with --record-wire?)", args.recording.display());
    }
    if let Some(first) = bad.first() {
        bail!("{} of {shown} messages do not decode; the first: {first}", bad.len());
    }
    Ok(())
}
