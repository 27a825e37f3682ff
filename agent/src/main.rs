//! cotrack-agent: agents of the network in a process, one (`--id`) or several (`--ids`, an
//! agent host). A thin zenoh shell around `cotrack_core::agent::Agent`: it subscribes to each
//! agent's measurement, injection channel and neighbours, feeds what arrives to the core's
//! `Node` with the clock's reading, publishes what it hands back, and wakes it when it asks.
//! With external measurements it takes each agent's ranges from its sensor's `range/<i>`
//! instead, and the node bins them into ticks on the run's shared clock. With `--ros2` in the
//! deployment each agent is also a ROS 2 node publishing its estimate and detector.
//! Deadlines, buffering, rejoining and faults are the node's: the simulator runs the same code.
//! This shell computes and decides nothing itself.
//!
//! `cotrack-agent --id 5 --deployment run/deployment.json -e tcp/127.0.0.1:7447`
//! `cotrack-agent --ids 0..=9 --deployment run/deployment.json --credentials run/secrets -e ...`

mod host;
mod link;
mod ros2_out;

use anyhow::{bail, Result};
use clap::Parser;
use cotrack_core::wire::NeighborMessage;
use cotrack_net::agent_ids::AgentIds;
use cotrack_net::deployment::Deployment;
use cotrack_net::messages::{ByzantineCommand, InjectionMsg, MeasurementMsg, RangeMsg};
use cotrack_net::presence::Presence;
use cotrack_net::ProcessArgs;
use std::sync::mpsc::channel;

#[derive(Parser)]
#[command(
    name = "cotrack-agent",
    version,
    about = "cotrack agents over zenoh, each talking only with its neighbours: one per process (--id) or several in one host process (--ids)."
)]
struct Args {
    /// This agent's id (0-based).
    #[arg(long, required_unless_present = "ids", conflicts_with = "ids")]
    id: Option<u32>,
    /// Run several agents in this process, e.g. 0..=9 or 0,4,7..=9 (Rust's ranges): each its own
    /// agent with its own zenoh session, credential and keys; hosted neighbours exchange in
    /// memory, with no router hop. With --credentials, give the directory holding each agent's
    /// agent-<id>.json.
    #[arg(long, value_name = "IDS")]
    ids: Option<AgentIds>,
    #[command(flatten)]
    process: ProcessArgs,
}

/// What reaches the host's thread; `usize` is the hosted agent's slot.
pub enum Input {
    Neighbour(usize, NeighborMessage),
    Measurement(usize, MeasurementMsg),
    Injection(usize, InjectionMsg),
    /// A reading of the agent's own sensor (runs with external measurements).
    Range(usize, RangeMsg),
    Byzantine(usize, ByzantineCommand),
    Presence(Presence),
    Shutdown,
}

fn main() -> std::process::ExitCode {
    cotrack_net::small_zenoh_runtime();
    cotrack_net::logging::init("warn");
    let args = Args::parse();
    cotrack_net::process::run_main("cotrack-agent", args.process.die_with_parent, || run(args))
}

async fn run(args: Args) -> Result<()> {
    let deployment = Deployment::load(&args.process.deployment)?;
    let ids: Vec<u32> = match (&args.ids, args.id) {
        (Some(ids), _) => ids.ids().to_vec(),
        (None, Some(id)) => vec![id],
        (None, None) => bail!("name the agents: --id N or --ids 0..=9"),
    };
    if let Some(&missing) = ids.iter().find(|&&i| i >= deployment.agents()) {
        return Err(cotrack_net::process::BadInput(format!(
            "agent {missing} does not exist: the deployment has agents 0..{}",
            deployment.agents()
        ))
        .into());
    }
    let (tx, rx) = channel();
    let stop = tx.clone();
    cotrack_net::process::on_terminate(move || {
        let _ = stop.send(Input::Shutdown);
    })?;
    let mut host = host::Host::open(deployment, &ids, &args.process.zenoh, &tx).await?;
    let outcome = host.serve(&rx);
    let closed = host.close().await;
    outcome.and(closed)
}
