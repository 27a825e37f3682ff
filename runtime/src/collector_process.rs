//! The collector process of a network that runs without the orchestrator's own process in the
//! loop (`cotrack up`, a compose deployment; the command is `cotrack collect`). It answers
//! `cotrack status` and publishes each tick as JSON telemetry; given a results directory and a deployment of a fixed number of ticks it
//! keeps every tick, writes the same result files as `cotrack run` when the last tick is in,
//! and shuts the run down.

use crate::collector::{Collected, Collector};
use crate::lockstep::{self as run, NetworkRun};
use crate::telemetry::TelemetryFeed;
use anyhow::{bail, Context, Result};
use cotrack_core::config::Profile;
use cotrack_core::world::World;
use cotrack_experiment::plan::{self as sim, Plan};
use cotrack_experiment::runs::RunResults;
use cotrack_experiment::scenario::ResolvedRun;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_net::keys::Keys;
use cotrack_net::messages::{self, Control};
use cotrack_net::ZenohResultExt;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What the collector needs, besides the deployment, to name its results as `cotrack sim`
/// names the same run: the scenario and the run's label. `cotrack deploy compose` writes it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ResultsSpec {
    pub scenario: String,
    pub description: String,
    pub label: String,
    pub variant: Option<String>,
    pub profile: String,
}

impl ResultsSpec {
    pub fn of(plan: &Plan, run: &ResolvedRun) -> ResultsSpec {
        ResultsSpec {
            scenario: plan.name.clone(),
            description: plan.description.clone(),
            label: run.label.clone(),
            variant: run.variant.clone(),
            profile: run.profile.name().to_string(),
        }
    }

    pub fn load(path: &Path) -> Result<ResultsSpec> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{} is not a cotrack results spec", path.display()))
    }
}

/// What the collector does besides answering `status`.
#[derive(Clone, Debug, Default)]
pub struct CollectOptions {
    /// Write the result files here when the run is over (a deployment with a fixed number of
    /// ticks), then shut the run down.
    pub results: Option<PathBuf>,
    /// The scenario and run label for the results (default: results.json next to the deployment).
    pub spec: Option<PathBuf>,
    pub no_plots: bool,
    /// Give up waiting for the last tick after this many seconds.
    pub timeout_s: u64,
    /// Write every tick, as its telemetry goes out, to this MCAP recording.
    pub record: Option<PathBuf>,
    /// Also write the wire into it, received through a session opened with these flags (the
    /// run's recorder).
    pub record_wire: Option<cotrack_net::ZenohArgs>,
}

