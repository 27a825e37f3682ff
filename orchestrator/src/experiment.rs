//! Monte Carlo over seeds: every resolved run of a scenario on the same draw per seed, in
//! parallel over seeds, with a progress bar. Results stay in seed order, so the output files
//! do not depend on how the work was scheduled.

use crate::inputs::RecordedInputs;
use crate::scenario::{Algorithm, ResolvedRun};
use anyhow::{Context, Result};
use cotrack_core::ckf;
use cotrack_core::metrics::{self, Detection};
use cotrack_core::ncv::State;
use cotrack_core::sim::{self, Delivery};
use cotrack_core::world::World;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

/// One estimator's output at one (tick, agent); the CKF has a single row per tick (`agent: None`).
#[derive(Clone, Debug, PartialEq)]
pub struct TickRow {
    pub tick: u32,
    pub agent: Option<u32>,
    pub estimate: [f64; 6],
    pub err_pos: f64,
    pub err_full: f64,
    pub statistic: Option<f64>,
    pub threshold: Option<f64>,
    pub flagged: bool,
    pub attacked: bool,
}

/// The network a seed drew, for the figures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NetworkView {
    pub seed: u64,
    pub positions: Vec<[f64; 3]>,
    pub adjacency: Vec<Vec<u8>>,
    pub attacked_agents: Vec<u32>,
}

/// One run on one seed.
#[derive(Clone, Debug)]
pub struct SeedResult {
    pub seed: u64,
    pub rows: Vec<TickRow>,
    pub msee_pos: f64,
    pub msee_full: f64,
    pub detection: Option<Detection>,
    pub network: NetworkView,
}

/// All seeds of one resolved run.
#[derive(Clone, Debug)]
pub struct RunResults {
    pub run: ResolvedRun,
    pub seeds: Vec<SeedResult>,
}

fn world_for(run: &ResolvedRun, seed: u64, recorded: Option<&RecordedInputs>) -> Result<World> {
    match recorded {
        Some(r) => {
            r.world.check_runnable(&run.config).with_context(|| format!("{}: recorded inputs", run.label))?;
            Ok(r.world.clone())
        }
        None => World::draw(&run.config, seed).with_context(|| format!("{}: seed {seed}", run.label)),
    }
}

fn network_view(world: &World) -> NetworkView {
    let ticks = world.ticks() as u32;
    NetworkView {
        seed: world.seed,
        positions: world.positions.iter().map(|p| [p.x, p.y, p.z]).collect(),
        adjacency: world.graph.adjacency(),
        attacked_agents: (0..world.agents()).filter(|&i| (1..=ticks).any(|k| world.attacked(i, k))).map(|i| i as u32).collect(),
    }
}

/// Runs one resolved run on one seed.
pub fn run_seed(run: &ResolvedRun, seed: u64, recorded: Option<&RecordedInputs>) -> Result<SeedResult> {
    let world = world_for(run, seed, recorded)?;
    let ticks = world.ticks();
    let n = world.agents();
    let attacked: Vec<Vec<bool>> = (1..=ticks as u32).map(|k| (0..n).map(|i| world.attacked(i, k)).collect()).collect();
    let mut rows = Vec::new();
    let (msee_pos, msee_full, detection) = match run.algorithm {
        Algorithm::Ckf => {
            let ranges: Vec<Vec<Option<f64>>> = world
                .measurements
                .iter()
                .map(|tick| tick.iter().map(|m| m.range(run.config.signal_speed)).collect())
                .collect();
            let estimates = ckf::run_ckf(&run.config, &world.positions, &world.initial_estimates, &ranges);
            for (k, x) in estimates.iter().enumerate() {
                let (err_pos, err_full) = metrics::squared_errors(x, &world.truth[k + 1]);
                rows.push(TickRow {
                    tick: k as u32 + 1,
                    agent: None,
                    estimate: (*x).into(),
                    err_pos,
                    err_full,
                    statistic: None,
                    threshold: None,
                    flagged: false,
                    attacked: false,
                });
            }
            let per_tick: Vec<Vec<State>> = estimates.iter().map(|x| vec![*x]).collect();
            let (p, f) = metrics::average_msee(&per_tick, &world.truth);
            (p, f, None)
        }
        Algorithm::Alg1 | Algorithm::Alg2 => {
            let algorithm = if run.algorithm == Algorithm::Alg1 { sim::Algorithm::Alg1 } else { sim::Algorithm::Alg2 };
            let output = sim::run_consensus(&world, &run.config, algorithm, Delivery::Fifo)
                .with_context(|| format!("{}: seed {seed}", run.label))?;
            let mut flagged = Vec::with_capacity(ticks);
            let mut estimates = Vec::with_capacity(ticks);
            for (k, reports) in output.reports.iter().enumerate() {
                flagged.push(reports.iter().map(|r| r.flagged).collect::<Vec<_>>());
                estimates.push(reports.iter().map(|r| r.estimate).collect::<Vec<_>>());
                for r in reports {
                    let (err_pos, err_full) = metrics::squared_errors(&r.estimate, &world.truth[k + 1]);
                    rows.push(TickRow {
                        tick: r.tick.0,
                        agent: Some(r.agent.0),
                        estimate: r.estimate.into(),
                        err_pos,
                        err_full,
                        statistic: r.statistic,
                        threshold: Some(r.threshold),
                        flagged: r.flagged,
                        attacked: attacked[k][r.agent.index()],
                    });
                }
            }
            let (p, f) = metrics::average_msee(&estimates, &world.truth);
            let detection = algorithm.detects().then(|| metrics::detection(&flagged, &attacked, run.config.warmup));
            (p, f, detection)
        }
    };
    Ok(SeedResult { seed: world.seed, rows, msee_pos, msee_full, detection, network: network_view(&world) })
}

/// Every run on every seed, seeds in parallel.
pub fn run_all(runs: &[ResolvedRun], seeds: &[u64], recorded: Option<&RecordedInputs>, quiet: bool) -> Result<Vec<RunResults>> {
    let total = (runs.len() * seeds.len()) as u64;
    let progress = if quiet { ProgressBar::hidden() } else { ProgressBar::new(total) };
    progress.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs x seeds, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let per_seed: Vec<Result<Vec<SeedResult>>> = seeds
        .par_iter()
        .map(|&seed| {
            runs.iter()
                .map(|run| {
                    let result = run_seed(run, seed, recorded);
                    progress.inc(1);
                    result
                })
                .collect()
        })
        .collect();
    progress.finish_and_clear();
    let mut results: Vec<RunResults> = runs.iter().map(|run| RunResults { run: run.clone(), seeds: Vec::new() }).collect();
    for seed_results in per_seed {
        for (slot, result) in results.iter_mut().zip(seed_results?) {
            slot.seeds.push(result);
        }
    }
    Ok(results)
}
