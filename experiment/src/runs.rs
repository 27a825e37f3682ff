//! Monte Carlo over seeds: every resolved run of a scenario on the same draw per seed, in
//! parallel over seeds, with a progress bar. Results stay in seed order, so the output files
//! do not depend on how the work was scheduled.

use crate::inputs::RecordedInputs;
pub use crate::network_view::NetworkView;
use crate::scenario::{Algorithm, ResolvedRun};
use anyhow::{Context, Result};
use cotrack_core::byzantine;
use cotrack_core::ckf;
use cotrack_core::metrics::{self, Detection};
use cotrack_core::ncv::State;
use cotrack_core::node::{Gap, GapCause};
use cotrack_core::robustness::Robustness;
use cotrack_core::sim::{self, Delivery};
use cotrack_core::world::World;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Mutex;

/// A graph's neighbour lists and a W-MSR F: what a robustness check is decided for.
type GraphAndF = (Vec<Vec<u32>>, u32);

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
    /// Ground truth: the agent is compromised and lies at this tick.
    pub byzantine: bool,
    /// The neighbours this agent suspected at this tick.
    pub suspects: Vec<u32>,
    /// The agent started its track again from its neighbours' ranges at this tick (after a gap).
    pub reacquired: bool,
    /// A tick the agent went on without, and why: it has no estimate (the row's numbers are
    /// NaN and written empty).
    pub gap: Option<GapCause>,
    /// The dkf's covariance of the estimate, packed (`cotrack_core::information::pack`); not in
    /// ticks.csv, in recordings.
    pub covariance: Option<Box<[f64; cotrack_core::information::PACKED]>>,
}

impl TickRow {
    /// A tick an agent went on without.
    pub fn gap(tick: u32, agent: u32, cause: GapCause, attacked: bool, byzantine: bool) -> TickRow {
        TickRow {
            tick,
            agent: Some(agent),
            estimate: [f64::NAN; 6],
            err_pos: f64::NAN,
            err_full: f64::NAN,
            statistic: None,
            threshold: None,
            flagged: false,
            attacked,
            byzantine,
            suspects: Vec::new(),
            reacquired: false,
            gap: Some(cause),
            covariance: None,
        }
    }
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
    /// Distributed runs only: agents that left before the end, with the last tick they reported.
    pub dead_agents: Vec<(u32, u32)>,
    /// With `[faults]`: what they did, summed over the agents.
    pub links: Option<LinkCounts>,
    /// A detecting run in a world with outlier-hit ranges: how it treats them.
    pub outliers: Option<metrics::FaultDetection>,
    /// With resilient consensus or liars: whether the graph meets W-MSR's condition.
    pub robustness: Option<Robustness>,
    /// How the honest agents' suspicions match the liars (distributed runs).
    pub suspicion: Option<metrics::Suspicion>,
    /// Every run of ticks an agent went on without (an outage, a skip), by agent and tick.
    pub gaps: Vec<Gap>,
}

/// What a faulty network did to one run, summed over its agents.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LinkCounts {
    /// Messages the faults lost (one per message and receiver).
    pub lost: u64,
    pub delayed: u64,
    /// Stages closed by their deadline with a neighbour's message missing.
    pub stages_closed_by_deadline: u64,
    /// Neighbour messages those stages did without.
    pub messages_missed: u64,
}

/// All seeds of one resolved run.
#[derive(Clone, Debug)]
pub struct RunResults {
    pub run: ResolvedRun,
    pub seeds: Vec<SeedResult>,
}

/// The world a run meets on a seed: drawn from it, or the recorded one.
pub fn world_for(run: &ResolvedRun, seed: u64, recorded: Option<&RecordedInputs>) -> Result<World> {
    match recorded {
        Some(r) => {
            r.world.check_runnable(&run.config).with_context(|| format!("{}: recorded inputs", run.label))?;
            Ok(r.world.clone())
        }
        None => World::draw(&run.config, seed).with_context(|| format!("{}: seed {seed}", run.label)),
    }
}

fn neighbour_lists(world: &World) -> Vec<Vec<u32>> {
    (0..world.agents()).map(|i| world.graph.neighbours(i).to_vec()).collect()
}

fn network_view(world: &World) -> NetworkView {
    let ticks = world.ticks() as u32;
    NetworkView {
        seed: world.seed,
        positions: world.positions.iter().map(|p| [p.x, p.y, p.z]).collect(),
        neighbours: neighbour_lists(world),
        attacked_agents: (0..world.agents())
            .filter(|&i| (1..=ticks).any(|k| world.attacked(i, k)))
            .map(|i| i as u32)
            .collect(),
        byzantine_agents: Vec::new(),
    }
}