/// Runs the collector of the deployment at `deployment_path` through `zenoh`'s session.
pub fn collect(deployment_path: &Path, zenoh: &cotrack_net::ZenohArgs, args: CollectOptions) -> Result<()> {
    let deployment = Deployment::load(deployment_path)?;
    let results = match &args.results {
        Some(dir) => {
            let Some(ticks) = deployment.ticks else {
                bail!("--results needs a deployment with a fixed number of ticks; this one runs until shut down");
            };
            let spec_path = args.spec.clone().unwrap_or_else(|| deployment_path.with_file_name("results.json"));
            let spec = ResultsSpec::load(&spec_path)?;
            let (run, world) = resolve(&deployment, &spec)?;
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            Some((dir.clone(), ticks, spec, run, world))
        }
        None => None,
    };
    let keys = Keys::new(&deployment.run)?;
    let mode = match deployment.mode {
        TickMode::Lockstep => "lockstep",
        TickMode::Realtime => "realtime",
    };
    let started = Instant::now();
    let deadline = started + Duration::from_secs(args.timeout_s);
    cotrack_net::runtime()?.block_on(async {
        // Before the collector announces itself (the target-sim waits for it to start tick 1).
        let wire = match &args.record_wire {
            Some(recorder) => {
                let session = cotrack_net::open(recorder).await.context("opening the wire recorder's session")?;
                Some(crate::wire_recorder::WireRecorder::start(session, &deployment).await?)
            }
            None => None,
        };
        let wire_header = wire.as_ref().map(|w| w.header());
        let session = cotrack_net::open(zenoh).await?;
        let window = if results.is_some() { None } else { Some(200) };
        let collector = Collector::start(&session, &keys, window).await?;
        collector.data.lock().unwrap_or_else(|p| p.into_inner()).no_truth = deployment.sensor_clock().is_some();
        let mut feed = TelemetryFeed::new(&deployment);
        let scenario = results.as_ref().map_or(deployment.run.clone(), |(_, _, spec, ..)| spec.scenario.clone());
        let mut recording = match &args.record {
            Some(asked) => Some(start_recording(&deployment, &scenario, asked)?),
            None => None,
        };
        let telemetry = cotrack_net::publisher(&session, keys.telemetry()).await?;
        let queryable = session.declare_queryable(keys.status()).await.doing(|| format!("declaring the status queryable {}", keys.status()))?;
        let (stop_tx, mut stop_rx) = tokio::sync::mpsc::unbounded_channel();
        let _control = cotrack_net::subscribe(&session, keys.control(), deployment.run.clone(), collector.drops.clone(), move |c: Control, _| {
            let _ = stop_tx.send(c);
            Ok(())
        })
        .await?;
        let last_tick = results.as_ref().map(|(_, ticks, ..)| *ticks);
        let finished = |c: &Collected| last_tick.is_some_and(|t| c.finished(t, Instant::now(), crate::collector::QUIET_AFTER_TARGET_SIM));
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        let mut behind = BehindWatch::default();
        let outcome: Result<bool> = loop {
            let (done, due) = {
                let data = collector.data.lock().unwrap_or_else(|p| p.into_inner());
                if deployment.mode == TickMode::Realtime {
                    behind.check(&data, &deployment, mode, collector.drops.total());
                }
                (finished(&data), feed.due(&data, collector.drops.total()))
            };
            for tick in due {
                if let Err(e) = telemetry.put(tick.to_json()).await {
                    tracing::warn!("cannot publish the telemetry of tick {}: {e}", tick.tick);
                }
                if let Some(r) = recording.as_mut() {
                    if let Err(e) = r.tick(&crate::recording::live_tick(&tick)) {
                        tracing::error!("the recording stops at tick {}: {e:#}", tick.tick);
                        recording = None;
                    }
                }
            }
            if let (Some(w), Some(header)) = (&wire, &wire_header) {
                // Drained whether or not the recording still takes it: nothing piles up.
                let batch = w.drain();
                if let Some(r) = recording.as_mut() {
                    if let Err(e) = r.wire(header, &batch) {
                        tracing::error!("the recording stops: its wire could not be written: {e:#}");
                        recording = None;
                    }
                }
            }
            if done {
                break Ok(true);
            }
            if last_tick.is_some() && Instant::now() > deadline {
                break Err(anyhow::anyhow!("the run did not finish within {} s", args.timeout_s));
            }
            tokio::select! {
                _ = stop_rx.recv() => break Ok(false),
                _ = tokio::signal::ctrl_c() => break Ok(false),
                _ = term.recv() => break Ok(false),
                _ = collector.changed.notified() => {}
                _ = tokio::time::sleep(Duration::from_millis(200)) => {}
                query = queryable.recv_async() => {
                    let Ok(query) = query else { break Ok(false) };
                    let status = collector.data.lock().unwrap_or_else(|p| p.into_inner()).status(&deployment.run, mode, deployment.agents(), collector.drops.total());
                    match messages::encode(&deployment.run, &status) {
                        Ok(bytes) => {
                            let _ = query.reply(keys.status(), bytes).await;
                        }
                        Err(e) => tracing::warn!("cannot answer a status query: {e}"),
                    }
                }
            }
        };
        if let (Some(w), Some(header), Some(r)) = (wire, &wire_header, recording.as_mut()) {
            w.settle(Duration::from_millis(300), Duration::from_secs(3)).await;
            let last = w.drain();
            drop(w.finish().await);
            if let Err(e) = r.wire(header, &last) {
                tracing::error!("the recording's last wire messages could not be written: {e:#}");
            }
        }
        if let Some(r) = recording.take() {
            match r.finish() {
                Ok(written) => eprintln!("recording: {} ({} ticks, {} bytes)", written.path.display(), written.ticks, written.bytes),
                Err(e) => tracing::error!("the recording could not be finished: {e:#}"),
            }
        }
        if let (Ok(true), Some((dir, ticks, spec, run, world))) = (&outcome, &results) {
            let collected = std::mem::take(&mut *collector.data.lock().unwrap_or_else(|p| p.into_inner()));
            let net = NetworkRun {
                label: run.label.clone(),
                run_id: deployment.run.clone(),
                processes: None,
                wall_s: started.elapsed().as_secs_f64(),
                startup_s: collected.first_truth_at.map_or(f64::NAN, |t| (t - started).as_secs_f64()),
                dead: run::dead_agents(&collected, *ticks),
                dropped: collector.drops.total(),
                collected,
                wire: None,
            };
            let written = write_results(dir, spec, run, world, &net, args.no_plots);
            // The run is over either way: every process of it exits.
            let _ = session.put(keys.control(), messages::encode(&deployment.run, &Control::Shutdown)?).await;
            // Closing writes the shutdown onto the wire first.
            let _ = session.close().await;
            written?;
            eprintln!("results of {}: {}", deployment.run, dir.display());
            return Ok(());
        }
        let _ = session.close().await;
        outcome.map(|_| ())
    })
}

