//! Collecting a distributed run over zenoh: every agent's per-tick report, the target-sim's
//! log of each tick (true state and measurements) and the attacker's ground truth, plus who
//! is present. `cotrack run` keeps everything and turns it into the same result files as
//! `cotrack sim`; the `cotrack up` collector keeps running sums and answers `cotrack status`.

use anyhow::Result;
use cotrack_core::faults::FaultPlan;
use cotrack_core::ids::{AgentId, Tick};
use cotrack_core::metrics;
use cotrack_core::ncv::State;
use cotrack_core::node::Gap;
use cotrack_net::keys::{Keys, Role};
use cotrack_net::messages::{self, AgentReport, AttackLogMsg, Drops, Rejoin, Status, TickReportMsg, TruthMsg};
use cotrack_net::presence::{self, Presence};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::Notify;

/// How long the collector waits for more reports once the target-sim has gone without the
/// last tick complete (agents that died with it never report): far above a tick's time.
pub const QUIET_AFTER_TARGET_SIM: std::time::Duration = std::time::Duration::from_secs(2);

/// The ticks `Status::recent_msee_pos` averages over: one second at the default dt.
pub const RECENT_TICKS: u32 = 10;

/// How many ticks an agent's latest report may be behind the newest and still say what it is
/// now (flagged, lying, suspecting): one second at the default dt, as `RECENT_TICKS`. Slower
/// than dt, agents skip ticks, not all the same ones: with 1 tick `status` left a flagged
/// victim out of 3 of 6 answers on two loaded cores, with 3 out of 2 of 12. A dead agent
/// leaves `alive` at once; its last report ages out of these lists within a second.
const FRESH_TICKS: u32 = 10;

#[derive(Debug, Default)]
pub struct Collected {
    pub reports: BTreeMap<(u32, u32), TickReportMsg>,
    pub started: BTreeSet<u32>,
    pub truth: BTreeMap<u32, TruthMsg>,
    pub attacked: BTreeMap<u32, Vec<u32>>,
    /// Agents present now.
    pub present: BTreeSet<u32>,
    /// Agents that left, with the last tick they reported.
    pub left: BTreeMap<u32, u32>,
    pub target_sim_present: bool,
    pub target_sim_seen: bool,
    /// The latest tick the target-sim started (its log's tick).
    pub network_tick: u32,
    pub rejoins: Vec<Rejoin>,
    /// Every run of ticks an agent said it went on without, by agent and first tick.
    pub gaps: BTreeMap<(u32, u32), Gap>,
    /// Per agent, the latest tick it is done with: reported, or gone without in a gap.
    done_through: BTreeMap<u32, u32>,
    /// The run's faults: the ticks an outage silences an agent for it will never report.
    pub faults: Option<FaultPlan>,
    /// Per agent flagged in its latest report, the first tick of that run of flags; per agent
    /// under attack at the attacker's latest logged tick, the first tick of that attack.
    /// (Each comes from one publisher, in order.)
    flagged_since: BTreeMap<u32, u32>,
    attacked_since: BTreeMap<u32, u32>,
    /// Per (suspecting agent, suspect): the first tick of that run of suspicion.
    suspecting_since: BTreeMap<(u32, u32), u32>,
    /// Latest report tick per agent, and running sums of squared position error.
    latest: BTreeMap<u32, TickReportMsg>,
    error_sums: BTreeMap<u32, (f64, u64)>,
    /// Keep only the last ticks (for a network that runs for hours).
    window: Option<u32>,
    /// Per agent: the first tick it reported and how many ticks it reported since.
    report_counts: BTreeMap<u32, (u32, u32)>,
    /// When the first tick's log and the latest report arrived (for ticks per second).
    pub first_truth_at: Option<std::time::Instant>,
    pub last_report_at: Option<std::time::Instant>,
    /// The ranges come from sensors outside the project: no truth will come, and a tick is
    /// complete without one.
    pub no_truth: bool,
}

impl Collected {
    fn pair(&mut self, tick: u32, agent: u32) {
        if let (Some(r), Some(t)) = (self.reports.get(&(tick, agent)), self.truth.get(&tick)) {
            let (err, _) = metrics::squared_errors(&State::from(r.estimate), &State::from(t.state));
            let sum = self.error_sums.entry(agent).or_insert((0.0, 0));
            sum.0 += err;
            sum.1 += 1;
        }
    }

