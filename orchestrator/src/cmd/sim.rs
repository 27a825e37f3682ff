//! `cotrack sim`: a scenario (TOML, or a recorded-inputs JSON file) over one or more seeds.

use crate::args::ScenarioArgs;
use anyhow::{Context, Result};
use clap::Args;
use cotrack_experiment::plan::{self, Plan};
use cotrack_experiment::runs;
use std::path::PathBuf;

const SIM_HELP: &str = "Scenario keys (top level of a scenario file, or --set KEY=VALUE): agents, p, dt, ticks, rounds, eps, xi, b_w, b_v, beta, lambda_rho, rho0, row_norm, step (inv_lmax|one), rho_mode (forget|paper), statistic (rms|norm), f_mode (distributed|exact), diameter_bound, sigma_w, sigma_r, x0_sigma, box, target_start, target_velocity, signal_speed, seed, outlier_prob, outlier_sigma, velocity_jump, velocity_jump_tick, warmup, false_alarm, cusum_drift, cusum_threshold (the dkf's NIS test and CUSUM), compensate (the dkf uses a flagged range less its learnt bias), dkf_weights (metropolis|eps: the dkf's round weights), resilient_f (W-MSR's F; 0 = plain consensus), exclude_suspects (with W-MSR, the tick's suspects left out of its rounds), profile (stable|literal), and attack.victims, attack.victim_ids, attack.levels, attack.assign_levels, attack.shape (bias|ramp|random|stealthy), attack.direction (common|per_episode|[x,y,z]), attack.onset, attack.until, attack.ramp_ticks, attack.bursts, attack.burst_length, attack.burst_window, the compromised agents byzantine.count, byzantine.ids, byzantine.onset, byzantine.strategy (offset|noise|pull|hull|equivocate), byzantine.magnitude, byzantine.pull_ticks, and the network's seeded faults faults.seed, faults.loss, faults.loss_startup, faults.loss_ranges, faults.loss_consensus, faults.delay, faults.delay_ms, faults.reorder, faults.silent ([{agent, ticks = [first, last]}]), faults.partitions ([{agents = [ids], ticks = [first, last]}]), faults.outages ([{ticks = [first, last], agents = [ids]}]: nothing reaches those agents, every agent without agents). docs/src/scenarios.md says what each means.";

#[derive(Args)]
#[command(after_help = SIM_HELP)]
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
    /// No progress bar and no table.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: SimArgs) -> Result<()> {
    let plan: Plan = args.scenario.plan(&[])?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(&plan.name));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    if !args.quiet {
        eprintln!("{}: {} run(s) x {} seed(s) -> {}", plan.name, plan.runs.len(), plan.seeds.len(), out.display());
    }
    if let Some(file) = &args.record_inputs {
        plan::record_inputs(file, &plan)?;
    }
    let results = runs::run_all(&plan.runs, &plan.seeds, plan.recorded.as_ref(), args.quiet)?;
    let figures = plan::write_results(
        &out,
        &plan,
        &results,
        if args.no_plots { None } else { Some(args.plot_seed.unwrap_or(plan.seeds[0])) },
    )?;
    for warning in plan::robustness_warnings(&results) {
        eprintln!("warning: {warning}");
    }
    if !args.quiet {
        print!("{}", plan::table(&plan, &results));
        println!("results: {}", out.display());
        for f in figures {
            println!("figure:  {}", f.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotrack_core::config::{AttackConfig, Config};

    #[test]
    fn help_lists_every_key() {
        for key in Config::KEYS.iter().filter(|k| !["attack", "faults", "byzantine"].contains(*k)) {
            assert!(SIM_HELP.contains(&format!(" {key}")), "--help does not list `{key}`");
        }
        for key in AttackConfig::KEYS {
            assert!(SIM_HELP.contains(&format!("attack.{key}")), "--help does not list `attack.{key}`");
        }
        for key in cotrack_core::config::ByzantineConfig::KEYS {
            assert!(SIM_HELP.contains(&format!("byzantine.{key}")), "--help does not list `byzantine.{key}`");
        }
        for key in cotrack_core::faults::FaultConfig::KEYS {
            assert!(SIM_HELP.contains(&format!("faults.{key}")), "--help does not list `faults.{key}`");
        }
    }
}
