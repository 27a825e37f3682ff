//! A network of processes that keeps running (`cotrack up`): plan it, hand it to a detached
//! supervisor that starts it and restarts what crashes, record it in the state file, return
//! once it ticks; and stop it again (`cotrack down`): a shutdown over zenoh, SIGTERM to the
//! supervisor (which stops the rest), then SIGTERM to the routers and SIGKILL by PID to
//! whatever is left.

use crate::client::{self, RunAddress};
use crate::launch::{self, Launcher};
use crate::network::{self, StartOptions};
use crate::running::Running;
use crate::secrets::RunSecrets;
use crate::security::Security;
use crate::supervisor;
use anyhow::{bail, Result};
use cotrack_core::world::World;
use cotrack_experiment::scenario::ResolvedRun;
use cotrack_net::access::Identity;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_net::messages::Status;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How `cotrack up` starts its network.
#[derive(Clone, Debug)]
pub struct UpOptions {
    /// Where the deployment, the secrets and the logs go.
    pub dir: PathBuf,
    /// Router 0's port on 127.0.0.1, router k's the k-th after it (`None`: free ones).
    pub port: Option<u16>,
    pub round_timeout_ms: u64,
    pub security: Security,
    pub hosting: network::Hosting,
    /// How many routers, meshed: every process fails over between them.
    pub routers: u32,
    /// The collector records every tick to this MCAP file.
    pub record: Option<PathBuf>,
    /// And every message on the run's keys, as the run's recorder (needs `record`).
    pub record_wire: bool,
    /// Every agent also publishes in this ROS 2 domain (`--ros2`).
    pub ros2_domain: Option<u32>,
}

/// Starts a realtime network of `run` on `world`, records it as the running network and
/// returns once it ticks (with the state and its first status).
/// How long after `cotrack up` a run with external measurements begins tick 1: its processes
/// start and finish the start-up phase first (2 to 4 s with 20 agents on two loaded cores). A
/// window that closes before an agent has started makes it join the run then.
pub const SENSOR_START_AFTER_S: f64 = 8.0;