/// Opens the recording of `--record`: beside an earlier one, never over it.
fn start_recording(
    deployment: &Deployment,
    scenario: &str,
    asked: &Path,
) -> Result<cotrack_experiment::recording::LiveRecording> {
    let world = World::draw(&deployment.config, deployment.seed)?;
    let path = crate::recording::free_path(asked);
    let setup = crate::recording::setup(deployment, &world, scenario)?;
    let recording = cotrack_experiment::recording::LiveRecording::create(&path, &setup, &deployment.config)?;
    tracing::info!("recording every tick to {}", path.display());
    Ok(recording)
}

/// The run as `cotrack sim` resolves it, and its world redrawn from the seed: it must be the
/// deployment's, or the results would describe another network.
/// Says in the collector's log (a compose deployment's `docker compose logs collector`) when a
/// realtime network's agents are slower than dt, as `cotrack up` does: when two checks ten
/// ticks apart find them so (the first ticks after the start-up phase are slow and late, and
/// one check alone warned of a network that keeps up), then at most once a minute of ticks.
#[derive(Default)]
struct BehindWatch {
    checked_at: u32,
    /// The previous check found them slower than dt.
    was_behind: bool,
    warned_at: Option<u32>,
}

impl BehindWatch {
    /// Ticks of the target-sim between two warnings.
    const AGAIN_AFTER_TICKS: u32 = 600;

    fn check(&mut self, data: &Collected, deployment: &Deployment, mode: &str, dropped: u64) {
        let tick = data.network_tick;
        if tick < self.checked_at + crate::live::BEHIND_AFTER_TICKS {
            return;
        }
        self.checked_at = tick;
        if self.warned_at.is_some_and(|w| tick < w + Self::AGAIN_AFTER_TICKS) {
            return;
        }
        let status = data.status(&deployment.run, mode, deployment.agents(), dropped);
        let warning = crate::live::behind(&status, &deployment.config);
        if let (Some(warning), true) = (&warning, self.was_behind) {
            tracing::warn!(tick, "{warning}");
            self.warned_at = Some(tick);
        }
        self.was_behind = warning.is_some();
    }
}

fn resolve(deployment: &Deployment, spec: &ResultsSpec) -> Result<(ResolvedRun, World)> {
    let config = deployment.config.clone();
    let algorithm = deployment.algorithm;
    let profile =
        Profile::parse(&spec.profile).with_context(|| format!("profile {:?}: stable | literal", spec.profile))?;
    let world = World::draw(&config, deployment.seed)?;
    let drawn = Deployment::of_world(
        &deployment.run,
        deployment.algorithm,
        deployment.mode,
        deployment.ticks,
        deployment.round_timeout_ms,
        &config,
        &world,
    )?;
    if drawn.positions != deployment.positions || drawn.adjacency != deployment.adjacency || drawn.x0 != deployment.x0 {
        bail!(
            "the deployment's network is not the one its seed {} and keys draw: results would not match `cotrack sim`",
            deployment.seed
        );
    }
    Ok((ResolvedRun { label: spec.label.clone(), variant: spec.variant.clone(), algorithm, config, profile }, world))
}

fn write_results(
    dir: &Path,
    spec: &ResultsSpec,
    run: &ResolvedRun,
    world: &World,
    net: &NetworkRun,
    no_plots: bool,
) -> Result<()> {
    let result = run::network_result(run, world, net)?;
    let plan = Plan {
        name: spec.scenario.clone(),
        description: spec.description.clone(),
        runs: vec![run.clone()],
        seeds: vec![world.seed],
        recorded: None,
    };
    let mut runtime = serde_json::Map::new();
    runtime.insert(run.label.clone(), run::runtime_entry(net, run.config.ticks));
    cotrack_experiment::output::write_json(&dir.join("runtime.json"), &runtime)?;
    sim::write_results(
        dir,
        &plan,
        &[RunResults { run: run.clone(), seeds: vec![result] }],
        if no_plots { None } else { Some(world.seed) },
    )?;
    Ok(())
}
