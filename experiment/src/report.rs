//! Redrawing the figures of a results directory from its files alone (`summary.json`,
//! `ticks.csv`, `network.json`), as `cotrack report` and every writer of results do.

use crate::output;
use crate::plots::{self, PlotRun};
use anyhow::{bail, Context, Result};
use cotrack_core::algorithm::Algorithm;
use std::path::{Path, PathBuf};

pub use crate::summary::read as read_summary;

/// The first seed a results directory holds.
pub fn first_seed(dir: &Path) -> Result<u64> {
    read_summary(dir)?.seeds.first().copied().with_context(|| format!("{}/summary.json lists no seeds", dir.display()))
}

/// Draws every figure for `seed` from the files in `dir`.
pub fn draw(dir: &Path, seed: u64) -> Result<Vec<PathBuf>> {
    let summary = read_summary(dir)?;
    let (scenario, runs) = (summary.scenario, summary.runs);
    let (order, table) = output::read_ticks_csv(&dir.join("ticks.csv"))?;
    let networks_path = dir.join("network.json");
    let networks: output::Networks = serde_json::from_str(
        &std::fs::read_to_string(&networks_path).with_context(|| format!("cannot read {}", networks_path.display()))?,
    )
    .with_context(|| format!("{} is not a network file", networks_path.display()))?;
    let mut variants: Vec<String> = Vec::new();
    for label in &order {
        let variant = runs.get(label).and_then(|r| r.variant.clone()).unwrap_or_default();
        if !variants.contains(&variant) {
            variants.push(variant);
        }
    }
    let mut written = Vec::new();
    for variant in &variants {
        let mut plot_runs = Vec::new();
        for label in &order {
            let info = runs.get(label);
            let run_variant = info.and_then(|r| r.variant.as_deref()).unwrap_or("");
            if run_variant != variant {
                continue;
            }
            let algorithm = info
                .map(|r| r.algorithm)
                .with_context(|| format!("{}/summary.json has no run {label}", dir.display()))?;
            let Some(rows) = table.get(label).and_then(|seeds| seeds.get(&seed)) else {
                bail!("{}/ticks.csv has no rows for run {label}, seed {seed}", dir.display());
            };
            plot_runs.push(PlotRun {
                label: label.rsplit('/').next().unwrap_or(label),
                rows: rows.as_slice(),
                detecting: algorithm.detects(),
                is_ckf: algorithm == Algorithm::Ckf,
            });
        }
        let view = networks.get(variant).and_then(|v| v.get(&seed));
        written.extend(plots::draw_all(dir, &scenario, variant, seed, &plot_runs, view)?);
    }
    Ok(written)
}
