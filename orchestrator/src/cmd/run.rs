//! `cotrack run`: a scenario as a real distributed system on loopback, one process per agent
//! (or per `--agents-per-process` agents),
//! lockstep, once per consensus run; the same result files as `cotrack sim`.

use crate::args::{HostingArgs, ScenarioArgs, SecurityArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use cotrack_experiment::plan;
use cotrack_runtime::lockstep::{self, NetworkOptions};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Results directory (default: results/<scenario name>-run).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// How long a consensus stage waits for a live neighbour that stays silent [default: 2000,
    /// far above a round's milliseconds, so that a loaded machine never closes a stage early
    /// and changes the numbers].
    #[arg(long)]
    pub round_timeout_ms: Option<u64>,
    /// Give up on a network run after this long.
    #[arg(long, default_value_t = 900)]
    pub timeout_s: u64,
    #[arg(long)]
    pub no_plots: bool,
    /// Also write every run as an MCAP recording: Foxglove opens it, `cotrack replay` runs it
    /// again to the same ticks.csv.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Also record every message on the run's keys, raw, as a recorder with read access to
    /// them all receives it (its own credential and access-control row); needs --record.
    #[arg(long, requires = "record")]
    pub record_wire: bool,
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub security: SecurityArgs,
    #[command(flatten)]
    pub hosting: HostingArgs,
}

pub fn run(args: RunArgs) -> Result<()> {
    let plan = args.scenario.plan(&[])?;
    crate::args::refuse_external(&plan, "cotrack run")?;
    if plan.recorded.is_some() {
        bail!(
            "{}: cotrack run draws its world from the seed; replay recorded inputs with cotrack sim",
            args.scenario.scenario.display()
        );
    }
    if plan.seeds.len() > 1 {
        bail!("--seeds: cotrack run runs one seed (--seed N); cotrack sim runs many");
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("{}-run", plan.name)));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let runtime = cotrack_net::runtime()?;
    let round_timeout_ms = args.round_timeout_ms.unwrap_or(cotrack_net::deployment::LOCKSTEP_ROUND_TIMEOUT_MS);
    let options = NetworkOptions {
        round_timeout_ms,
        timeout: Duration::from_secs(args.timeout_s),
        quiet: args.quiet,
        security: args.security.security(),
        extra: &[],
        hosting: args.hosting.hosting(),
        routers: 1,
        record_wire: args.record_wire,
    };
    let (results, mut runs) = runtime.block_on(lockstep::run_plan(&plan, &out, options))?;
    let runtime_info: serde_json::Map<String, serde_json::Value> = runs
        .iter()
        .map(|r| {
            let ticks = plan.runs.iter().find(|p| p.label == r.label).map_or(0, |p| p.config.ticks);
            (r.label.clone(), lockstep::runtime_entry(r, ticks))
        })
        .collect();
    cotrack_experiment::output::write_json(&out.join("runtime.json"), &runtime_info)?;
    let figures = plan::write_results(&out, &plan, &results, if args.no_plots { None } else { Some(plan.seeds[0]) })?;
    let recorded = match &args.record {
        Some(file) => {
            let wire = runs.iter_mut().filter_map(|r| Some((r.label.clone(), r.wire.take()?))).collect();
            Some(cotrack_experiment::recording::record_plan(file, &plan, &results, plan.seeds[0], &wire)?)
        }
        None => None,
    };
    for warning in plan::robustness_warnings(&results) {
        eprintln!("warning: {warning}");
    }
    if !args.quiet {
        print!("{}", plan::table(&plan, &results));
        if let Some(written) = &recorded {
            println!("{}", crate::cmd::replay::describe(written));
        }
        for r in &runs {
            let dead = if r.dead.is_empty() {
                String::new()
            } else {
                format!(", agents gone (agent, last tick): {:?}", r.dead)
            };
            println!("{}: {} processes, {:.1} s{dead}", r.label, r.processes.unwrap_or_default(), r.wall_s);
        }
        println!("results: {}", out.display());
        for f in figures {
            println!("figure:  {}", f.display());
        }
    }
    Ok(())
}
