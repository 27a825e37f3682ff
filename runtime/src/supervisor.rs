//! `cotrack up`'s supervisor (`cotrack supervise`, started by `up`): it starts the network's
//! processes from the plan `up` wrote (`launch.json`), restarts one that crashes with the
//! same command line (a router on its endpoint), keeps `processes.json` and the state file's
//! PIDs current, and stops everything on SIGTERM (what `cotrack down` sends it).
//!
//! A process that exits by itself with success (a shutdown message, SIGTERM) left on purpose
//! and is not restarted; a signal or a failure is a crash. While `hold-restarts` exists in the
//! run's directory, crashed processes wait (maintenance, and the tests that hold a router down).

use crate::launch::{self, Launcher};
use crate::network::{self, ProcessSpec};
use crate::restart::{Restarts, Verdict};
use crate::running::Running;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// The plan `up` writes for the supervisor.
pub const LAUNCH: &str = "launch.json";
/// While this file is in the run's directory, crashed processes are not restarted.
pub const HOLD: &str = "hold-restarts";
/// What the supervisor has restarted, for `cotrack status`.
pub const RESTARTS: &str = "restarts.json";

/// How often the supervisor looks at its children.
const POLL: Duration = Duration::from_millis(50);

pub fn write_plan(dir: &Path, processes: &[ProcessSpec]) -> Result<()> {
    let path = dir.join(LAUNCH);
    std::fs::write(&path, serde_json::to_string_pretty(processes)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn read_plan(dir: &Path) -> Result<Vec<ProcessSpec>> {
    let path = dir.join(LAUNCH);
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a launch plan", path.display()))
}

/// Reads what the supervisor of the network in `dir` has restarted (none: empty).
pub fn restarts(dir: &Path) -> Vec<crate::restart::Record> {
    std::fs::read_to_string(dir.join(RESTARTS)).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default()
}

fn unix_now() -> f64 {
    SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Runs the supervisor of the network in `dir` until SIGTERM or SIGINT; `state` is the state
/// file whose PIDs it keeps current.
pub fn supervise(dir: &Path, state: Option<PathBuf>) -> Result<()> {
    let plan = read_plan(dir)?;
    let mut launcher = Launcher::new(&dir.join("logs"), true)?;
    let mut restarts = Restarts::new(plan.iter().map(|s| s.name.clone()));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the supervisor's runtime")?;
    let outcome = runtime.block_on(async {
        use tokio::signal::unix::{signal, SignalKind};
        // Before the first child: a `down` that comes during the start finds the handler.
        let mut term = signal(SignalKind::terminate()).context("cannot handle SIGTERM")?;
        let mut interrupt = signal(SignalKind::interrupt()).context("cannot handle SIGINT")?;
        for spec in &plan {
            network::launch_one(&mut launcher, spec)?;
        }
        let started = Instant::now();
        publish(dir, state.as_deref(), &launcher, &restarts)?;
        eprintln!("cotrack supervise: {} processes started; restarting any that crashes", plan.len());
        loop {
            tokio::select! {
                _ = term.recv() => return Ok::<_, anyhow::Error>("SIGTERM"),
                _ = interrupt.recv() => return Ok("SIGINT"),
                _ = tokio::time::sleep(POLL) => {}
            }
            if step(dir, &plan, &mut launcher, &mut restarts, started.elapsed()) {
                publish(dir, state.as_deref(), &launcher, &restarts)?;
            }
        }
    });
    match &outcome {
        Ok(why) => eprintln!("cotrack supervise: {why}: stopping the network"),
        Err(e) => eprintln!("cotrack supervise: {e:#}: stopping the network"),
    }
    stop_all(&mut launcher);
    publish(dir, state.as_deref(), &launcher, &restarts)?;
    outcome.map(|_| ())
}

/// Reaps what exited and restarts what is due (unless held); whether anything changed.
fn step(dir: &Path, plan: &[ProcessSpec], launcher: &mut Launcher, restarts: &mut Restarts, now: Duration) -> bool {
    let mut changed = false;
    for (name, status) in launcher.reap() {
        match restarts.exited(&name, now, status.success()) {
            Verdict::LeftOnPurpose => {
                eprintln!("cotrack supervise: {name} exited ({status}): left on purpose, not restarted")
            }
            Verdict::RestartAt(at) => eprintln!(
                "cotrack supervise: {name} crashed ({status}); restarting it in {:.2} s",
                at.saturating_sub(now).as_secs_f64()
            ),
        }
        changed = true;
    }
    if dir.join(HOLD).exists() {
        return changed;
    }
    for name in restarts.due(now) {
        let Some(spec) = plan.iter().find(|s| s.name == name) else { continue };
        match launcher.spawn_again(&spec.name, &spec.program, &spec.args) {
            Ok(pid) => {
                restarts.restarted(&name, now, unix_now());
                eprintln!("cotrack supervise: {name} restarted (pid {pid})");
            }
            Err(e) => {
                restarts.failed_to_start(&name, now);
                eprintln!("cotrack supervise: {name} could not be started again: {e:#}");
            }
        }
        changed = true;
    }
    changed
}

/// Everything but the routers first (SIGTERM: each leaves as on a shutdown), then the routers,
/// then SIGKILL to whatever is left after a bounded moment.
fn stop_all(launcher: &mut Launcher) {
    for (name, pid) in launcher.pids() {
        if !launch::is_router(&name) {
            launch::terminate(pid);
        }
    }
    launcher.wait_for(|name| !launch::is_router(name), Duration::from_secs(3));
    for (name, pid) in launcher.pids() {
        if launch::is_router(&name) {
            launch::terminate(pid);
        }
    }
    launcher.stop_all(Duration::from_secs(2));
}

/// Writes the PIDs of the processes now running into `processes.json` and the state file,
/// and the restarts into `restarts.json`.
fn publish(dir: &Path, state: Option<&Path>, launcher: &Launcher, restarts: &Restarts) -> Result<()> {
    let pids = launcher.pids();
    network::record_pids(dir, &pids)?;
    if let Some(path) = state {
        if let Ok(Running::Processes { run, endpoints, dir: run_dir, agents, credentials, .. }) =
            Running::load_from(path)
        {
            let supervisor = Some(std::process::id());
            Running::Processes { run, endpoints, dir: run_dir, agents, pids, credentials, supervisor }.save_to(path)?;
        }
    }
    let path = dir.join(RESTARTS);
    std::fs::write(&path, serde_json::to_string_pretty(&restarts.records())?)
        .with_context(|| format!("cannot write {}", path.display()))
}
