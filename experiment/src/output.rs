//! The result files of a run directory: `summary.json` (metrics over seeds), `ticks.csv` (every
//! estimate, statistic and flag), `network.json` (the graphs the figures draw). Floats are
//! written so that they read back to the same bits.

use crate::runs::{NetworkView, RunResults, TickRow};
use anyhow::{bail, Context, Result};
use cotrack_core::metrics::Summary;
use serde::Serialize;
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

/// A float as the shortest text that parses back to the same bits; scientific notation where
/// plain digits would be long.
pub fn float(x: f64) -> String {
    if x != 0.0 && x.is_finite() && (x.abs() >= 1e16 || x.abs() < 1e-5) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

fn summary_value(values: &[f64]) -> Value {
    Summary::of(values).map_or(Value::Null, |s| serde_json::to_value(s).unwrap_or(Value::Null))
}

fn to_value<T: Serialize>(value: &T) -> Value {
    serde_json::to_value(value).unwrap_or(Value::Null)
}

pub fn summary(scenario: &str, description: &str, results: &[RunResults]) -> Value {
    let seeds: Vec<u64> = results.first().map(|r| r.seeds.iter().map(|s| s.seed).collect()).unwrap_or_default();
    let profile = results.first().map_or("stable", |r| r.run.profile.name());
    let mut runs = Map::new();
    for result in results {
        let collect = |f: &dyn Fn(&crate::runs::SeedResult) -> Option<f64>| -> Vec<f64> {
            result.seeds.iter().filter_map(f).collect()
        };
        let mut run = Map::new();
        run.insert("algorithm".into(), json!(result.run.algorithm.name()));
        run.insert("variant".into(), json!(result.run.variant));
        run.insert("profile".into(), json!(result.run.profile.name()));
        run.insert("msee_pos".into(), summary_value(&collect(&|s| Some(s.msee_pos))));
        run.insert("msee_full".into(), summary_value(&collect(&|s| Some(s.msee_full))));
        let detecting = result.seeds.iter().any(|s| s.detection.is_some());
        if detecting {
            let d = |f: fn(&cotrack_core::metrics::Detection) -> Option<f64>| collect(&|s| s.detection.as_ref().and_then(f));
            run.insert("tpr".into(), summary_value(&d(|d| d.tpr)));
            run.insert("fpr".into(), summary_value(&d(|d| d.fpr)));
            run.insert("fpr_after_warmup".into(), summary_value(&d(|d| d.fpr_after_warmup)));
            run.insert("delay_mean".into(), summary_value(&d(|d| d.delay_mean)));
            run.insert("delay_max".into(), summary_value(&d(|d| d.delay_max.map(f64::from))));
            run.insert("episodes".into(), summary_value(&d(|d| Some(d.episodes as f64))));
            run.insert("episodes_missed".into(), summary_value(&d(|d| Some(d.episodes_missed as f64))));
            let flagged: Vec<_> = result.seeds.iter().map(|s| s.detection.as_ref().map(|d| d.flagged_agents.clone()).unwrap_or_default()).collect();
            run.insert("flagged_agents".into(), to_value(&flagged));
        }
        if result.seeds.iter().any(|s| !s.dead_agents.is_empty()) {
            let dead: Vec<Vec<Value>> = result
                .seeds
                .iter()
                .map(|s| s.dead_agents.iter().map(|(agent, last)| json!({"agent": agent, "last_tick": last})).collect())
                .collect();
            run.insert("dead_agents".into(), to_value(&dead));
        }
        if result.seeds.iter().any(|s| s.links.is_some()) {
            let l = |f: fn(&crate::runs::LinkCounts) -> u64| summary_value(&collect(&|s| s.links.as_ref().map(|l| f(l) as f64)));
            run.insert(
                "faults".into(),
                json!({
                    "lost": l(|l| l.lost),
                    "delayed": l(|l| l.delayed),
                    "stages_closed_by_deadline": l(|l| l.stages_closed_by_deadline),
                    "messages_missed": l(|l| l.messages_missed),
                }),
            );
        }
        let attacked: Vec<_> = result.seeds.iter().map(|s| s.network.attacked_agents.clone()).collect();
        run.insert("attacked_agents".into(), to_value(&attacked));
        run.insert("config".into(), to_value(&result.run.config));
        runs.insert(result.run.label.clone(), Value::Object(run));
    }
    json!({
        "scenario": scenario,
        "description": description,
        "profile": profile,
        "seeds": seeds,
        "runs": runs,
    })
}

pub const CSV_HEADER: &str =
    "run,seed,tick,agent,x,y,z,vx,vy,vz,err_pos,err_full,statistic,threshold,flagged,attacked";

pub fn write_ticks_csv(path: &Path, results: &[RunResults]) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut out = BufWriter::new(file);
    writeln!(out, "{CSV_HEADER}")?;
    let mut line = String::with_capacity(256);
    for result in results {
        for seed in &result.seeds {
            for row in &seed.rows {
                line.clear();
                let _ = write!(line, "{},{},{},", result.run.label, seed.seed, row.tick);
                if let Some(agent) = row.agent {
                    let _ = write!(line, "{agent}");
                }
                for v in row.estimate.iter().chain([&row.err_pos, &row.err_full]) {
                    line.push(',');
                    line.push_str(&float(*v));
                }
                for v in [row.statistic, row.threshold] {
                    line.push(',');
                    if let Some(v) = v {
                        line.push_str(&float(v));
                    }
                }
                let _ = writeln!(line, ",{},{}", u8::from(row.flagged), u8::from(row.attacked));
                out.write_all(line.as_bytes())?;
            }
        }
    }
    out.flush()?;
    Ok(())
}

