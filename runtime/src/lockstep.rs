//! A consensus run as a real distributed system on loopback, in lockstep: start the network,
//! collect every agent's report of every tick over zenoh (this process's session is the run's
//! collector), stop it, and turn what was collected into the same results as the in-process
//! simulator. `cotrack run` runs a plan this way; `cotrack bench net` one network at a time.

use crate::collector::{Collected, Collector};
use crate::network;
use crate::security::Security;
use crate::wire_recorder::WireRecorder;
use anyhow::{Context, Result};
use cotrack_core::ids::{AgentId, Tick};
use cotrack_core::node::{Gap, GapCause};
use cotrack_core::world::World;
use cotrack_experiment::plan::Plan;
use cotrack_experiment::recording::wire::WireLog;
use cotrack_experiment::runs::{self, AgentTick, RunResults, SeedResult};
use cotrack_experiment::scenario::{Algorithm, ResolvedRun};
use cotrack_net::access::Identity;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_net::keys::Keys;
use cotrack_net::messages::{self, Control};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::{Duration, Instant};

/// What one network run left behind, besides its results.
pub struct NetworkRun {
    pub label: String,
    pub run_id: String,
    /// Processes started: router, target-sim, attacker and the agents' (one each, or hosts);
    /// `None` where the run's collector did not start them (compose).
    pub processes: Option<usize>,
    pub wall_s: f64,
    /// From the start of the first process to the first tick's log.
    pub startup_s: f64,
    pub dead: Vec<(u32, u32)>,
    pub dropped: u64,
    pub collected: Collected,
    /// What the wire recorder received (`--record-wire`).
    pub wire: Option<WireLog>,
}

fn unique_run_id(scenario: &str, label: &str) -> String {
    let clean =
        |s: &str| s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '-' }).collect::<String>();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    format!("{}-{}-{}-{:x}", clean(scenario), clean(label), std::process::id(), nanos)
}

/// How a network run is started, besides its run and world.
#[derive(Clone, Copy, Debug)]
pub struct NetworkOptions<'a> {
    pub round_timeout_ms: u64,
    pub timeout: Duration,
    pub quiet: bool,
    pub security: Security,
    /// Identities besides the run's processes that may use the router (a latency probe).
    pub extra: &'a [Identity],
    pub hosting: network::Hosting,
    /// Routers, meshed: 1 but to measure what more cost.
    pub routers: u32,
    /// Record every message on the run's keys, as the run's `recorder` identity receives it.
    pub record_wire: bool,
}

