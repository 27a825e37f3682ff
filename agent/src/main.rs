//! cotrack-agent: one agent of the network as its own process. A thin zenoh shell around
//! `cotrack_core::agent::Agent`: it subscribes to its measurement, its injection channel and its
//! neighbours, feeds what arrives to the core, publishes what the core hands back, and supplies
//! the round deadline. It computes nothing itself.
//!
//! `cotrack-agent --id 5 --deployment run/deployment.json -e tcp/127.0.0.1:7447`

use anyhow::{Context, Result};
use clap::Parser;
use cotrack_core::agent::{Agent, Event};
use cotrack_core::ids::{AgentId, Tick};
use cotrack_core::wire::NeighborMessage;
use cotrack_net::deployment::Deployment;
use cotrack_net::keys::{Keys, Role};
use cotrack_net::messages::{self, AgentReport, Drops, InjectionMsg, MeasurementMsg, TickReportMsg};
use cotrack_net::presence::{self, Presence};
use cotrack_net::ProcessArgs;
use serde::de::DeserializeOwned;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::Duration;
use std::sync::mpsc::{channel, RecvTimeoutError, Sender};
use std::time::Instant;
use zenoh::Wait;

#[derive(Parser)]
#[command(name = "cotrack-agent", version, about = "One cotrack agent: Algorithm 1 or 2 over zenoh, talking only with its neighbours.")]
struct Args {
    /// This agent's id (0-based).
    #[arg(long)]
    id: u32,
    #[command(flatten)]
    process: ProcessArgs,
}

enum Input {
    Neighbour(NeighborMessage),
    Measurement(MeasurementMsg),
    Injection(InjectionMsg),
    Presence(Presence),
    Shutdown,
}

fn main() -> std::process::ExitCode {
    cotrack_net::small_zenoh_runtime();
    cotrack_net::logging::init("warn");
    let args = Args::parse();
    cotrack_net::process::run_main("cotrack-agent", args.process.die_with_parent, || run(args))
}

/// Subscribes `key`, turning each decoded message into an `Input`.
async fn forward<T, F>(session: &zenoh::Session, key: String, run: String, drops: Arc<Drops>, tx: Sender<Input>, wrap: F) -> Result<zenoh::pubsub::Subscriber<()>>
where
    T: DeserializeOwned + Send + 'static,
    F: Fn(T) -> Result<Input, messages::DecodeError> + Send + Sync + 'static,
{
    cotrack_net::subscribe(session, key, run, drops, move |m: T, _key: &str| {
        let _ = tx.send(wrap(m)?);
        Ok(())
    })
    .await
}

/// Peak resident set size of this process, KiB: Linux's VmHWM. Not getrusage's ru_maxrss,
/// which a child inherits from its parent at fork (it reported the growing memory of a long
/// `cotrack bench net` as the agents'); ru_maxrss where /proc is missing.
fn max_rss_kib() -> u64 {
    let high_water = std::fs::read_to_string("/proc/self/status").ok().and_then(|status| {
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        line.split_whitespace().nth(1)?.parse().ok()
    });
    high_water.unwrap_or_else(|| nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_SELF).map_or(0, |u| u.max_rss() as u64))
}