/// `ticks.csv` read back: rows by run label, then by seed, in file order.
pub type TickTable = BTreeMap<String, BTreeMap<u64, Vec<TickRow>>>;

pub fn read_ticks_csv(path: &Path) -> Result<(Vec<String>, TickTable)> {
    let file = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = BufReader::new(file).lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    if header.trim() != CSV_HEADER {
        bail!("{}: line 1 is not the ticks.csv header `{CSV_HEADER}`", path.display());
    }
    let mut order = Vec::new();
    let mut table = TickTable::new();
    for (index, line) in lines.enumerate() {
        let line = line?;
        let number = index + 2;
        let cols: Vec<&str> = line.split(',').collect();
        if cols.len() != 16 {
            bail!("{}:{number}: expected 16 columns, found {}", path.display(), cols.len());
        }
        let parse = |i: usize| -> Result<f64> {
            cols[i].parse::<f64>().with_context(|| format!("{}:{number}: column {} is not a number: {:?}", path.display(), i + 1, cols[i]))
        };
        let optional = |i: usize| -> Result<Option<f64>> { if cols[i].is_empty() { Ok(None) } else { parse(i).map(Some) } };
        let int = |i: usize| -> Result<u64> {
            cols[i].parse::<u64>().with_context(|| format!("{}:{number}: column {} is not a whole number: {:?}", path.display(), i + 1, cols[i]))
        };
        let mut estimate = [0.0; 6];
        for (c, slot) in estimate.iter_mut().enumerate() {
            *slot = parse(4 + c)?;
        }
        let row = TickRow {
            tick: int(2)? as u32,
            agent: if cols[3].is_empty() { None } else { Some(int(3)? as u32) },
            estimate,
            err_pos: parse(10)?,
            err_full: parse(11)?,
            statistic: optional(12)?,
            threshold: optional(13)?,
            flagged: int(14)? == 1,
            attacked: int(15)? == 1,
        };
        let run = cols[0].to_string();
        if !table.contains_key(&run) {
            order.push(run.clone());
        }
        table.entry(run).or_default().entry(int(1)?).or_default().push(row);
    }
    Ok((order, table))
}

/// `network.json`: for each variant ("" without variants), the networks by seed.
pub type Networks = BTreeMap<String, BTreeMap<u64, NetworkView>>;

pub fn networks(results: &[RunResults]) -> Networks {
    let mut all = Networks::new();
    for result in results {
        let variant = result.run.variant.clone().unwrap_or_default();
        let entry = all.entry(variant).or_default();
        for seed in &result.seeds {
            entry.entry(seed.seed).or_insert_with(|| seed.network.clone());
        }
    }
    all
}

pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip() {
        for x in [0.1, 1.0 / 3.0, 1e-300, 123456789.123456789, 1e22, -2.5e-7, 0.0, 6.02e23] {
            assert_eq!(float(x).parse::<f64>().expect("number").to_bits(), x.to_bits(), "{x}");
        }
    }
}