/// Runs one consensus run as a network of processes and collects it (this process's session
/// is the run's collector).
pub async fn network_run(
    run: &ResolvedRun,
    world: &World,
    scenario: &str,
    dir: &Path,
    options: NetworkOptions<'_>,
) -> Result<NetworkRun> {
    let NetworkOptions { round_timeout_ms, timeout, quiet, security, extra, hosting, routers, record_wire } = options;
    let run_id = unique_run_id(scenario, &run.label);
    let ticks = run.config.ticks;
    let deployment = Deployment::of_world(
        &run_id,
        run.algorithm,
        TickMode::Lockstep,
        Some(ticks),
        round_timeout_ms,
        &run.config,
        world,
    )?;
    let started = Instant::now();
    let mut identities = extra.to_vec();
    if record_wire {
        identities.push(Identity::Recorder);
    }
    // One router in cotrack run: a lockstep run is a measurement that ends, and any process's
    // death ends it (or leaves it behind, as a killed agent's); a second router is for the
    // benchmark that measures what it costs.
    let start = network::StartOptions {
        record: None,
        record_wire: false,
        detached: false,
        port: None,
        collector_process: false,
        security,
        extra: &identities,
        hosting,
        routers,
        lease_ms: None,
    };
    let routers_up = network::start_routers(dir, &deployment, &start)?;
    let wire = match record_wire {
        true => {
            let session = cotrack_net::open(&routers_up.client(Identity::Recorder)).await?;
            Some(WireRecorder::start(session, &deployment).await?)
        }
        false => None,
    };
    let mut net = network::start_clients(dir, routers_up)?;
    let processes = Some(net.launcher.children.len());
    // However the run ends, its credentials are of no further use.
    let _secrets = crate::secrets::RemoveOnDrop(net.locked.as_ref().map(|l| l.secrets.clone()));
    let keys = Keys::new(&run_id)?;
    let session = cotrack_net::open(&net.client(Identity::Collector)).await?;
    let collector = Collector::start(&session, &keys, None).await?;
    collector.data.lock().unwrap_or_else(|p| p.into_inner()).faults = run.config.faults.plan(world.seed);
    let progress = if quiet { ProgressBar::hidden() } else { ProgressBar::new(u64::from(ticks)) };
    progress.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {}: {{bar:40}} tick {{pos}}/{{len}} {{per_sec}} {{msg}}",
            run.label
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let deadline = Instant::now() + timeout;
    let outcome: Result<()> = loop {
        let finished = collector
            .wait_for(Duration::from_millis(250), |c| {
                c.finished(ticks, Instant::now(), crate::collector::QUIET_AFTER_TARGET_SIM)
            })
            .await;
        let (tick, gone) = {
            let c = collector.data.lock().unwrap_or_else(|p| p.into_inner());
            let tick = (1..=ticks).take_while(|k| c.tick_complete(*k)).last().unwrap_or(0);
            (tick, c.left.len())
        };
        progress.set_position(u64::from(tick));
        if gone > 0 {
            progress.set_message(format!("{gone} agent(s) gone"));
        }
        if finished {
            break Ok(());
        }
        if let Some((name, status)) =
            net.launcher.exited().into_iter().find(|(name, st)| !st.success() && !name.starts_with("agent-"))
        {
            break Err(crate::failure(format!(
                "{name} exited with {status}; see {}",
                dir.join("logs").join(format!("{name}.log")).display()
            )));
        }
        if Instant::now() > deadline {
            break Err(crate::failure(format!("the network did not finish {ticks} ticks in {timeout:?}")));
        }
        tokio::select! {
            _ = tokio::signal::ctrl_c() => break Err(crate::failure("interrupted")),
            _ = tokio::time::sleep(Duration::from_millis(1)) => {}
        }
    };
    progress.finish_and_clear();
    // Stop everything, also on failure: a shutdown message first, then by PID.
    let _ = session.put(keys.control(), messages::encode(&run_id, &Control::Shutdown)?).await;
    net.launcher.stop_after_shutdown(Duration::from_secs(3));
    let wire = match wire {
        Some(recorder) => Some(recorder.finish().await),
        None => None,
    };
    outcome?;
    let collected = std::mem::take(&mut *collector.data.lock().unwrap_or_else(|p| p.into_inner()));
    let dropped = collector.drops.total();
    drop(collector);
    let _ = session.close().await;
    // Agents leave after their last tick; those that left before it died.
    let dead = dead_agents(&collected, ticks);
    let startup_s = collected.first_truth_at.map_or(f64::NAN, |t| (t - started).as_secs_f64());
    Ok(NetworkRun {
        label: run.label.clone(),
        run_id,
        processes,
        wall_s: started.elapsed().as_secs_f64(),
        startup_s,
        dead,
        dropped,
        collected,
        wire,
    })
}

/// What runtime.json says of one network run.
pub fn runtime_entry(r: &NetworkRun, ticks: u32) -> serde_json::Value {
    serde_json::json!({
        "run_id": r.run_id,
        "processes": r.processes,
        "wall_s": r.wall_s,
        "ticks_per_s": f64::from(ticks) / r.wall_s,
        "dead_agents": r.dead.iter().map(|(a, t)| serde_json::json!({"agent": a, "last_tick": t})).collect::<Vec<_>>(),
        "rejoins": r.collected.rejoins,
        "dropped_messages": r.dropped,
    })
}