    pub(crate) fn on_report(&mut self, report: AgentReport) {
        match report {
            AgentReport::Started { agent, .. } => {
                self.started.insert(agent.0);
            }
            AgentReport::Gap { agent, first, last, cause } => {
                let (agent, first, last) = (agent.0, first.0, last.0);
                // A restarted process knows nothing of what it reported before it died: its
                // gap starts after its last report.
                let first = first.max(self.done_through(agent, 0) + 1);
                if first > last {
                    return;
                }
                self.gaps
                    .insert((agent, first), Gap { agent: AgentId(agent), first: Tick(first), last: Tick(last), cause });
                let done = self.done_through.entry(agent).or_insert(last);
                *done = (*done).max(last);
            }
            AgentReport::Tick(r) => {
                self.last_report_at = Some(std::time::Instant::now());
                let (tick, agent) = (r.tick.0, r.agent.0);
                if let Some(rejoin) =
                    self.rejoins.iter_mut().find(|j| j.agent == agent && j.reported_at.is_none() && tick > j.left_after)
                {
                    rejoin.reported_at = Some(tick);
                }
                // An agent that closes its session at the end removes its liveliness token in
                // the same breath as it sends its last report, and the token can overtake the
                // report: what it reported after "leaving" still counts as reported.
                if let Some(last) = self.left.get_mut(&agent) {
                    *last = (*last).max(tick);
                }
                let count = self.report_counts.entry(agent).or_insert((tick, 0));
                count.0 = count.0.min(tick);
                if r.flagged {
                    self.flagged_since.entry(agent).or_insert(tick);
                } else {
                    self.flagged_since.remove(&agent);
                }
                self.suspecting_since
                    .retain(|(by, suspect), _| *by != agent || r.suspects.contains(&AgentId(*suspect)));
                for suspect in &r.suspects {
                    self.suspecting_since.entry((agent, suspect.0)).or_insert(tick);
                }
                count.1 += 1;
                let done = self.done_through.entry(agent).or_insert(tick);
                *done = (*done).max(tick);
                self.latest.insert(agent, r.clone());
                self.reports.insert((tick, agent), r);
                self.pair(tick, agent);
                self.prune(tick);
            }
        }
    }

    pub(crate) fn on_truth(&mut self, truth: TruthMsg) {
        let tick = truth.tick.0;
        if tick == 1 {
            self.first_truth_at = Some(std::time::Instant::now());
        }
        self.network_tick = self.network_tick.max(tick);
        self.truth.insert(tick, truth);
        let agents: Vec<u32> = self.reports.range((tick, 0)..=(tick, u32::MAX)).map(|((_, a), _)| *a).collect();
        for agent in agents {
            self.pair(tick, agent);
        }
        self.prune(tick);
    }

    pub(crate) fn on_attack_log(&mut self, log: AttackLogMsg) {
        let tick = log.tick.0;
        let attacked: Vec<u32> = log.attacked.iter().map(|a| a.0).collect();
        if self.attacked.last_key_value().is_none_or(|(latest, _)| tick > *latest) {
            self.attacked_since.retain(|agent, _| attacked.contains(agent));
            for agent in &attacked {
                self.attacked_since.entry(*agent).or_insert(tick);
            }
        }
        self.attacked.insert(tick, attacked);
    }

    fn prune(&mut self, tick: u32) {
        if let Some(window) = self.window {
            let keep = tick.saturating_sub(window);
            self.reports.retain(|(t, _), _| *t >= keep);
            self.truth.retain(|t, _| *t >= keep);
            self.attacked.retain(|t, _| *t >= keep);
        }
    }

    pub(crate) fn on_presence(&mut self, p: Presence) {
        match p {
            Presence::Joined(Role::Agent, Some(i)) => {
                self.present.insert(i);
                if let Some(left_after) = self.left.remove(&i) {
                    self.rejoins.push(Rejoin { agent: i, left_after, back_at: self.network_tick, reported_at: None });
                }
            }
            Presence::Left(Role::Agent, Some(i)) => {
                self.present.remove(&i);
                let last = self.latest.get(&i).map_or(0, |r| r.tick.0);
                self.left.insert(i, last);
            }
            Presence::Joined(Role::TargetSim, _) => {
                self.target_sim_present = true;
                self.target_sim_seen = true;
            }
            Presence::Left(Role::TargetSim, _) => self.target_sim_present = false,
            _ => {}
        }
    }

