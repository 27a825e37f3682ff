//! cotrack-attacker: false data injection, scripted (the scenario's attack, drawn from the
//! seed exactly as `cotrack sim` draws it) and live (`cotrack attack start|stop`). For each
//! tick the target-sim announces, it publishes each victim's injected data on the victim's
//! measurement channel, then tells the target-sim how many samples each victim gets (with
//! sensors outside the project, the run's clock starts each tick instead). It logs
//! the ground truth for the orchestrator; no agent ever sees it.
//!
//! `cotrack-attacker --deployment run/deployment.json -e tcp/127.0.0.1:7447`

use anyhow::Result;
use clap::Parser;
use cotrack_core::algorithm::Algorithm;
use cotrack_core::attack::{AttackPlan, Episode};
use cotrack_core::ids::{AgentId, Tick};
use cotrack_net::deployment::Deployment;
use cotrack_net::keys::{Keys, Role};
use cotrack_net::messages::{self, Announce, AttackCommand, AttackLogMsg, Drops, InjectionMsg, TickStart};
use cotrack_net::presence;
use cotrack_net::ProcessArgs;
use cotrack_net::ZenohResultExt;
use std::sync::Arc;
use tokio::sync::mpsc::unbounded_channel;

#[derive(Parser)]
#[command(
    name = "cotrack-attacker",
    version,
    about = "The cotrack attacker: scripted and live false data injection on agents' measurement channels."
)]
struct Args {
    #[command(flatten)]
    process: ProcessArgs,
}

enum Input {
    Tick(u32),
    Command(AttackCommand),
    Shutdown,
}

mod direction {
    use cotrack_core::rng::{self, Stream};
    use rand_distr::{Distribution, StandardNormal};

    /// A unit direction for a live attack given without one, drawn from (seed, agent, tick).
    pub fn random(seed: u64, agent: u32, tick: u32) -> [f64; 3] {
        let mut r = rng::cell(seed, Stream::AttackPlan, u64::from(agent), u64::from(tick));
        loop {
            let v: [f64; 3] =
                [StandardNormal.sample(&mut r), StandardNormal.sample(&mut r), StandardNormal.sample(&mut r)];
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if norm > 1e-9 {
                return [v[0] / norm, v[1] / norm, v[2] / norm];
            }
        }
    }
}

fn main() -> std::process::ExitCode {
    cotrack_net::small_zenoh_runtime();
    cotrack_net::logging::init("info");
    let args = Args::parse();
    cotrack_net::process::run_main("cotrack-attacker", args.process.die_with_parent, || run(args))
}

/// Live commands received since the last tick become episodes from the next tick on.
fn apply(command: AttackCommand, tick: u32, agents: u32, seed: u64, live: &mut Vec<Episode>) {
    match command {
        AttackCommand::Start { agents: victims, magnitude, shape, direction, ticks } => {
            for agent in victims.into_iter().map(|a| a.0).filter(|a| *a < agents) {
                let direction = direction.unwrap_or_else(|| direction::random(seed, agent, tick));
                let last = ticks.map_or(u32::MAX, |t| tick.saturating_add(t.max(1) - 1));
                tracing::info!(agent, onset = tick, last, magnitude, ?shape, "live attack starts");
                live.push(Episode { agent, first: tick, last, magnitude, direction, shape, ramp_ticks: 20 });
            }
        }
        AttackCommand::Stop { agents: victims } => {
            for e in live
                .iter_mut()
                .filter(|e| e.last >= tick && (victims.is_empty() || victims.contains(&AgentId(e.agent))))
            {
                tracing::info!(agent = e.agent, last = tick - 1, "live attack stops");
                e.last = tick.saturating_sub(1);
            }
            live.retain(|e| e.last >= e.first);
        }
    }
}

/// Tick k in the middle of its window (`start + (k - 1/2) dt`, Unix seconds): the injection
/// reaches the victim while the window is open, and waits in its node for the tick.
async fn clock_ticks(start: f64, dt: f64, tx: tokio::sync::mpsc::UnboundedSender<Input>) {
    let unix_now =
        || std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
    let mut k = (((unix_now() - start) / dt).floor().max(0.0) as u32) + 1;
    loop {
        let at = start + (f64::from(k) - 0.5) * dt;
        let wait = at - unix_now();
        if wait > 0.0 {
            tokio::time::sleep(std::time::Duration::from_secs_f64(wait)).await;
        }
        if tx.send(Input::Tick(k)).is_err() {
            return;
        }
        k += 1;
    }
}