/// Agents that left before the last tick and did not come back, with the last tick they
/// reported (not those an outage silenced to the end: they left when the run did).
pub fn dead_agents(collected: &Collected, ticks: u32) -> Vec<(u32, u32)> {
    collected
        .left
        .iter()
        .filter(|(a, t)| **t < ticks && collected.done_through(**a, ticks) < ticks)
        .map(|(a, t)| (*a, *t))
        .collect()
}

/// The drawn world with the run's logged truth and measurements in place of the drawn ones.
pub fn logged_world(world: &World, collected: &Collected) -> Result<World> {
    let mut logged = world.clone();
    let ticks = world.ticks() as u32;
    let mut truth = vec![world.truth[0]];
    let mut measurements = Vec::with_capacity(ticks as usize);
    for k in 1..=ticks {
        let t = collected.truth.get(&k).with_context(|| format!("the target-sim's log of tick {k} is missing"))?;
        truth.push(t.state.into());
        measurements.push(t.measurements.clone());
    }
    logged.truth = truth;
    logged.measurements = measurements;
    Ok(logged)
}

/// Rows and metrics of a network run, from what was collected.
pub fn network_result(run: &ResolvedRun, world: &World, net: &NetworkRun) -> Result<SeedResult> {
    let logged = logged_world(world, &net.collected)?;
    let n = world.agents();
    let ticks = world.ticks() as u32;
    let reports: Vec<Vec<Option<AgentTick>>> = (1..=ticks)
        .map(|k| {
            (0..n as u32)
                .map(|i| {
                    net.collected.reports.get(&(k, i)).map(|r| AgentTick {
                        estimate: r.estimate,
                        statistic: r.statistic,
                        threshold: r.threshold,
                        flagged: r.flagged,
                        suspects: r.suspects.iter().map(|a| a.0).collect(),
                        reacquired: r.reacquired,
                        covariance: r.covariance.map(Box::new),
                    })
                })
                .collect()
        })
        .collect();
    let attacked: Vec<Vec<bool>> = (1..=ticks)
        .map(|k| {
            let list = net.collected.attacked.get(&k).cloned().unwrap_or_default();
            (0..n as u32).map(|i| list.contains(&i)).collect()
        })
        .collect();
    let gaps = gaps_of(run, world.seed, &net.collected, n as u32, ticks);
    let mut result = runs::consensus_result(run, &logged, &reports, &gaps, &attacked);
    result.dead_agents = net.dead.clone();
    if run.config.faults.any() {
        // Each agent's totals as of its last report: the same counters the simulator sums.
        let mut last: std::collections::BTreeMap<u32, &cotrack_net::messages::TickReportMsg> =
            std::collections::BTreeMap::new();
        for ((_, agent), report) in &net.collected.reports {
            last.insert(*agent, report);
        }
        result.links = Some(runs::LinkCounts {
            lost: last.values().map(|r| r.fault_lost).sum(),
            delayed: last.values().map(|r| r.fault_delayed).sum(),
            stages_closed_by_deadline: last.values().map(|r| r.stages_short).sum(),
            messages_missed: last.values().map(|r| r.missed_total).sum(),
        });
    }
    Ok(result)
}

/// The gaps the agents reported, and those of outages that last to the run's end (an agent
/// silent to the last tick never comes back to say so), as the simulator lists them.
fn gaps_of(run: &ResolvedRun, seed: u64, collected: &Collected, agents: u32, ticks: u32) -> Vec<Gap> {
    let mut gaps: Vec<Gap> = collected.gaps.values().copied().collect();
    if let Some(plan) = run.config.faults.plan(seed) {
        for agent in (0..agents).map(AgentId) {
            // Carried through nothing (up to tick 0): the tick after its last report or gap.
            let from = collected.done_through(agent.0, 0) + 1;
            if from <= ticks && (from..=ticks).all(|t| plan.out(agent, t)) {
                gaps.push(Gap { agent, first: Tick(from), last: Tick(ticks), cause: GapCause::Outage });
            }
        }
    }
    gaps.extend(unreported(collected, &gaps, agents, ticks));
    gaps.sort_by_key(|g| (g.agent, g.first));
    gaps
}