/// The graph's robustness for the F the run trims (or, without trimming, the liars it has).
fn robustness_of(run: &ResolvedRun, world: &World, liars: usize) -> Option<Robustness> {
    let f = if run.config.resilient_f > 0 { run.config.resilient_f } else { liars as u32 };
    if f == 0 || !run.algorithm.is_distributed() {
        return None;
    }
    // Every run of a seed has the same graph, and the exact check takes a tenth of a second
    // at 20 agents (seconds at 25): decide it once per graph and F.
    static DECIDED: Mutex<BTreeMap<GraphAndF, Robustness>> = Mutex::new(BTreeMap::new());
    let key = (neighbour_lists(world), f);
    if let Some(known) = DECIDED.lock().ok().and_then(|d| d.get(&key).cloned()) {
        return Some(known);
    }
    let decided = Robustness::of(&key.0, f);
    if let Ok(mut d) = DECIDED.lock() {
        d.insert(key, decided.clone());
    }
    Some(decided)
}

/// One agent's report of one tick, from whichever driver ran it.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentTick {
    pub estimate: [f64; 6],
    pub statistic: Option<f64>,
    pub threshold: f64,
    pub flagged: bool,
    /// Neighbours it suspected this tick.
    pub suspects: Vec<u32>,
    pub reacquired: bool,
    /// The dkf's, packed.
    pub covariance: Option<Box<[f64; cotrack_core::information::PACKED]>>,
}

/// Runs one resolved run on one seed.
pub fn run_seed(run: &ResolvedRun, seed: u64, recorded: Option<&RecordedInputs>) -> Result<SeedResult> {
    let world = world_for(run, seed, recorded)?;
    run_on_world(run, &world)
}

/// Ground truth `attacked[k - 1][i]` of a world.
pub fn attacked_grid(world: &World) -> Vec<Vec<bool>> {
    (1..=world.ticks() as u32).map(|k| (0..world.agents()).map(|i| world.attacked(i, k)).collect()).collect()
}

/// Runs one resolved run on a given world, in process.
pub fn run_on_world(run: &ResolvedRun, world: &World) -> Result<SeedResult> {
    run_on_world_attacked(run, world, &attacked_grid(world))
}

/// [`run_on_world`] with the attack's ground truth `attacked[k - 1][i]` given (a replay's, as it
/// was recorded: a recorded injection of zeros says nothing about whether an attack was on).
pub fn run_on_world_attacked(run: &ResolvedRun, world: &World, attacked: &[Vec<bool>]) -> Result<SeedResult> {
    match run.algorithm {
        Algorithm::Ckf => Ok(ckf_result(run, world)),
        Algorithm::Alg1 | Algorithm::Alg2 | Algorithm::Dkf => {
            let output = sim::run_consensus(world, &run.config, run.algorithm, Delivery::Fifo)
                .with_context(|| format!("{}: seed {}", run.label, world.seed))?;
            let reports: Vec<Vec<Option<AgentTick>>> = output
                .reports
                .iter()
                .map(|tick| {
                    tick.iter()
                        .map(|r| {
                            r.as_ref().map(|r| AgentTick {
                                estimate: r.estimate.into(),
                                statistic: r.statistic,
                                threshold: r.threshold,
                                flagged: r.flagged,
                                suspects: r.suspects.iter().map(|a| a.0).collect(),
                                reacquired: r.reacquired,
                                covariance: r.covariance.clone(),
                            })
                        })
                        .collect()
                })
                .collect();
            let mut result = consensus_result(run, world, &reports, &output.gaps, attacked);
            if run.config.faults.any() {
                result.links = Some(LinkCounts {
                    lost: output.faults.iter().map(|f| f.lost).sum(),
                    delayed: output.faults.iter().map(|f| f.delayed).sum(),
                    stages_closed_by_deadline: output.stats.iter().map(|s| s.stages_timed_out).sum(),
                    messages_missed: output.stats.iter().map(|s| s.messages_missed).sum(),
                });
            }
            Ok(result)
        }
    }
}

/// The CKF over the world's measurements (in a distributed run: the logged ones).
pub fn ckf_result(run: &ResolvedRun, world: &World) -> SeedResult {
    let ranges: Vec<Vec<Option<f64>>> =
        world.measurements.iter().map(|tick| tick.iter().map(|m| m.range(run.config.signal_speed)).collect()).collect();
    let estimates = ckf::run_ckf_with_covariance(&run.config, &world.positions, &world.initial_estimates, &ranges);
    let rows = estimates
        .iter()
        .enumerate()
        .map(|(k, (x, p))| {
            let (err_pos, err_full) = metrics::squared_errors(x, &world.truth[k + 1]);
            TickRow {
                tick: k as u32 + 1,
                agent: None,
                estimate: (*x).into(),
                err_pos,
                err_full,
                statistic: None,
                threshold: None,
                flagged: false,
                attacked: false,
                byzantine: false,
                suspects: Vec::new(),
                reacquired: false,
                gap: None,
                covariance: Some(Box::new(cotrack_core::information::pack(p))),
            }
        })
        .collect();
    let per_tick: Vec<Vec<State>> = estimates.iter().map(|(x, _)| vec![*x]).collect();
    let (msee_pos, msee_full) = metrics::average_msee(&per_tick, &world.truth);
    SeedResult {
        seed: world.seed,
        rows,
        msee_pos,
        msee_full,
        detection: None,
        network: network_view(world),
        dead_agents: Vec::new(),
        links: None,
        outliers: None,
        robustness: None,
        suspicion: None,
        gaps: Vec::new(),
    }
}

