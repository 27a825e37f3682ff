//! The agents of one process, each its own core `Node` with its own session ([`Link`]). One
//! thread drives them all: it feeds each node what arrives for it with the clock's reading,
//! hands a message from one hosted agent to another hosted neighbour in memory (a queue, no
//! router hop) and publishes it over zenoh only for neighbours elsewhere, and wakes each node
//! when it asks. The nodes' sums run in ascending neighbour id whatever the arrival order, so
//! a host gives the simulator's bits as one process per agent does.

use crate::link::Link;
use crate::Input;
use anyhow::{Context, Result};
use cotrack_core::agent::{Agent, Event};
use cotrack_core::byzantine::Liar;
use cotrack_core::ids::AgentId;
use cotrack_core::node::{MeasurementInput, Node, Notice, WhenBehind};
use cotrack_core::sensor::{RangeReading, SensorClock};
use cotrack_core::wire::NeighborMessage;
use cotrack_net::deployment::{Deployment, TickMode};
use cotrack_net::keys::{Keys, Role};
use cotrack_net::messages::{self, AgentReport, ByzantineCommand, RangeMsg, TickReportMsg};
use cotrack_net::presence::Presence;
use cotrack_net::ZenohArgs;
use cotrack_net::ZenohResultExt;
use nalgebra::Vector3;
use std::collections::{BTreeSet, VecDeque};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};
use zenoh::Wait;

struct Hosted {
    id: u32,
    position: Vector3<f64>,
    node: Node,
    link: Link,
    /// Slots of this agent's neighbours in this process.
    local: Vec<usize>,
    /// Its neighbours in other processes.
    remote: Vec<u32>,
}

pub struct Host {
    deployment: Deployment,
    keys: Keys,
    /// The hosted agents' ids, by slot.
    ids: Vec<u32>,
    agents: Vec<Hosted>,
    epoch: Instant,
    /// Unix seconds at `epoch`: a sensor's stamps are Unix time, the nodes' clock this one.
    epoch_unix_s: f64,
}