    /// The run of `last` ticks is over: every tick is in, or the target-sim has gone and
    /// nothing more is coming: every present agent has reported the last tick the target-sim
    /// started, with its log and ground truth, or nothing was reported for `quiet`. (Its
    /// liveliness token travels ahead of data on the wire, so its leaving can overtake the
    /// last tick's reports: it stays until they are in, the collector waits for them too.)
    pub fn finished(&self, last: u32, now: std::time::Instant, quiet: std::time::Duration) -> bool {
        if self.tick_complete(last) {
            return true;
        }
        if !self.target_sim_seen || self.target_sim_present {
            return false;
        }
        self.tick_complete(self.network_tick)
            || self.last_report_at.is_none_or(|at| now.saturating_duration_since(at) >= quiet)
    }

    /// The latest tick `agent` is done with (0 before its first report), up to `tick`: the
    /// ticks after its last report that an outage of the run's silences it for count too.
    pub fn done_through(&self, agent: u32, tick: u32) -> u32 {
        let done = self.done_through.get(&agent).copied().unwrap_or(0);
        self.faults.as_ref().map_or(done, |plan| plan.done_through_outages(AgentId(agent), done, tick))
    }

    /// Every agent still present is done with `tick` (reported it, or said it went on without
    /// it), and its log and ground truth are in.
    pub fn tick_complete(&self, tick: u32) -> bool {
        (self.no_truth || self.truth.contains_key(&tick))
            && self.attacked.contains_key(&tick)
            && self.present.iter().all(|a| self.done_through(*a, tick) >= tick)
    }

    /// Over the last `RECENT_TICKS` ticks whose log is in: the mean squared position error of
    /// the reports of agents that did not lie at that tick.
    fn recent_msee_pos(&self) -> Option<f64> {
        let (&last, _) = self.truth.last_key_value()?;
        let from = last.saturating_sub(RECENT_TICKS - 1);
        let (sum, count) = self
            .reports
            .range((from, 0)..=(last, u32::MAX))
            .filter(|(_, r)| !r.lying)
            .filter_map(|((tick, _), r)| {
                Some(metrics::squared_errors(&State::from(r.estimate), &State::from(self.truth.get(tick)?.state)).0)
            })
            .fold((0.0, 0u32), |(s, n), e| (s + e, n + 1));
        (count > 0).then(|| sum / f64::from(count))
    }

    pub fn status(&self, run: &str, mode: &str, agents: u32, dropped: u64) -> Status {
        let tick = self.latest.values().map(|r| r.tick.0).max().unwrap_or(0);
        let means: Vec<f64> = self.error_sums.values().filter(|(_, n)| *n > 0).map(|(s, n)| s / *n as f64).collect();
        let flagged: Vec<u32> =
            self.latest.values().filter(|r| r.flagged && r.tick.0 + FRESH_TICKS >= tick).map(|r| r.agent.0).collect();
        let fresh_honest: BTreeSet<u32> =
            self.latest.values().filter(|r| r.tick.0 + FRESH_TICKS >= tick && !r.lying).map(|r| r.agent.0).collect();
        let suspected: BTreeSet<u32> =
            fresh_honest.iter().flat_map(|a| self.latest[a].suspects.iter().map(|s| s.0)).collect();
        let suspected: Vec<u32> = suspected.into_iter().collect();
        let byzantine: Vec<u32> =
            self.latest.values().filter(|r| r.lying && r.tick.0 + FRESH_TICKS >= tick).map(|r| r.agent.0).collect();
        Status {
            run: run.to_string(),
            mode: mode.to_string(),
            tick,
            agents,
            alive: self.present.iter().copied().collect(),
            flagged_since: flagged.iter().filter_map(|a| Some((*a, *self.flagged_since.get(a)?))).collect(),
            flagged,
            attacked_since: self.attacked_since.iter().map(|(a, t)| (*a, *t)).collect(),
            attacked: self.attacked.get(&tick).cloned().unwrap_or_default(),
            suspected_since: suspected
                .iter()
                .filter_map(|s| Some((*s, self.suspected_since(*s, &fresh_honest)?)))
                .collect(),
            suspected,
            byzantine_since: byzantine.iter().filter_map(|a| Some((*a, self.latest.get(a)?.lying_since?.0))).collect(),
            byzantine,
            running_msee_pos: (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64),
            recent_msee_pos: self.recent_msee_pos(),
            dropped_messages: dropped + self.latest.values().map(|r| r.dropped).sum::<u64>(),
            ground_truth: !self.no_truth,
            ticks_unmeasured: self.latest.values().map(|r| r.unmeasured_total).sum(),
            reported: self.latest.values().map(|r| (r.agent.0, r.tick.0)).collect(),
            rejoins: self.rejoins.clone(),
            network_tick: self.network_tick,
            skipped: self.skipped(),
            consensus_ms: {
                let mut ms: Vec<f64> = self
                    .latest
                    .values()
                    .filter(|r| !r.round_us.is_empty())
                    .map(|r| r.round_us.iter().map(|u| f64::from(*u)).sum::<f64>() / 1000.0)
                    .collect();
                ms.sort_by(f64::total_cmp);
                (!ms.is_empty()).then(|| ms[ms.len() / 2])
            },
        }
    }