/// Rows and metrics of a consensus run from its reports, `reports[k - 1][i]` (`None` where an
/// agent did not report: dead or silent in a distributed run, or a tick of one of its `gaps`,
/// which get a row of their own). MSEE is the mean over the reported (agent, tick) pairs: with
/// every report in, eq. 15 of eq. 14. A compromised agent's reports while it lies are written
/// (marked) but left out of the MSEE and the detection rates: they measure the honest agents.
pub fn consensus_result(
    run: &ResolvedRun,
    world: &World,
    reports: &[Vec<Option<AgentTick>>],
    gaps: &[Gap],
    attacked: &[Vec<bool>],
) -> SeedResult {
    let liars = byzantine::members(&run.config.byzantine, world.seed, world.agents() as u32);
    let lying = |i: usize, tick: usize| tick as u32 >= run.config.byzantine.onset && liars.contains(&(i as u32));
    let mut rows = Vec::new();
    let mut flagged: Vec<Vec<Option<bool>>> = Vec::with_capacity(reports.len());
    let (mut sum_pos, mut sum_full, mut count) = (0.0, 0.0, 0usize);
    for (k, tick) in reports.iter().enumerate() {
        flagged.push(
            tick.iter().enumerate().map(|(i, r)| r.as_ref().filter(|_| !lying(i, k + 1)).map(|r| r.flagged)).collect(),
        );
        for (i, report) in tick.iter().enumerate() {
            let Some(r) = report else {
                let gap =
                    gaps.iter().find(|g| g.agent.index() == i && (g.first.0..=g.last.0).contains(&(k as u32 + 1)));
                if let Some(gap) = gap {
                    rows.push(TickRow::gap(k as u32 + 1, i as u32, gap.cause, attacked[k][i], lying(i, k + 1)));
                }
                continue;
            };
            let (err_pos, err_full) = metrics::squared_errors(&State::from(r.estimate), &world.truth[k + 1]);
            let byzantine = lying(i, k + 1);
            if !byzantine {
                sum_pos += err_pos;
                sum_full += err_full;
                count += 1;
            }
            rows.push(TickRow {
                tick: k as u32 + 1,
                agent: Some(i as u32),
                estimate: r.estimate,
                err_pos,
                err_full,
                statistic: r.statistic,
                // The dkf has no threshold yet: it reports NaN.
                threshold: r.threshold.is_finite().then_some(r.threshold),
                flagged: r.flagged,
                attacked: attacked[k][i],
                byzantine,
                suspects: r.suspects.clone(),
                reacquired: r.reacquired,
                gap: None,
                covariance: r.covariance.clone(),
            });
        }
    }
    let detection =
        run.algorithm.detects().then(|| metrics::detection_of_reports(&flagged, attacked, run.config.warmup));
    let outliers = (run.algorithm.detects() && world.outliers.iter().flatten().any(|o| *o))
        .then(|| metrics::fault_detection(&flagged, attacked, &world.outliers, run.config.warmup));
    let mut network = network_view(world);
    network.attacked_agents =
        (0..world.agents() as u32).filter(|&i| attacked.iter().any(|row| row[i as usize])).collect();
    let robustness = robustness_of(run, world, liars.len());
    let suspects: Vec<Vec<Option<Vec<u32>>>> = reports
        .iter()
        .enumerate()
        .map(|(k, tick)| {
            tick.iter()
                .enumerate()
                .map(|(i, r)| r.as_ref().filter(|_| !lying(i, k + 1)).map(|r| r.suspects.clone()))
                .collect()
        })
        .collect();
    let neighbours: Vec<Vec<u32>> = (0..world.agents()).map(|i| world.graph.neighbours(i).to_vec()).collect();
    let suspicion =
        Some(metrics::suspicion(&suspects, &neighbours, &|i, k| lying(i as usize, k as usize), run.config.warmup));
    network.byzantine_agents = liars;
    let mean = |sum: f64| if count > 0 { sum / count as f64 } else { f64::NAN };
    SeedResult {
        seed: world.seed,
        rows,
        msee_pos: mean(sum_pos),
        msee_full: mean(sum_full),
        detection,
        network,
        dead_agents: Vec::new(),
        links: None,
        outliers,
        robustness,
        suspicion,
        gaps: gaps.to_vec(),
    }
}

/// Every run on every seed, seeds in parallel.
pub fn run_all(
    runs: &[ResolvedRun],
    seeds: &[u64],
    recorded: Option<&RecordedInputs>,
    quiet: bool,
) -> Result<Vec<RunResults>> {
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
    let mut results: Vec<RunResults> =
        runs.iter().map(|run| RunResults { run: run.clone(), seeds: Vec::new() }).collect();
    for seed_results in per_seed {
        for (slot, result) in results.iter_mut().zip(seed_results?) {
            slot.seeds.push(result);
        }
    }
    Ok(results)
}