pub fn up(scenario: &str, run: &ResolvedRun, world: &World, options: &UpOptions) -> Result<(Running, Status)> {
    if let Ok(state) = Running::load() {
        if state.has_live_processes() {
            bail!(
                "a network is already up (run {}); cotrack down first, or set COTRACK_STATE for another",
                state.run()
            );
        }
    }
    let run_id = format!("{}-up-{}", scenario.replace(|c: char| !c.is_ascii_alphanumeric(), "-"), std::process::id());
    let mut deployment = Deployment::of_world(
        &run_id,
        run.algorithm,
        TickMode::Realtime,
        None,
        options.round_timeout_ms,
        &run.config,
        world,
    )?;
    deployment.ros2_domain = options.ros2_domain;
    if run.config.measurement_source == cotrack_core::config::MeasurementSource::External {
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?.as_secs_f64();
        deployment.sensor_start_unix_s = Some(now + SENSOR_START_AFTER_S);
    }
    let dir = options.dir.clone();
    let start = StartOptions {
        detached: true,
        port: options.port,
        collector_process: true,
        security: options.security,
        extra: if options.record_wire { &[Identity::Recorder] } else { &[] },
        hosting: options.hosting,
        routers: options.routers,
        lease_ms: Some(cotrack_net::settings::LEASE_MS),
        record: options.record.as_deref(),
        record_wire: options.record_wire,
    };
    let plan = network::plan(&dir, &deployment, &start)?;
    supervisor::write_plan(&dir, &plan.processes)?;
    network::record_endpoints(&dir, &plan.endpoints)?;
    let credentials = plan.locked.as_ref().map(|l| l.credential(Identity::Cli));
    let state = Running::Processes {
        run: run_id.clone(),
        endpoints: plan.endpoints.clone(),
        dir: dir.clone(),
        agents: deployment.agents(),
        pids: Vec::new(),
        credentials: credentials.clone(),
        supervisor: None,
    };
    // Saved before the supervisor starts: it fills in the PIDs.
    state.save()?;
    let mut launcher = Launcher::new(&dir.join("logs"), true)?;
    let args = [
        "supervise".to_string(),
        "--dir".into(),
        dir.display().to_string(),
        "--state".into(),
        Running::path().display().to_string(),
    ];
    let supervisor = launcher.spawn("supervisor", &launch::binary("cotrack")?, &args)?;
    let target = RunAddress { run: run_id, endpoints: plan.endpoints.clone(), credentials };
    // Wait for the first ticks, so that `up` returning means the network runs.
    let ticking = cotrack_net::runtime()?.block_on(async {
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            if let Ok(status) = client::query_status(&target).await {
                if status.tick >= 1 {
                    return Ok(status);
                }
                if status.network_tick >= overloaded_after_ticks(run.config.dt) {
                    return Err(crate::failure(overloaded(&status, &run.config, &dir)));
                }
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
        Err(crate::failure(format!(
            "the network did not start ticking within 60 s; see {}",
            dir.join("logs").display()
        )))
    });
    match ticking {
        Ok(status) => {
            launcher.detach();
            // A few ticks more, so that an agent slower than dt shows in the status `up` prints.
            let later = cotrack_net::runtime()?.block_on(async {
                tokio::time::sleep(Duration::from_secs_f64(
                    (run.config.dt * f64::from(BEHIND_AFTER_TICKS)).clamp(0.5, 5.0),
                ))
                .await;
                client::query_status(&target).await.ok()
            });
            Ok((Running::load().unwrap_or(state), later.unwrap_or(status)))
        }
        Err(e) => {
            // The supervisor stops what it started; the launcher's drop kills it if it does not.
            launch::terminate(supervisor);
            launcher.wait_for(|_| true, Duration::from_secs(10));
            drop(launcher);
            if let Ok(Running::Processes { pids, .. }) = Running::load() {
                pids.iter().filter(|(_, pid)| launch::alive(*pid)).for_each(|(_, pid)| launch::kill(*pid));
            }
            Running::forget();
            RunSecrets::of(&dir, false).remove();
            Err(e)
        }
    }
}

/// How many ticks the target-sim may start with no agent finishing one before `up` says the
/// agents cannot keep up: 10 ticks, and at least 3 s. One second was too little: on a busy
/// machine (2026-12-19, two busy loops on the two cores) the first tick of L = 100 took more
/// than 1.2 s, where later ticks took 0.65 s, and `up` refused a network that runs, slower
/// than dt, which is the case `behind` reports. A tick of more than 3 s is a network that
/// cannot track at all, and 3 s is well inside the 60 s start-up deadline.
pub fn overloaded_after_ticks(dt: f64) -> u32 {
    const AT_LEAST_TICKS: u32 = 10;
    const AT_LEAST_SECONDS: f64 = 3.0;
    // dt is checked positive by the scenario's validation; the cap keeps a tiny dt finite.
    AT_LEAST_TICKS.max((AT_LEAST_SECONDS / dt).ceil().min(f64::from(u32::MAX)) as u32)
}

/// How many ticks `up` watches a network that ticks before saying whether it keeps up.
pub const BEHIND_AFTER_TICKS: u32 = 10;

/// What to tell the user of a realtime network whose agents are slower than dt (they finish
/// the tick in hand, then go on at the newest measurement, skipping those between), or `None`
/// when they keep up.
pub fn behind(status: &Status, config: &cotrack_core::config::Config) -> Option<String> {
    let dt_ms = config.dt * 1000.0;
    let lag = status.network_tick.saturating_sub(status.tick);
    let skipped: u32 = status.skipped.iter().map(|(_, n)| *n).max().unwrap_or(0);
    let slow = status.consensus_ms.is_some_and(|ms| ms > dt_ms);
    // Not the ticks skipped alone: a network that started slowly skipped a few and keeps up.
    if !slow && lag <= 2 {
        return None;
    }
    let consensus = status.consensus_ms.map_or_else(|| "more than dt".to_string(), |ms| format!("{ms:.0} ms"));
    Some(format!(
        "the agents are slower than dt: a tick's consensus takes {consensus} against dt = {dt_ms:.0} ms. They finish the tick in hand and go on \
         at the newest measurement, skipping those between (up to {skipped} skipped by an agent so far; reports {lag} ticks behind the target-sim). \
         For every tick: fewer rounds (--set rounds=N), a larger dt (--set dt=S), or agent hosts (--agents-per-process K)."
    ))
}

/// Why a realtime network that never finishes a tick fails, and what to change.
fn overloaded(status: &Status, config: &cotrack_core::config::Config, dir: &std::path::Path) -> String {
    let exchanges = config.rounds + 1;
    format!(
        "the agents cannot keep up with dt: the target-sim has started {} ticks of dt = {} ms and no agent has finished one. \
         Each tick needs {exchanges} exchanges with the neighbours (rounds = {} consensus rounds and the ranges) within dt, \
         at most {:.0} µs each, and they take longer here (an exchange between processes is a router hop). Use fewer rounds \
         (--set rounds=N), a larger dt (--set dt=S), or agent hosts that keep neighbours' exchanges in memory \
         (--agents-per-process K; K = {} puts every agent in one process); cotrack run runs the same scenario in lockstep, \
         as fast as the machine goes. Logs: {}",
        status.network_tick,
        (config.dt * 1000.0).round(),
        config.rounds,
        config.dt * 1e6 / f64::from(exchanges),
        config.agents,
        dir.join("logs").display()
    )
}

/// What `down` did.
pub struct Stopped {
    pub processes: usize,
    /// Processes that had to be killed.
    pub killed: Vec<String>,
}

/// Shuts down the run at `target`; with `state` (the network of ours at that address) also
/// stops its processes by PID, forgets it and deletes its credentials. `Ok(None)` when there
/// were no processes of ours to stop.
pub fn down(target: &RunAddress, state: Option<&Running>) -> Result<Option<Stopped>> {
    let sent = cotrack_net::runtime()?.block_on(client::send_shutdown(target));
    if let Err(e) = &sent {
        eprintln!("could not send the shutdown over zenoh ({e:#}); stopping by PID");
    }
    let Some(Running::Processes { dir, supervisor, pids: at_start, .. }) = state else {
        sent?;
        return Ok(None);
    };
    let stopping = at_start.len() + usize::from(supervisor.is_some());
    // The supervisor first, so that nothing is restarted; on SIGTERM it stops the rest itself.
    if let Some(supervisor) = supervisor.filter(|pid| launch::alive(*pid)) {
        launch::terminate(supervisor);
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline && launch::alive(supervisor) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    // What runs now, as the supervisor last wrote it.
    let pids = match Running::load() {
        Ok(Running::Processes { pids, .. }) => pids,
        _ => at_start.clone(),
    };
    let pids = &pids;
    // Everything but the routers exits on the shutdown message; the routers get SIGTERM.
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline && pids.iter().any(|(name, pid)| !launch::is_router(name) && launch::alive(*pid)) {
        std::thread::sleep(Duration::from_millis(50));
    }
    for (name, pid) in pids {
        if launch::is_router(name) {
            launch::terminate(*pid);
        }
    }
    // The router closes its session on SIGTERM and exits; give it a bounded moment.
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline && pids.iter().any(|(_, pid)| launch::alive(*pid)) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut killed = Vec::new();
    for (name, pid) in pids {
        if launch::alive(*pid) {
            launch::kill(*pid);
            killed.push(name.clone());
        }
    }
    Running::forget();
    RunSecrets::of(dir, false).remove();
    Ok(Some(Stopped { processes: stopping.max(pids.len()), killed }))
}

#[cfg(test)]
mod tests {
    use super::overloaded_after_ticks;

    #[test]
    fn overload_waits_ten_ticks_and_at_least_three_seconds() {
        assert_eq!(overloaded_after_ticks(0.1), 30);
        assert_eq!(overloaded_after_ticks(0.25), 12);
        assert_eq!(overloaded_after_ticks(1.0), 10);
        assert_eq!(overloaded_after_ticks(2.0), 10);
    }
}