    /// The earliest tick from which one of `by` has suspected `suspect` without a break.
    fn suspected_since(&self, suspect: u32, by: &BTreeSet<u32>) -> Option<u32> {
        self.suspecting_since.iter().filter(|((a, s), _)| *s == suspect && by.contains(a)).map(|(_, t)| *t).min()
    }

    /// Ticks each agent did not report between its first report and its latest (only agents
    /// that skipped some): a realtime agent that cannot keep up with dt skips ticks.
    pub fn skipped(&self) -> Vec<(u32, u32)> {
        self.report_counts
            .iter()
            .filter_map(|(agent, (first, count))| {
                let latest = self.latest.get(agent)?.tick.0;
                let missing = (latest - first + 1).saturating_sub(*count);
                (missing > 0).then_some((*agent, missing))
            })
            .collect()
    }
}

/// Subscriptions feeding a shared `Collected`.
pub struct Collector {
    pub data: Arc<Mutex<Collected>>,
    pub changed: Arc<Notify>,
    pub drops: Arc<Drops>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _presence: zenoh::pubsub::Subscriber<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

impl Collector {
    /// `window`: keep only this many recent ticks (None: everything).
    pub async fn start(session: &zenoh::Session, keys: &Keys, window: Option<u32>) -> Result<Collector> {
        let data = Arc::new(Mutex::new(Collected { window, ..Collected::default() }));
        let changed = Arc::new(Notify::new());
        let drops = Arc::new(Drops::default());
        let run = keys.run().to_string();
        let mut subscribers = Vec::new();
        let (d, c) = (data.clone(), changed.clone());
        subscribers.push(
            cotrack_net::subscribe(
                session,
                keys.all_reports(),
                run.clone(),
                drops.clone(),
                move |r: AgentReport, key| {
                    messages::check_sender(Keys::agent_of(key), r.agent())?;
                    d.lock().unwrap_or_else(|p| p.into_inner()).on_report(r);
                    c.notify_waiters();
                    Ok(())
                },
            )
            .await?,
        );
        let (d, c) = (data.clone(), changed.clone());
        subscribers.push(
            cotrack_net::subscribe(session, keys.truth(), run.clone(), drops.clone(), move |t: TruthMsg, _| {
                d.lock().unwrap_or_else(|p| p.into_inner()).on_truth(t);
                c.notify_waiters();
                Ok(())
            })
            .await?,
        );
        let (d, c) = (data.clone(), changed.clone());
        subscribers.push(
            cotrack_net::subscribe(
                session,
                keys.attack_log(),
                run.clone(),
                drops.clone(),
                move |l: AttackLogMsg, _| {
                    d.lock().unwrap_or_else(|p| p.into_inner()).on_attack_log(l);
                    c.notify_waiters();
                    Ok(())
                },
            )
            .await?,
        );
        let (d, c) = (data.clone(), changed.clone());
        let presence_sub = presence::watch(session, keys, move |p| {
            d.lock().unwrap_or_else(|p| p.into_inner()).on_presence(p);
            c.notify_waiters();
        })
        .await?;
        let token = presence::announce(session, keys, Role::Collector, None).await?;
        Ok(Collector { data, changed, drops, _subscribers: subscribers, _presence: presence_sub, _token: token })
    }

    /// Waits until `done` holds (checked on every change and every 100 ms), or `timeout`.
    pub async fn wait_for(&self, timeout: Duration, mut done: impl FnMut(&Collected) -> bool) -> bool {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let notified = self.changed.notified();
            if done(&self.data.lock().unwrap_or_else(|p| p.into_inner())) {
                return true;
            }
            if tokio::time::Instant::now() >= deadline {
                return false;
            }
            let _ = tokio::time::timeout(Duration::from_millis(100), notified).await;
        }
    }
}

#[cfg(test)]
pub(crate) mod tests;
