//! The replay source: a finished run's results directory (ticks.csv, network.json,
//! summary.json) turned into the same per-tick [`Telemetry`] the live feed carries, so that
//! one page shows both. The true target comes from redrawing the seed's world with the run's
//! keys, and only when that world is the one the results were drawn on.

use anyhow::{bail, Context, Result};
use cotrack_core::world::World;
use cotrack_experiment::output::{self, Networks};
use cotrack_experiment::runs::TickRow;
use cotrack_net::telemetry::{self, AgentTelemetry, Telemetry, SCHEMA};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Every tick of one run of a results directory.
#[derive(Debug, Serialize)]
pub struct Replay {
    pub dir: String,
    pub scenario: String,
    /// Every run in the directory (the page can switch).
    pub runs: Vec<String>,
    pub run: String,
    pub seed: u64,
    /// Whether the true target could be redrawn (not for recorded inputs).
    pub has_truth: bool,
    pub frames: Vec<Telemetry>,
}

/// The runs that have agents (the centralised filter has none), in file order.
fn runs_with_agents(order: &[String], table: &output::TickTable) -> Vec<String> {
    order.iter().filter(|l| table[*l].values().flatten().any(|r| r.agent.is_some())).cloned().collect()
}

/// Loads run `label` (default: the first that detects, else the first) on `seed` (default:
/// the first) of the results in `dir`.
pub fn load(dir: &Path, label: Option<&str>, seed: Option<u64>) -> Result<Replay> {
    if dir.is_file() {
        return load_recording(dir, label);
    }
    let summary = cotrack_experiment::summary::read(dir)?;
    let (order, table) = output::read_ticks_csv(&dir.join("ticks.csv"))?;
    let with_agents = runs_with_agents(&order, &table);
    let label = match label {
        Some(l) if with_agents.iter().any(|a| a == l) => l.to_string(),
        Some(l) => bail!("{}: no run {l:?} with agents; it has {}", dir.display(), with_agents.join(", ")),
        None => with_agents
            .iter()
            .find(|l| summary.runs.get(*l).is_some_and(|r| r.algorithm.detects()))
            .or(with_agents.first())
            .cloned()
            .with_context(|| format!("{}/ticks.csv has no run with agents", dir.display()))?,
    };
    let info =
        summary.runs.get(&label).with_context(|| format!("{}/summary.json has no run {label}", dir.display()))?;
    let seed = seed
        .or(summary.seeds.first().copied())
        .with_context(|| format!("{}/summary.json lists no seeds", dir.display()))?;
    let rows = table[&label]
        .get(&seed)
        .with_context(|| format!("{}/ticks.csv has no rows of {label} for seed {seed}", dir.display()))?;
    let path = dir.join("network.json");
    let networks: Networks = serde_json::from_str(
        &std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?,
    )
    .with_context(|| format!("{} is not a network file", path.display()))?;
    let variant = info.variant.clone().unwrap_or_default();
    let network = networks
        .get(&variant)
        .and_then(|v| v.get(&seed))
        .with_context(|| format!("{}: no network of seed {seed}", path.display()))?;
    // The truth only from the very world the results came from.
    let world = World::draw(&info.config, seed).ok().filter(|w| {
        w.positions.iter().zip(&network.positions).all(|(a, b)| a.as_slice() == b.as_slice())
            && w.positions.len() == network.positions.len()
    });
    let truth = |tick: u32| {
        world.as_ref().and_then(|w| w.truth.get(tick as usize)).map(|s| {
            let v = s.as_slice();
            [v[0], v[1], v[2], v[3], v[4], v[5]]
        })
    };
    let run = RunView {
        label: &label,
        algorithm: info.algorithm.name(),
        dt: info.config.dt,
        positions: &network.positions,
        edges: network.edges(),
        origin: &format!("{}/ticks.csv", dir.display()),
    };
    let frames = frames(&run, rows, &truth)?;
    Ok(Replay {
        dir: dir.display().to_string(),
        scenario: summary.scenario,
        runs: with_agents,
        run: label,
        seed,
        has_truth: world.is_some(),
        frames,
    })
}