async fn run(args: Args) -> Result<()> {
    let deployment = Deployment::load(&args.process.deployment)?;
    let session = cotrack_net::open(&args.process.zenoh).await?;
    let outcome = serve(&deployment, &session).await;
    // Closing writes what is still queued onto the wire (zenoh drains its transmission
    // pipeline on close): no sleep before it.
    session.close().await.doing(|| "closing the session".into())?;
    outcome
}

/// Everything between opening the session and closing it; returns on the run's end, its
/// shutdown message, SIGTERM or SIGINT.
async fn serve(deployment: &Deployment, session: &zenoh::Session) -> Result<()> {
    let config = deployment.config.clone();
    let keys = Keys::new(&deployment.run)?;
    let n = deployment.agents();
    let scripted = AttackPlan::draw(&config, deployment.seed);
    let mut live =
        AttackPlan { seed: deployment.seed, episodes: Vec::new(), stealth: cotrack_core::attack::Stealth::of(&config) };
    let geometries = (0..n).map(|i| deployment.geometry(i)).collect::<Result<Vec<_>>>()?;
    let drops = Arc::new(Drops::default());
    let run_id = deployment.run.clone();
    let (tx, mut rx) = unbounded_channel();
    let stop = tx.clone();
    cotrack_net::process::on_terminate(move || {
        let _ = stop.send(Input::Shutdown);
    })?;
    let t = tx.clone();
    let _ticks = cotrack_net::subscribe(session, keys.tick(), run_id.clone(), drops.clone(), move |m: TickStart, _| {
        let _ = t.send(Input::Tick(m.tick.0));
        Ok(())
    })
    .await?;
    // With sensors outside the project no target-sim starts ticks: the run's clock does.
    let _clock = deployment.sensor_clock().map(|(start, dt)| tokio::spawn(clock_ticks(start, dt, tx.clone())));
    let t = tx.clone();
    let _commands = cotrack_net::subscribe(
        session,
        keys.attack_control(),
        run_id.clone(),
        drops.clone(),
        move |c: AttackCommand, _| {
            let _ = t.send(Input::Command(c));
            Ok(())
        },
    )
    .await?;
    let t = tx.clone();
    let _control = cotrack_net::on_shutdown(session, &keys, drops.clone(), move || {
        let _ = t.send(Input::Shutdown);
    })
    .await?;
    let mut injection_out = Vec::with_capacity(n as usize);
    for i in 0..n {
        injection_out.push(cotrack_net::publisher(session, keys.injection(i)).await?);
    }
    let announce_out = cotrack_net::publisher(session, keys.announce()).await?;
    let log_out = cotrack_net::publisher(session, keys.attack_log()).await?;
    let _token = presence::announce(session, &keys, Role::Attacker, None).await?;
    let mut commands = Vec::new();
    while let Some(input) = rx.recv().await {
        let k = match input {
            Input::Shutdown => break,
            Input::Command(c) => {
                commands.push(c);
                continue;
            }
            Input::Tick(k) => k,
        };
        for command in commands.drain(..) {
            apply(command, k, n, deployment.seed, &mut live.episodes);
        }
        let mut counts = Vec::new();
        let mut attacked = Vec::new();
        for i in 0..n {
            let geometry = &geometries[i as usize];
            // The dkf observes its own range; Algorithms 1 and 2 the rows of eq. 3-4.
            let inject = |plan: &AttackPlan| match deployment.algorithm {
                Algorithm::Dkf => plan.range_injection(i, k),
                _ => plan.injection(i, k, geometry),
            };
            let mut values: Option<Vec<f64>> = inject(&scripted);
            if let Some(extra) = inject(&live) {
                match values.as_mut() {
                    Some(v) => v.iter_mut().zip(&extra).for_each(|(a, b)| *a += b),
                    None => values = Some(extra),
                }
            }
            let Some(values) = values else { continue };
            if values.iter().any(|v| *v != 0.0) {
                attacked.push(AgentId(i));
            }
            injection_out[i as usize]
                .put(messages::encode(&run_id, &InjectionMsg { agent: AgentId(i), tick: Tick(k), values })?)
                .await
                .doing(|| format!("publishing tick {k}'s injection for agent {i}"))?;
            counts.push((AgentId(i), 1));
        }
        announce_out
            .put(messages::encode(&run_id, &Announce { tick: Tick(k), counts })?)
            .await
            .doing(|| format!("announcing tick {k}"))?;
        log_out
            .put(messages::encode(&run_id, &AttackLogMsg { tick: Tick(k), attacked })?)
            .await
            .doing(|| format!("logging tick {k}'s attacks"))?;
        live.episodes.retain(|e| e.last >= k);
    }
    Ok(())
}
