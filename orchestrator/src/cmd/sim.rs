//! `cotrack sim`: a scenario (TOML, or a recorded-inputs JSON file) over one or more seeds.

use crate::args::ScenarioArgs;
use anyhow::{Context, Result};
use clap::Args;
use cotrack_experiment::plan::{self, Plan};
use cotrack_experiment::runs;
use std::path::PathBuf;

/// The scenario keys, read from their declarations in the core, so that the list cannot fall
/// behind them.
fn sim_help() -> String {
    format!(
        "Scenario keys (top level of a scenario file, or --set KEY=VALUE), with the names a key takes \
         where it takes one of a set: {}. faults.silent, faults.partitions and faults.outages are lists \
         of tables. docs/src/scenarios.md says what each key means and gives its default.",
        cotrack_core::config::key_listing().join(", ")
    )
}

#[derive(Args)]
#[command(after_help = sim_help())]
pub struct SimArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Results directory (default: results/<scenario name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The seed the figures show (default: the first).
    #[arg(long)]
    pub plot_seed: Option<u64>,
    /// Write numbers only, no figures.
    #[arg(long)]
    pub no_plots: bool,
    /// Also write the first seed's drawn inputs (of the first run) as a recorded-inputs JSON file.
    #[arg(long, value_name = "FILE")]
    pub record_inputs: Option<PathBuf>,
    /// Also write the runs of the figures' seed (every run, each on its own channels) as an MCAP
    /// recording: Foxglove opens it, `cotrack replay` runs it again.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Also write the first seed's measured ranges (noisy, never attacked), per agent and tick, as a sensor's CSV
    /// (`agent,tick,t_s,range_m`) for `examples/sensor.py`, and its truth next to it
    /// (`<FILE stem>.truth.csv`) to score a run fed by them.
    #[arg(long, value_name = "FILE.csv")]
    pub export_ranges: Option<PathBuf>,
    /// No progress bar and no table.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: SimArgs) -> Result<()> {
    let plan: Plan = args.scenario.plan(&[])?;
    crate::args::refuse_external(&plan, "cotrack sim")?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(&plan.name));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    if !args.quiet {
        eprintln!("{}: {} run(s) x {} seed(s) -> {}", plan.name, plan.runs.len(), plan.seeds.len(), out.display());
    }
    if let Some(file) = &args.record_inputs {
        plan::record_inputs(file, &plan)?;
    }
    if let Some(file) = &args.export_ranges {
        plan::export_ranges(file, &truth_beside(file), &plan)?;
    }
    let results = runs::run_all(&plan.runs, &plan.seeds, plan.recorded.as_ref(), args.quiet)?;
    let figures = plan::write_results(
        &out,
        &plan,
        &results,
        if args.no_plots { None } else { Some(args.plot_seed.unwrap_or(plan.seeds[0])) },
    )?;
    let recorded = match &args.record {
        Some(file) => {
            let seed = args.plot_seed.unwrap_or(plan.seeds[0]);
            Some(cotrack_experiment::recording::record_plan(file, &plan, &results, seed, &Default::default())?)
        }
        None => None,
    };
    for warning in plan::robustness_warnings(&results) {
        eprintln!("warning: {warning}");
    }
    if !args.quiet {
        print!("{}", plan::table(&plan, &results));
        println!("results: {}", out.display());
        if let Some(written) = &recorded {
            println!("{}", crate::cmd::replay::describe(written));
        }
        for f in figures {
            println!("figure:  {}", f.display());
        }
    }
    Ok(())
}

/// `ranges.csv` -> `ranges.truth.csv`, beside it.
pub fn truth_beside(file: &std::path::Path) -> PathBuf {
    let stem = file.file_stem().map_or("ranges".into(), |s| s.to_string_lossy().into_owned());
    file.with_file_name(format!("{stem}.truth.csv"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotrack_core::config::{AttackConfig, Config};

    #[test]
    fn help_lists_every_key() {
        let help = sim_help();
        for key in Config::KEYS.iter().filter(|k| !["attack", "faults", "byzantine"].contains(*k)) {
            assert!(help.contains(&format!(" {key}")), "--help does not list `{key}`");
        }
        for key in AttackConfig::KEYS {
            assert!(help.contains(&format!("attack.{key}")), "--help does not list `attack.{key}`");
        }
        for key in cotrack_core::config::ByzantineConfig::KEYS {
            assert!(help.contains(&format!("byzantine.{key}")), "--help does not list `byzantine.{key}`");
        }
        for key in cotrack_core::faults::FaultConfig::KEYS {
            assert!(help.contains(&format!("faults.{key}")), "--help does not list `faults.{key}`");
        }
        assert!(help.contains("statistic (rms|norm)"), "{help}");
    }
}