async fn run(args: Args) -> Result<()> {
    let deployment = Deployment::load(&args.process.deployment)?;
    let keys = Keys::new(&deployment.run).map_err(anyhow::Error::msg)?;
    let id = args.id;
    let setup = deployment.agent_setup(id)?;
    let neighbours: Vec<u32> = setup.neighbours.iter().map(|(n, _)| n.0).collect();
    let mut agent = Agent::new(setup).with_context(|| format!("agent {id}"))?;
    let session = cotrack_net::open(&args.process.zenoh).await?;
    let drops = Arc::new(Drops::default());
    let (tx, rx) = channel();
    let run_id = deployment.run.clone();
    let mut subscribers = Vec::new();
    for &j in &neighbours {
        subscribers.push(
            forward::<NeighborMessage, _>(&session, keys.neighbour(j), run_id.clone(), drops.clone(), tx.clone(), move |m| {
                messages::check_sender(Some(j), m.sender.0)?;
                Ok(Input::Neighbour(m))
            })
            .await?,
        );
    }
    subscribers.push(
        forward::<MeasurementMsg, _>(&session, keys.measurement(id), run_id.clone(), drops.clone(), tx.clone(), move |m| {
            messages::check_sender(Some(id), m.agent)?;
            Ok(Input::Measurement(m))
        })
        .await?,
    );
    subscribers.push(
        forward::<InjectionMsg, _>(&session, keys.injection(id), run_id.clone(), drops.clone(), tx.clone(), move |m| {
            messages::check_sender(Some(id), m.agent)?;
            Ok(Input::Injection(m))
        })
        .await?,
    );
    let t = tx.clone();
    subscribers.push(
        cotrack_net::on_shutdown(&session, &keys, drops.clone(), move || {
            let _ = t.send(Input::Shutdown);
        })
        .await?,
    );
    let presence_forward = tx.clone();
    let _presence = presence::watch(&session, &keys, move |p| {
        let _ = presence_forward.send(Input::Presence(p));
    })
    .await?;
    let out = cotrack_net::publisher(&session, keys.neighbour(id)).await?;
    let reports = cotrack_net::publisher(&session, keys.report(id)).await?;
    let _token = presence::announce(&session, &keys, Role::Agent, Some(id)).await?;

    // Start-up barrier: a put before a neighbour has subscribed is lost, and a neighbour
    // announces itself only after subscribing. The same holds for the target-sim, which
    // starts tick 1 only once it has every agent's one `Started` report: containers start in
    // any order, and an agent done with start-up before the target-sim subscribed would hold
    // the run at tick 0 for good.
    let mut present: BTreeSet<u32> = BTreeSet::new();
    let mut target_sim = false;
    while !(target_sim && neighbours.iter().all(|n| present.contains(n))) {
        match rx.recv().ok() {
            Some(Input::Presence(Presence::Joined(Role::Agent, Some(j)))) => {
                present.insert(j);
            }
            Some(Input::Presence(Presence::Left(Role::Agent, Some(j)))) => {
                present.remove(&j);
            }
            Some(Input::Presence(Presence::Joined(Role::TargetSim, _))) => target_sim = true,
            Some(Input::Presence(Presence::Left(Role::TargetSim, _))) => target_sim = false,
            Some(Input::Shutdown) | None => return Ok(()),
            // Neighbours that are already running may send their start-up rounds early.
            Some(Input::Neighbour(m)) => agent.on_neighbor_message(&m),
            Some(_) => {}
        }
    }
    tracing::info!(agent = id, "all {} neighbours and the target-sim present", neighbours.len());

    let timeout = Duration::from_millis(deployment.round_timeout_ms);
    let last_tick = deployment.ticks;
    let mut pending_measurements: BTreeMap<u32, MeasurementMsg> = BTreeMap::new();
    let mut pending_injections: BTreeMap<u32, Vec<Vec<f64>>> = BTreeMap::new();
    let mut stage = (agent.tick(), agent.stage());
    let mut stage_started = Instant::now();
    let mut round_us: Vec<u32> = Vec::new();
    loop {
        // Time each consensus round from its start to its close.
        let now_stage = (agent.tick(), agent.stage());
        if now_stage != stage {
            let now = Instant::now();
            if stage.0 .0 >= 1 && stage.1 >= 1 {
                round_us.push(u32::try_from((now - stage_started).as_micros()).unwrap_or(u32::MAX));
            }
            stage = now_stage;
            stage_started = now;
        }
        // Hand over what the core emitted, and what it can take now.
        while let Some(message) = agent.next_outgoing() {
            out.put(cotrack_net::messages::encode(&run_id, &message)?).wait().map_err(|e| anyhow::anyhow!("agent {id} publishing tick {}: {e}", message.tick.0))?;
        }
        while let Some(event) = agent.next_event() {
            let report = match event {
                Event::Started { f_hat } => AgentReport::Started { agent: id, f_hat },
                Event::Tick(r) => AgentReport::Tick(TickReportMsg {
                    agent: id,
                    tick: r.tick.0,
                    estimate: r.estimate.into(),
                    statistic: r.statistic,
                    threshold: r.threshold,
                    flagged: r.flagged,
                    gain: r.gain,
                    mismatch_used: r.mismatch_used,
                    error_bound: r.error_bound,
                    messages_missed: r.messages_missed,
                    dropped: agent.stats().dropped_total() + drops.total(),
                    stages_short: agent.stats().stages_timed_out,
                    round_us: std::mem::take(&mut round_us),
                    max_rss_kib: max_rss_kib(),
                }),
            };
            reports.put(messages::encode(&run_id, &report)?).wait().map_err(|e| anyhow::anyhow!("agent {id} reporting: {e}"))?;
        }
        if last_tick.is_some_and(|k| agent.tick().0 > k) {
            // Give the last puts a moment to leave before the session closes.
            std::thread::sleep(Duration::from_millis(200));
            return Ok(());
        }
        if agent.needs_measurement() {
            let k = agent.tick().0;
            if let Some(m) = pending_measurements.remove(&k) {
                for values in pending_injections.remove(&k).unwrap_or_default() {
                    agent.on_injection(Tick(k), &values);
                }
                agent.on_measurement(Tick(k), m.measurement, m.injections_expected);
                continue;
            }
        }
        // In lockstep the measurement comes only when everyone is done: no deadline for it.
        let deadline = if agent.needs_measurement() { None } else { Some(stage_started + timeout) };
        // The loop blocks this thread (block_on's, not the runtime's worker): a callback's
        // message reaches the core with no task wake-up in between.
        let input = match deadline {
            Some(at) => match rx.recv_timeout(at.saturating_duration_since(Instant::now())) {
                Ok(input) => Some(input),
                Err(RecvTimeoutError::Timeout) => {
                    tracing::warn!(agent = id, tick = agent.tick().0, stage = agent.stage(), "stage deadline: closing without {:?}", agent.waiting().neighbours);
                    agent.on_deadline();
                    stage_started = Instant::now();
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => None,
            },
            None => rx.recv().ok(),
        };
        match input {
            None | Some(Input::Shutdown) => return Ok(()),
            Some(Input::Neighbour(m)) => agent.on_neighbor_message(&m),
            Some(Input::Measurement(m)) => {
                // The target-sim measures tick k only when every agent in step has finished
                // k-1: a measurement ahead of this agent means the run went on without it (it
                // was restarted, or cut off). It joins again at that tick.
                let behind = agent.tick().0 == 0 || m.tick > agent.tick().0;
                if behind {
                    tracing::warn!(agent = id, at = agent.tick().0, to = m.tick, "the run is ahead: joining it at tick {}", m.tick);
                    agent.rejoin(Tick(m.tick));
                    // Cut off, it saw its neighbours leave; those present now are waited for
                    // again from the rejoined tick on.
                    for &j in &neighbours {
                        agent.set_neighbour_alive(AgentId(j), present.contains(&j));
                    }
                    pending_measurements.retain(|t, _| *t >= m.tick);
                    pending_injections.retain(|t, _| *t >= m.tick);
                }
                if m.tick >= agent.tick().0 {
                    pending_measurements.insert(m.tick, m);
                } else {
                    drops.record("late measurement", &format_args!("tick {} while at tick {}", m.tick, agent.tick()));
                }
            }
            Some(Input::Injection(i)) => {
                if i.tick == agent.tick().0 && agent.stage() == 0 && !agent.needs_measurement() {
                    agent.on_injection(Tick(i.tick), &i.values);
                } else if i.tick >= agent.tick().0 {
                    pending_injections.entry(i.tick).or_default().push(i.values);
                } else {
                    drops.record("late injection", &format_args!("tick {} while at tick {}", i.tick, agent.tick()));
                }
            }
            Some(Input::Presence(Presence::Left(Role::Agent, Some(j)))) => {
                present.remove(&j);
                if neighbours.contains(&j) {
                    tracing::info!(agent = id, neighbour = j, tick = agent.tick().0, "neighbour left");
                    agent.set_neighbour_alive(AgentId(j), false);
                }
            }
            // A neighbour that comes back is waited for again once its messages are in step
            // (the core sees to that); its token alone says nothing about where it is.
            Some(Input::Presence(Presence::Joined(Role::Agent, Some(j)))) => {
                if present.insert(j) && neighbours.contains(&j) {
                    tracing::info!(agent = id, neighbour = j, tick = agent.tick().0, "neighbour present again");
                }
            }
            Some(Input::Presence(_)) => {}
        }
    }
}