/// What a run's frames are drawn from besides its rows.
struct RunView<'a> {
    label: &'a str,
    algorithm: &'a str,
    dt: f64,
    positions: &'a [[f64; 3]],
    /// Every link once, `[i, j]` with `i < j`.
    edges: Vec<[u32; 2]>,
    /// Where the rows come from, for errors.
    origin: &'a str,
}

/// The per-tick telemetry of a run's rows, as the live feed would have carried it.
fn frames(run: &RunView, rows: &[TickRow], truth: &dyn Fn(u32) -> Option<[f64; 6]>) -> Result<Vec<Telemetry>> {
    let edges = run.edges.clone();
    let mut by_tick: BTreeMap<u32, Vec<&TickRow>> = BTreeMap::new();
    // A gap's row has no estimate: in its frame the agent has not reported.
    for row in rows.iter().filter(|r| r.agent.is_some() && r.gap.is_none()) {
        by_tick.entry(row.tick).or_default().push(row);
    }
    let n = run.positions.len();
    let mut sums = vec![(0.0_f64, 0_u64); n];
    let mut frames = Vec::with_capacity(by_tick.len());
    for (tick, rows) in by_tick {
        let truth = truth(tick);
        let mut agents: Vec<AgentTelemetry> = run
            .positions
            .iter()
            .enumerate()
            .map(|(id, position)| AgentTelemetry {
                id: id as u32,
                position: *position,
                reported: false,
                estimate: None,
                error_m: None,
                statistic: None,
                threshold: None,
                flagged: false,
                attacked: false,
                lying: false,
                suspects: Vec::new(),
                dropped: 0,
                covariance: None,
            })
            .collect();
        for row in rows {
            let Some(agent) = row.agent.map(|a| a as usize).filter(|a| *a < n) else {
                bail!("{}: agent {:?} of {} is not in the network of {n}", run.origin, row.agent, run.label);
            };
            // err_pos is the squared position error.
            sums[agent].0 += row.err_pos;
            sums[agent].1 += 1;
            agents[agent] = AgentTelemetry {
                reported: true,
                estimate: Some(row.estimate),
                error_m: Some(row.err_pos.sqrt()),
                statistic: row.statistic,
                threshold: row.statistic.and(row.threshold),
                flagged: row.flagged,
                attacked: row.attacked,
                lying: row.byzantine,
                suspects: row.suspects.clone(),
                covariance: row.covariance.as_deref().map(|c| cotrack_core::information::unpack(c).as_slice().to_vec()),
                ..agents[agent].clone()
            };
        }
        let means: Vec<f64> = sums.iter().filter(|(_, k)| *k > 0).map(|(s, k)| s / *k as f64).collect();
        let ids = |keep: &dyn Fn(&AgentTelemetry) -> bool| {
            agents.iter().filter(|a| keep(a)).map(|a| a.id).collect::<Vec<u32>>()
        };
        let suspected: std::collections::BTreeSet<u32> =
            agents.iter().filter(|a| !a.lying).flat_map(|a| a.suspects.iter().copied()).collect();
        frames.push(Telemetry {
            schema: SCHEMA,
            run: run.label.to_string(),
            algorithm: run.algorithm.to_string(),
            tick,
            time_s: f64::from(tick) * run.dt,
            truth,
            alive: ids(&|a| a.reported),
            attacked: ids(&|a| a.attacked),
            flagged: ids(&|a| a.flagged),
            byzantine: ids(&|a| a.lying),
            suspected: suspected.into_iter().collect(),
            edges: edges.clone(),
            agents,
            running_msee_pos: (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64),
            dropped_messages: 0,
            ground_truth: truth.is_some(),
            network_tick: tick,
        });
    }
    Ok(frames)
}