impl Host {
    /// Builds the nodes of `ids`, opens a session per agent (with its own credential), and
    /// declares each present once its subscriptions are in place.
    pub async fn open(deployment: Deployment, ids: &[u32], zenoh: &ZenohArgs, tx: &Sender<Input>) -> Result<Host> {
        let keys = Keys::new(&deployment.run)?;
        let faults = deployment.config.faults.plan(deployment.seed);
        let slot_of = |j: u32| ids.iter().position(|&i| i == j);
        let (epoch, epoch_unix_s) = (Instant::now(), unix_now_s());
        let sensor_clock = deployment.sensor_clock().map(|(start_unix_s, dt)| {
            // A range beyond ten box diagonals is no range of this world.
            let max_range_m = 10.0 * deployment.config.box_size * 3f64.sqrt();
            SensorClock::new(start_unix_s - epoch_unix_s, dt, max_range_m)
        });
        let mut agents = Vec::with_capacity(ids.len());
        for (slot, &id) in ids.iter().enumerate() {
            let setup = deployment.agent_setup(id)?;
            let position = setup.position;
            let neighbours: Vec<u32> = setup.neighbours.iter().map(|n| n.id.0).collect();
            let local: Vec<usize> = neighbours.iter().filter_map(|&j| slot_of(j)).collect();
            let remote: Vec<u32> = neighbours.iter().copied().filter(|&j| slot_of(j).is_none()).collect();
            let agent = Agent::new(setup).with_context(|| format!("agent {id}"))?;
            let mut node = Node::new(agent, Duration::from_millis(deployment.round_timeout_ms), faults.clone());
            if deployment.mode == TickMode::Realtime {
                node.set_when_behind(WhenBehind::FinishThenNewest);
            }
            if let Some(clock) = sensor_clock {
                node.set_sensor_clock(clock);
            }
            let link = Link::open(&zenoh.for_agent(id), &keys, id, slot, &remote, tx, &deployment).await?;
            agents.push(Hosted { id, position, node, link, local, remote });
        }
        if let Some(first) = agents.first_mut() {
            first.link.watch_shutdown(&keys, tx).await?;
        }
        for hosted in &mut agents {
            // Neighbours in this process are there as long as it is.
            for j in hosted.local.clone() {
                let neighbour = AgentId(ids[j]);
                hosted.node.handle_presence(Duration::ZERO, neighbour, true);
            }
            hosted.link.announce(&keys, hosted.id).await?;
        }
        Ok(Host { deployment, keys, ids: ids.to_vec(), agents, epoch, epoch_unix_s })
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// Runs the agents until the run's last tick (then lingers, see [`Host::linger`]), the
    /// run's shutdown or SIGTERM.
    pub fn serve(&mut self, rx: &Receiver<Input>) -> Result<()> {
        // Start-up barrier: a put before a neighbour has subscribed is lost, and a neighbour
        // announces itself only after subscribing. The same holds for the target-sim, which
        // starts tick 1 only once it has every agent's one `Started` report: containers start in
        // any order, and an agent done with start-up before the target-sim subscribed would hold
        // the run at tick 0 for good. (A transport matter: the node's messages wait in it.)
        // Sensors are not waited for: their ticks are the clock's, and a silent one is a run of
        // ticks without a measurement.
        let mut target_sim = self.deployment.sensor_clock().is_some();
        while !(target_sim && self.agents.iter().all(|a| a.node.all_neighbours_present())) {
            match rx.recv().ok() {
                Some(Input::Presence(Presence::Joined(Role::TargetSim, _))) => target_sim = true,
                Some(Input::Presence(Presence::Left(Role::TargetSim, _))) => target_sim = false,
                Some(Input::Presence(p)) => self.presence(p),
                Some(Input::Shutdown) | None => return Ok(()),
                // Neighbours that are already running may send their start-up rounds early.
                Some(Input::Neighbour(slot, m)) => {
                    let now = self.now();
                    self.agents[slot].node.handle_neighbour(now, &m);
                }
                Some(_) => {}
            }
        }
        let now = self.now();
        for hosted in &mut self.agents {
            while hosted.node.poll_notice().is_some() {}
            tracing::info!(
                agent = hosted.id,
                "all {} neighbours and the {} present",
                hosted.local.len() + hosted.remote.len(),
                if self.deployment.sensor_clock().is_some() { "run's clock" } else { "target-sim" }
            );
            hosted.node.start(now);
        }
        let last_tick = self.deployment.ticks;
        loop {
            self.flush()?;
            if let Some(k) = last_tick {
                if self.agents.iter().all(|a| a.node.tick().0 > k) {
                    self.linger(rx);
                    return Ok(());
                }
            }
            // The loop blocks this thread (block_on's, not the runtime's worker): a callback's
            // message reaches the node with no task wake-up in between. Whatever is queued is
            // handled before a deadline: recv_timeout returns it at once.
            let wake = self.agents.iter().filter_map(|a| a.node.poll_timeout()).min();
            let input = match wake {
                Some(at) => match rx.recv_timeout(at.saturating_sub(self.now())) {
                    Ok(input) => Some(input),
                    Err(RecvTimeoutError::Timeout) => {
                        let now = self.now();
                        for hosted in &mut self.agents {
                            if hosted.node.poll_timeout().is_some_and(|t| t <= now) {
                                hosted.node.handle_timeout(now);
                            }
                        }
                        continue;
                    }
                    Err(RecvTimeoutError::Disconnected) => None,
                },
                None => rx.recv().ok(),
            };
            let now = self.now();
            match input {
                None | Some(Input::Shutdown) => return Ok(()),
                Some(Input::Neighbour(slot, m)) => self.agents[slot].node.handle_neighbour(now, &m),
                Some(Input::Measurement(slot, m)) => {
                    let input = MeasurementInput {
                        tick: m.tick,
                        measurement: Some(m.measurement),
                        sigma_m: None,
                        injections_expected: m.injections_expected,
                    };
                    self.agents[slot].node.handle_measurement(now, input);
                }
                Some(Input::Injection(slot, i)) => self.agents[slot].node.handle_injection(now, i.tick, &i.values),
                Some(Input::Range(slot, r)) => self.sensed(slot, now, &r),
                Some(Input::Byzantine(slot, command)) => self.compromise(slot, command),
                Some(Input::Presence(p)) => self.presence(p),
            }
        }
    }

    /// A sensor's reading, its Unix stamp put on the nodes' clock; one refused is counted (in
    /// the agent's drops, which its reports carry) and its first of a kind logged.
    fn sensed(&mut self, slot: usize, now: Duration, r: &RangeMsg) {
        let reading = RangeReading { t_s: r.t - self.epoch_unix_s, range_m: r.range_m, sigma_m: r.sigma_m };
        let hosted = &mut self.agents[slot];
        if let Err(why) = hosted.node.handle_range(now, reading) {
            let detail = format!(
                "agent {}: a range of {} m stamped {:.3} s, at {:.3} s",
                hosted.id,
                r.range_m,
                r.t,
                self.epoch_unix_s + now.as_secs_f64()
            );
            hosted.link.drops.record(&format!("range_{}", why.name()), &detail);
        }
    }

    fn presence(&mut self, presence: Presence) {
        let now = self.now();
        let (id, present) = match presence {
            Presence::Joined(Role::Agent, Some(j)) => (j, true),
            Presence::Left(Role::Agent, Some(j)) => (j, false),
            _ => return,
        };
        for hosted in &mut self.agents {
            // A hosted neighbour's token says nothing the host does not know.
            if hosted.remote.contains(&id) {
                hosted.node.handle_presence(now, AgentId(id), present);
            }
        }
    }

    fn compromise(&mut self, slot: usize, command: ByzantineCommand) {
        let hosted = &mut self.agents[slot];
        let id = hosted.id;
        let liar = match command {
            ByzantineCommand::Start(lie) => {
                if let Err(error) = lie.check() {
                    tracing::warn!(agent = id, %error, "ignored a compromise command that no agent can carry out");
                    return;
                }
                let onset = hosted.node.tick().0 + 1;
                tracing::warn!(
                    agent = id,
                    strategy = lie.strategy.name(),
                    magnitude = lie.magnitude,
                    onset,
                    "compromised live: lying from the next tick on"
                );
                let lie = lie.as_config(onset);
                Some(Liar::live(&self.deployment.config, &lie, self.deployment.seed, id, hosted.position))
            }
            ByzantineCommand::Stop => {
                tracing::warn!(agent = id, "no longer compromised");
                None
            }
        };
        hosted.node.set_liar(liar);
    }

    /// Hands over what every node emitted, until none has anything left: messages to hosted
    /// neighbours go into their nodes at once (which may make those emit in turn).
    fn flush(&mut self) -> Result<()> {
        let mut in_memory: VecDeque<(usize, NeighborMessage)> = VecDeque::new();
        loop {
            for slot in 0..self.agents.len() {
                self.emit(slot, &mut in_memory)?;
            }
            if in_memory.is_empty() {
                return Ok(());
            }
            while let Some((to, message)) = in_memory.pop_front() {
                let now = self.now();
                self.agents[to].node.handle_neighbour(now, &message);
            }
        }
    }

    fn emit(&mut self, slot: usize, in_memory: &mut VecDeque<(usize, NeighborMessage)>) -> Result<()> {
        let (ids, run) = (&self.ids, self.deployment.run.as_str());
        let hosted = &mut self.agents[slot];
        let id = hosted.id;
        while let Some(message) = hosted.node.poll_transmit() {
            for &to in &hosted.local {
                in_memory.push_back((to, message.clone()));
            }
            // Only agents read agent keys: with every neighbour hosted here, nobody would.
            if !hosted.remote.is_empty() {
                let bytes = messages::encode(run, &message)?;
                hosted.link.out.put(bytes).wait().doing(|| format!("agent {id} publishing tick {}", message.tick.0))?;
            }
        }
        while let Some((to, message)) = hosted.node.poll_directed() {
            if let Some(local) = ids.iter().position(|&i| i == to.0).filter(|s| hosted.local.contains(s)) {
                in_memory.push_back((local, message));
                continue;
            }
            let bytes = messages::encode(run, &message)?;
            hosted
                .link
                .session
                .put(self.keys.neighbour_to(id, to.0), bytes)
                .wait()
                .doing(|| format!("agent {id} sending tick {} to {}", message.tick.0, to.0))?;
        }
        while let Some(event) = hosted.node.poll_event() {
            let report = match event {
                Event::Started { f_hat } => AgentReport::Started { agent: AgentId(id), f_hat },
                Event::Tick(r) => {
                    let node = &mut hosted.node;
                    let report = TickReportMsg {
                        agent: AgentId(id),
                        tick: r.tick,
                        estimate: r.estimate.into(),
                        statistic: r.statistic,
                        threshold: r.threshold,
                        flagged: r.flagged,
                        gain: r.gain,
                        mismatch_used: r.mismatch_used,
                        error_bound: r.error_bound,
                        messages_missed: r.messages_missed,
                        dropped: node.stats().dropped_total() + hosted.link.drops.total(),
                        stages_short: node.stats().stages_timed_out,
                        round_us: node.take_round_us(),
                        max_rss_kib: max_rss_kib(),
                        missed_total: node.stats().messages_missed,
                        fault_lost: node.fault_stats().lost,
                        fault_delayed: node.fault_stats().delayed,
                        suspects: r.suspects.clone(),
                        lying: node.agent().lies_at(r.tick),
                        lying_since: node.agent().lying_since(r.tick),
                        reacquired: r.reacquired,
                        covariance: r.covariance.as_deref().copied(),
                        unmeasured_total: node.stats().measurements_missing,
                    };
                    if let Some(ros2) = &mut hosted.link.ros2 {
                        ros2.publish(&report, unix_now_ns())?;
                    }
                    AgentReport::Tick(report)
                }
            };
            hosted
                .link
                .reports
                .put(messages::encode(run, &report)?)
                .wait()
                .doing(|| format!("agent {id} reporting"))?;
        }
        while let Some(notice) = hosted.node.poll_notice() {
            log_notice(id, &notice);
            if let Notice::Gap(gap) = notice {
                let report =
                    AgentReport::Gap { agent: AgentId(id), first: gap.first, last: gap.last, cause: gap.cause };
                hosted
                    .link
                    .reports
                    .put(messages::encode(run, &report)?)
                    .wait()
                    .doing(|| format!("agent {id} reporting a gap"))?;
            }
        }
        Ok(())
    }

    /// After their last tick the agents stay until the run's shutdown, until every neighbour
    /// elsewhere has gone, or 10 s: a neighbour still in that tick would otherwise see their
    /// liveliness tokens vanish before their last round messages arrive (a token can overtake
    /// them, through another router most of all), stop waiting and close a stage without them.
    fn linger(&self, rx: &Receiver<Input>) {
        let until = Instant::now() + Duration::from_secs(10);
        let elsewhere: BTreeSet<u32> = self.agents.iter().flat_map(|a| a.remote.iter().copied()).collect();
        let mut gone = BTreeSet::new();
        while gone.len() < elsewhere.len() {
            match rx.recv_timeout(until.saturating_duration_since(Instant::now())) {
                Ok(Input::Shutdown) | Err(_) => return,
                Ok(Input::Presence(Presence::Left(Role::Agent, Some(j)))) if elsewhere.contains(&j) => {
                    gone.insert(j);
                }
                Ok(_) => {}
            }
        }
    }

    pub async fn close(self) -> Result<()> {
        let mut first_error = None;
        for hosted in self.agents {
            if let Err(e) = hosted.link.close(hosted.id).await {
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    }
}

fn unix_now_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64)
}

fn unix_now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Peak resident set size of this process, KiB: Linux's VmHWM. Not getrusage's ru_maxrss,
/// which a child inherits from its parent at fork (it reported the growing memory of a long
/// `cotrack bench net` as the agents'); ru_maxrss where /proc is missing.
fn max_rss_kib() -> u64 {
    let high_water = std::fs::read_to_string("/proc/self/status").ok().and_then(|status| {
        let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
        line.split_whitespace().nth(1)?.parse().ok()
    });
    high_water.unwrap_or_else(|| {
        nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_SELF).map_or(0, |u| u.max_rss() as u64)
    })
}

fn log_notice(id: u32, notice: &Notice) {
    match notice {
        Notice::StageDeadline { tick, stage, without } => {
            tracing::warn!(agent = id, tick = tick.0, stage, "stage deadline: closing without {without:?}")
        }
        Notice::Rejoined { from, to } => tracing::warn!(
            agent = id,
            at = from.0,
            to = to.0,
            "the run is ahead: joining it at tick {} ({} skipped)",
            to.0,
            to.0.saturating_sub(from.0.max(1))
        ),
        Notice::NeighbourLeft { neighbour, tick } => {
            tracing::info!(agent = id, neighbour = neighbour.0, tick = tick.0, "neighbour left")
        }
        Notice::NeighbourPresent { neighbour, tick } => {
            tracing::info!(agent = id, neighbour = neighbour.0, tick = tick.0, "neighbour present")
        }
        Notice::Gap(gap) => tracing::warn!(
            agent = id,
            first = gap.first.0,
            last = gap.last.0,
            cause = gap.cause.name(),
            "went on without ticks {}..={}",
            gap.first.0,
            gap.last.0
        ),
    }
}
