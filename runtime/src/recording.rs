//! `cotrack up --record`: the collector writes each tick to an MCAP recording as its telemetry
//! goes out, so that the recording holds what `cotrack status` and the dashboard showed, tick by
//! tick, with no tick left out between its first and its last.

use cotrack_core::metrics;
use cotrack_core::ncv::State;
use cotrack_core::world::World;
use cotrack_experiment::recording::messages::{AgentRow, Metrics, Setup};
use cotrack_experiment::recording::LiveTick;
use cotrack_net::deployment::Deployment;
use cotrack_net::telemetry::Telemetry;
use std::path::{Path, PathBuf};

/// The recording's setup: the deployment's network and keys, the start from its seed's world.
pub fn setup(deployment: &Deployment, world: &World, scenario: &str) -> anyhow::Result<Setup> {
    let truth = &world.truth[0];
    Ok(Setup {
        scenario: scenario.to_string(),
        description: format!("cotrack up, run {}", deployment.run),
        run: deployment.algorithm.name().to_string(),
        variant: None,
        algorithm: deployment.algorithm.name().to_string(),
        profile: String::new(),
        seed: deployment.seed,
        config: serde_json::to_value(&deployment.config)?,
        positions: deployment.positions.clone(),
        adjacency: deployment.adjacency.clone(),
        x0: deployment.x0.clone(),
        truth_at_start: [truth[0], truth[1], truth[2], truth[3], truth[4], truth[5]],
        liars: cotrack_core::byzantine::members(
            &deployment.config.byzantine,
            deployment.seed,
            deployment.positions.len() as u32,
        ),
    })
}

/// A tick's telemetry as a recording's tick: a row for each agent that reported it, and a gap
/// row (`unreported`) for each agent present but silent at it, so that a tick lost on its way
/// is in the file as lost rather than missing.
pub fn live_tick(t: &Telemetry) -> LiveTick {
    let rows: Vec<AgentRow> = t
        .agents
        .iter()
        .filter(|a| a.reported || t.alive.contains(&a.id))
        .map(|a| {
            if !a.reported {
                return AgentRow {
                    agent: Some(a.id),
                    estimate: None,
                    err_pos: None,
                    err_full: None,
                    statistic: None,
                    threshold: None,
                    flagged: false,
                    attacked: a.attacked,
                    byzantine: false,
                    suspects: Vec::new(),
                    reacquired: false,
                    gap: Some(cotrack_core::node::GapCause::Unreported.name().to_string()),
                    covariance: None,
                };
            }
            let errors = match (a.estimate, t.truth) {
                (Some(e), Some(x)) => Some(metrics::squared_errors(&State::from(e), &State::from(x))),
                _ => None,
            };
            AgentRow {
                agent: Some(a.id),
                estimate: a.estimate,
                err_pos: errors.map(|e| e.0),
                err_full: errors.map(|e| e.1),
                statistic: a.statistic,
                threshold: a.threshold,
                flagged: a.flagged,
                attacked: a.attacked,
                byzantine: a.lying,
                suspects: a.suspects.clone(),
                reacquired: false,
                gap: None,
                covariance: a.covariance.clone(),
            }
        })
        .collect();
    let errors: Vec<f64> = rows.iter().filter(|r| !r.byzantine).filter_map(|r| r.err_pos).collect();
    let metrics = Metrics {
        tick: t.tick,
        msee_pos: t.running_msee_pos,
        msee_full: None,
        err_pos_mean: (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64),
        flagged: t.flagged.len() as u32,
        attacked: t.attacked.len() as u32,
        suspected: t.suspected.len() as u32,
    };
    LiveTick { tick: t.tick, rows, truth: t.truth, metrics }
}

/// Where a collector records: the file asked for, or, when it is there already (a collector
/// the supervisor restarted), the first free `<stem>.<n>.mcap` beside it, so that nothing
/// recorded before is overwritten.
pub fn free_path(asked: &Path) -> PathBuf {
    if !asked.exists() {
        return asked.to_path_buf();
    }
    let stem = asked.file_stem().map_or("recording".into(), |s| s.to_string_lossy().into_owned());
    (1..).map(|n| asked.with_file_name(format!("{stem}.{n}.mcap"))).find(|p| !p.exists()).unwrap_or_default()
}