/// Run `label` (default: the first that detects, else the first with agents) of an MCAP
/// recording; its truth is the recorded one.
pub fn load_recording(path: &Path, label: Option<&str>) -> Result<Replay> {
    let recording = cotrack_experiment::recording::read(path)?;
    let setups: Vec<&cotrack_experiment::recording::messages::Setup> =
        recording.runs.iter().filter_map(|(_, r)| r.setup.as_ref()).collect();
    let with_agents: Vec<String> = setups.iter().filter(|s| s.algorithm != "ckf").map(|s| s.run.clone()).collect();
    let detects = |s: &&&cotrack_experiment::recording::messages::Setup| {
        cotrack_core::algorithm::Algorithm::parse(&s.algorithm).is_some_and(|a| a.detects())
    };
    let setup = match label {
        Some(l) => setups.iter().find(|s| s.run == l && s.algorithm != "ckf").with_context(|| {
            format!("{}: no run {l:?} with agents; it has {}", path.display(), with_agents.join(", "))
        })?,
        None => setups
            .iter()
            .filter(|s| s.algorithm != "ckf")
            .find(detects)
            .or_else(|| setups.iter().find(|s| s.algorithm != "ckf"))
            .with_context(|| format!("{}: no run with agents", path.display()))?,
    };
    let recorded = recording
        .runs
        .iter()
        .find(|(_, r)| r.setup.as_ref().is_some_and(|s| s.run == setup.run))
        .map(|(_, r)| r)
        .with_context(|| format!("{}: no run {}", path.display(), setup.run))?;
    let rows: Vec<TickRow> =
        recorded.agents.iter().flat_map(|t| t.agents.iter().map(move |row| row.to_tick_row(t.tick))).collect();
    let truth: BTreeMap<u32, [f64; 6]> = recorded.truth.iter().map(|t| (t.tick, t.state)).collect();
    let dt = setup.config.get("dt").and_then(serde_json::Value::as_f64).unwrap_or(0.1);
    let run = RunView {
        label: &setup.run,
        algorithm: &setup.algorithm,
        dt,
        positions: &setup.positions,
        edges: telemetry::edges(&setup.adjacency),
        origin: &path.display().to_string(),
    };
    let frames = frames(&run, &rows, &|tick| truth.get(&tick).copied())?;
    Ok(Replay {
        dir: path.display().to_string(),
        scenario: setup.scenario.clone(),
        runs: with_agents,
        run: setup.run.clone(),
        seed: setup.seed,
        has_truth: true,
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotrack_experiment::plan::{plan, PlanOptions, Seeds};

    #[test]
    fn a_recording_replays_as_its_results_directory_does() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace");
        let options = PlanOptions {
            seeds: Some(Seeds::one(1)),
            overrides: vec!["ticks=60".parse().expect("assignment")],
            ..PlanOptions::default()
        };
        let plan = plan(&root.join("scenarios/case4.toml"), &options).expect("plan");
        let results = cotrack_experiment::runs::run_all(&plan.runs, &plan.seeds, None, true).expect("runs");
        let dir = tempfile::tempdir().expect("tempdir");
        cotrack_experiment::plan::write_results(dir.path(), &plan, &results, None).expect("results");
        let file = dir.path().join("case4.mcap");
        cotrack_experiment::recording::record_plan(&file, &plan, &results, 1, &Default::default()).expect("recording");
        let from_dir = load(dir.path(), Some("alg2"), None).expect("directory");
        let from_file = load(&file, Some("alg2"), None).expect("recording");
        assert_eq!(from_file.runs, from_dir.runs);
        assert_eq!(from_file.frames.len(), 60);
        let json = |r: &Replay| serde_json::to_string(&r.frames).expect("json");
        assert_eq!(json(&from_file), json(&from_dir), "the same frames from the file as from the directory");
        let error = format!("{:#}", load(&file, Some("ckf"), None).expect_err("no agents"));
        assert!(error.contains("no run \"ckf\" with agents"), "{error}");
    }
}
