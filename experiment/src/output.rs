//! The result files of a run directory besides `summary.json` ([`crate::summary`]):
//! `ticks.csv` (every estimate, statistic and flag) and `network.json` (the graphs the figures
//! draw). Floats are written so that they read back to the same bits.

use crate::runs::{NetworkView, RunResults, TickRow};
use anyhow::{bail, Context, Result};
use cotrack_core::node::GapCause;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

/// A float as the shortest text that parses back to the same bits; scientific notation where
/// plain digits would be long.
pub fn float(x: f64) -> String {
    let mut text = String::new();
    push_float(&mut text, x);
    text
}

/// [`float`], appended to `out`.
pub fn push_float(out: &mut String, x: f64) {
    let _ = if x != 0.0 && x.is_finite() && (x.abs() >= 1e16 || x.abs() < 1e-5) {
        write!(out, "{x:e}")
    } else {
        write!(out, "{x}")
    };
}

/// `reacquired` is 1 where an agent started its track again from its neighbours' ranges; `gap`
/// names why an agent has no estimate at a tick (its numeric fields are then empty): `outage`,
/// `no_measurement`, `behind` or `rejoined`.
pub const CSV_HEADER: &str =
    "run,seed,tick,agent,x,y,z,vx,vy,vz,err_pos,err_full,statistic,threshold,flagged,attacked,byzantine,suspects,reacquired,gap";

const COLUMNS: usize = 20;

pub fn write_ticks_csv(path: &Path, results: &[RunResults]) -> Result<()> {
    use rayon::prelude::*;
    let file = std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut out = BufWriter::new(file);
    writeln!(out, "{CSV_HEADER}")?;
    for result in results {
        for seed in &result.seeds {
            let prefix = format!("{},{},", result.run.label, seed.seed);
            // Formatted in parallel, a batch at a time (the text of a large run's rows would be
            // hundreds of megabytes at once), and written in order.
            for batch in seed.rows.chunks(ROWS_PER_CHUNK * CHUNKS_PER_BATCH) {
                let texts: Vec<String> =
                    batch.par_chunks(ROWS_PER_CHUNK).map(|rows| csv_lines(&prefix, rows)).collect();
                for text in texts {
                    out.write_all(text.as_bytes())?;
                }
            }
        }
    }
    out.flush()?;
    Ok(())
}

const ROWS_PER_CHUNK: usize = 1024;
const CHUNKS_PER_BATCH: usize = 32;

/// The lines of `rows`, each after `prefix` (its run and seed fields).
fn csv_lines(prefix: &str, rows: &[TickRow]) -> String {
    let mut text = String::with_capacity(rows.len() * 200);
    for row in rows {
        text.push_str(prefix);
        let _ = write!(text, "{},", row.tick);
        if let Some(agent) = row.agent {
            let _ = write!(text, "{agent}");
        }
        for v in row.estimate.iter().chain([&row.err_pos, &row.err_full]) {
            text.push(',');
            if row.gap.is_none() {
                push_float(&mut text, *v);
            }
        }
        for v in [row.statistic, row.threshold] {
            text.push(',');
            if let Some(v) = v {
                push_float(&mut text, v);
            }
        }
        let _ = write!(text, ",{},{},{},", u8::from(row.flagged), u8::from(row.attacked), u8::from(row.byzantine));
        // Space-separated ids: one CSV field.
        for (n, id) in row.suspects.iter().enumerate() {
            let _ = write!(text, "{}{id}", if n > 0 { " " } else { "" });
        }
        let _ = write!(text, ",{},{}", u8::from(row.reacquired), row.gap.map_or("", GapCause::name));
        text.push('\n');
    }
    text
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
        if cols.len() != COLUMNS {
            bail!("{}:{number}: expected {COLUMNS} columns, found {}", path.display(), cols.len());
        }
        let parse = |i: usize| -> Result<f64> {
            cols[i].parse::<f64>().with_context(|| {
                format!("{}:{number}: column {} is not a number: {:?}", path.display(), i + 1, cols[i])
            })
        };
        let optional = |i: usize| -> Result<Option<f64>> {
            if cols[i].is_empty() {
                Ok(None)
            } else {
                parse(i).map(Some)
            }
        };
        let int = |i: usize| -> Result<u64> {
            cols[i].parse::<u64>().with_context(|| {
                format!("{}:{number}: column {} is not a whole number: {:?}", path.display(), i + 1, cols[i])
            })
        };
        let gap =
            match cols[19] {
                "" => None,
                name => Some(GapCause::parse(name).with_context(|| {
                    format!("{}:{number}: column 20 is not a gap's cause: {name:?}", path.display())
                })?),
            };
        // A gap's numbers are empty: it has no estimate.
        let number_or_gap = |i: usize| -> Result<f64> {
            if gap.is_some() && cols[i].is_empty() {
                Ok(f64::NAN)
            } else {
                parse(i)
            }
        };
        let mut estimate = [0.0; 6];
        for (c, slot) in estimate.iter_mut().enumerate() {
            *slot = number_or_gap(4 + c)?;
        }
        let row = TickRow {
            tick: int(2)? as u32,
            agent: if cols[3].is_empty() { None } else { Some(int(3)? as u32) },
            estimate,
            err_pos: number_or_gap(10)?,
            err_full: number_or_gap(11)?,
            statistic: optional(12)?,
            threshold: optional(13)?,
            flagged: int(14)? == 1,
            attacked: int(15)? == 1,
            byzantine: int(16)? == 1,
            suspects: cols[17]
                .split_whitespace()
                .map(|id| {
                    id.parse::<u32>().with_context(|| {
                        format!("{}:{number}: column 18 is not a list of agent ids: {:?}", path.display(), cols[17])
                    })
                })
                .collect::<Result<_>>()?,
            reacquired: int(18)? == 1,
            gap,
            covariance: None,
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

/// Writes `value` as pretty JSON and a newline, streamed: a 10 000-agent network's file is
/// too large to hold as one string as well.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let context = || format!("cannot write {}", path.display());
    let mut file = BufWriter::new(std::fs::File::create(path).with_context(context)?);
    serde_json::to_writer_pretty(&mut file, value).with_context(context)?;
    file.write_all(b"\n").with_context(context)?;
    file.flush().with_context(context)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip() {
        for x in [0.1, 1.0 / 3.0, 1e-300, 123_456_789.123_456_79, 1e22, -2.5e-7, 0.0, 6.02e23] {
            assert_eq!(float(x).parse::<f64>().expect("number").to_bits(), x.to_bits(), "{x}");
        }
    }
}