/// Ticks up to an agent's last report or gap that have neither: their reports were lost on
/// the way (a partition cut the agent off after it sent them), which a row must say rather
/// than leave the tick silently out. After the last, an agent is dead, as `dead_agents` says.
fn unreported(collected: &Collected, gaps: &[Gap], agents: u32, ticks: u32) -> Vec<Gap> {
    let mut lost = Vec::new();
    for agent in (0..agents).map(AgentId) {
        let covered = |t: u32| {
            collected.reports.contains_key(&(t, agent.0))
                || gaps.iter().any(|g| g.agent == agent && (g.first.0..=g.last.0).contains(&t))
        };
        let mut run: Option<Gap> = None;
        for t in 1..=collected.done_through(agent.0, 0).min(ticks) {
            match (&mut run, covered(t)) {
                (Some(gap), false) => gap.last = Tick(t),
                (None, false) => run = Some(Gap { agent, first: Tick(t), last: Tick(t), cause: GapCause::Unreported }),
                (Some(_), true) => lost.extend(run.take()),
                (None, true) => {}
            }
        }
        lost.extend(run);
    }
    lost
}

/// Runs every consensus run of `plan` (its first seed) as a network of its own, one after the
/// other, and the CKF on the first network's logged measurements; results in the plan's order.
pub async fn run_plan(
    plan: &Plan,
    out: &Path,
    options: NetworkOptions<'_>,
) -> Result<(Vec<RunResults>, Vec<NetworkRun>)> {
    let seed = plan.seeds[0];
    let mut results = Vec::new();
    let mut runs = Vec::new();
    let mut first_logged: Option<World> = None;
    for run in plan.runs.iter().filter(|r| r.algorithm != Algorithm::Ckf) {
        let world = World::draw(&run.config, seed).with_context(|| format!("{}: seed {seed}", run.label))?;
        let dir = out.join("processes").join(run.label.replace('/', "_"));
        if !options.quiet {
            eprintln!(
                "{}: starting {} agent processes, the target-sim, the attacker and a router",
                run.label,
                world.agents()
            );
        }
        let net = network_run(run, &world, &plan.name, &dir, options).await?;
        let result = network_result(run, &world, &net)?;
        if first_logged.is_none() {
            first_logged = Some(logged_world(&world, &net.collected)?);
        }
        results.push(RunResults { run: run.clone(), seeds: vec![result] });
        runs.push(net);
    }
    // The CKF is the centralised reference: computed here, after the run, from the logged measurements.
    for run in plan.runs.iter().filter(|r| r.algorithm == Algorithm::Ckf) {
        let world = match &first_logged {
            Some(w) => w.clone(),
            None => World::draw(&run.config, seed)?,
        };
        results.push(RunResults { run: run.clone(), seeds: vec![runs::ckf_result(run, &world)] });
    }
    // Same order as the scenario lists them (and as `cotrack sim` writes them).
    results.sort_by_key(|r| plan.runs.iter().position(|p| p.label == r.run.label));
    Ok((results, runs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collector::tests::report;
    use cotrack_net::messages::AgentReport;

    #[test]
    fn a_report_lost_on_the_way_is_a_gap_row_and_a_dead_agents_end_is_not() {
        let mut c = Collected::default();
        // Agent 0: ticks 1, 2, 5 reported, 3 lost on the way, 4 in a gap it announced (before
        // it reported 5, as an agent does).
        for t in [1, 2] {
            c.on_report(report(0, t));
        }
        c.on_report(AgentReport::Gap { agent: AgentId(0), first: Tick(4), last: Tick(4), cause: GapCause::Rejoined });
        c.on_report(report(0, 5));
        // Agent 1: ticks 1 and 2, then dead.
        for t in [1, 2] {
            c.on_report(report(1, t));
        }
        let gaps: Vec<Gap> = c.gaps.values().copied().collect();
        let lost = unreported(&c, &gaps, 2, 6);
        assert_eq!(lost, vec![Gap { agent: AgentId(0), first: Tick(3), last: Tick(3), cause: GapCause::Unreported }]);
    }
}
