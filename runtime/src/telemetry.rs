//! Turning what the collector has gathered into one [`Telemetry`] message per tick, in tick
//! order: a tick goes out once every present agent has reported it with its truth and ground
//! truth in, or, with something missing, once the agents' reports are two ticks further (a late
//! or dead agent is shown as not reporting rather than holding the view back). Late is counted
//! in the agents' ticks, not the target-sim's: agents slower than dt run a few ticks behind it,
//! and every tick would go out before their reports came.

use crate::collector::Collected;
use cotrack_core::metrics;
use cotrack_core::ncv::State;
use cotrack_net::deployment::Deployment;
use cotrack_net::telemetry::{self, AgentTelemetry, Telemetry, SCHEMA};
use std::collections::BTreeSet;

/// How many ticks the agents' reports may run ahead before a tick with reports missing goes out.
const LATE_AFTER_TICKS: u32 = 2;

/// With no agent going further (every one dead, cut off or stuck), how many ticks the
/// target-sim may run ahead before a tick goes out anyway, so that the view still moves: far
/// beyond how far behind agents slower than dt run (they skip to the newest measurement; 5
/// ticks measured on two loaded cores).
const STALLED_AFTER_TICKS: u32 = 20;

/// The telemetry of one run, tick after tick.
pub struct TelemetryFeed {
    run: String,
    algorithm: String,
    dt: f64,
    positions: Vec<[f64; 3]>,
    edges: Vec<[u32; 2]>,
    /// The next tick to publish (`None`: the first tick anything arrives for).
    next: Option<u32>,
}

impl TelemetryFeed {
    pub fn new(deployment: &Deployment) -> TelemetryFeed {
        TelemetryFeed {
            run: deployment.run.clone(),
            algorithm: deployment.algorithm.name().to_string(),
            dt: deployment.config.dt,
            positions: deployment.positions.clone(),
            edges: telemetry::edges(&deployment.adjacency),
            next: None,
        }
    }

    /// The ticks ready to go out since the last call, in order.
    pub fn due(&mut self, c: &Collected, dropped: u64) -> Vec<Telemetry> {
        let earliest = c.reports.keys().next().map(|(t, _)| *t);
        let Some(earliest) = earliest else { return Vec::new() };
        // A collector that started late, or ticks pruned from its window: go on from what it has.
        let mut next = self.next.unwrap_or(earliest).max(earliest);
        let reported = c.reports.keys().next_back().map_or(0, |(t, _)| *t);
        let due = |tick: u32| {
            c.tick_complete(tick) || reported >= tick + LATE_AFTER_TICKS || c.network_tick >= tick + STALLED_AFTER_TICKS
        };
        let mut out = Vec::new();
        // Each condition needs `next` at or below the newest tick anything came for.
        while due(next) {
            out.push(self.tick(c, next, dropped));
            next += 1;
        }
        self.next = Some(next);
        out
    }

    fn tick(&self, c: &Collected, tick: u32, dropped: u64) -> Telemetry {
        let truth = c.truth.get(&tick).map(|t| t.state);
        let attacked: Vec<u32> = c.attacked.get(&tick).cloned().unwrap_or_default();
        let mut suspected = BTreeSet::new();
        let agents: Vec<AgentTelemetry> = self
            .positions
            .iter()
            .enumerate()
            .map(|(id, position)| {
                let id = id as u32;
                let report = c.reports.get(&(tick, id));
                if let Some(r) = report.filter(|r| !r.lying) {
                    suspected.extend(r.suspects.iter().map(|a| a.0));
                }
                let error_m = match (report, truth) {
                    (Some(r), Some(t)) => {
                        Some(metrics::squared_errors(&State::from(r.estimate), &State::from(t)).0.sqrt())
                    }
                    _ => None,
                };
                AgentTelemetry {
                    id,
                    position: *position,
                    reported: report.is_some(),
                    estimate: report.map(|r| r.estimate),
                    error_m,
                    statistic: report.and_then(|r| r.statistic),
                    threshold: report.and_then(|r| r.statistic.map(|_| r.threshold)),
                    flagged: report.is_some_and(|r| r.flagged),
                    attacked: attacked.contains(&id),
                    lying: report.is_some_and(|r| r.lying),
                    suspects: report.map(|r| r.suspects.iter().map(|a| a.0).collect()).unwrap_or_default(),
                    dropped: report.map_or(0, |r| r.dropped),
                    covariance: report
                        .and_then(|r| r.covariance.as_ref())
                        .map(|c| cotrack_core::information::unpack(c).as_slice().to_vec()),
                }
            })
            .collect();
        let status = c.status(&self.run, "", self.positions.len() as u32, dropped);
        Telemetry {
            schema: SCHEMA,
            run: self.run.clone(),
            algorithm: self.algorithm.clone(),
            tick,
            time_s: f64::from(tick) * self.dt,
            truth,
            flagged: agents.iter().filter(|a| a.flagged).map(|a| a.id).collect(),
            byzantine: agents.iter().filter(|a| a.lying).map(|a| a.id).collect(),
            agents,
            edges: self.edges.clone(),
            alive: c.present.iter().copied().collect(),
            attacked,
            suspected: suspected.into_iter().collect(),
            running_msee_pos: status.running_msee_pos,
            dropped_messages: status.dropped_messages,
            ground_truth: !c.no_truth,
            network_tick: c.network_tick,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collector::tests::report;
    use cotrack_core::ids::Tick;
    use cotrack_net::keys::Role;
    use cotrack_net::messages::{AgentReport, TruthMsg};
    use cotrack_net::presence::Presence;

    fn feed(agents: u32) -> TelemetryFeed {
        let mut config = cotrack_core::config::Config::default();
        config.agents = agents;
        let world = cotrack_core::world::World::draw(&config, 1).expect("world");
        let d = Deployment::of_world(
            "t",
            cotrack_core::algorithm::Algorithm::Alg2,
            cotrack_net::deployment::TickMode::Realtime,
            None,
            200,
            &config,
            &world,
        )
        .expect("deployment");
        TelemetryFeed::new(&d)
    }

    #[test]
    fn a_tick_goes_out_once_complete_or_two_ticks_late_in_order_and_once() {
        let mut f = feed(2);
        let mut c = Collected::default();
        for a in [0, 1] {
            c.on_presence(Presence::Joined(Role::Agent, Some(a)));
        }
        let truth =
            |tick| TruthMsg { tick: Tick(tick), state: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], measurements: Vec::new() };
        c.on_truth(truth(1));
        c.attacked.insert(1, vec![1]);
        c.on_report(report(0, 1));
        assert!(f.due(&c, 0).is_empty(), "agent 1 has not reported tick 1");
        let mut flagged = report(1, 1);
        if let AgentReport::Tick(r) = &mut flagged {
            r.flagged = true;
            r.statistic = Some(9.0);
            r.threshold = 4.0;
        }
        c.on_report(flagged);
        let out = f.due(&c, 0);
        assert_eq!(out.len(), 1);
        let t = &out[0];
        assert_eq!((t.tick, t.flagged.clone(), t.attacked.clone()), (1, vec![1], vec![1]));
        assert_eq!(t.agents[1].threshold, Some(4.0));
        assert_eq!(t.agents[0].threshold, None, "no statistic, no threshold");
        assert_eq!(t.agents[0].error_m, Some(1.0), "|estimate (origin) - truth| = 1 m");
        assert!(t.edges.iter().all(|[i, j]| i < j && *j < 2), "edges i < j of the deployment's graph: {:?}", t.edges);
        assert!(f.due(&c, 0).is_empty(), "each tick once");
        // Agent 1 falls silent: tick 2 goes out when agent 0 is at tick 4, showing 1 as not reporting.
        for tick in 2..=4 {
            c.on_truth(truth(tick));
            c.attacked.insert(tick, Vec::new());
            c.on_report(report(0, tick));
        }
        let out = f.due(&c, 0);
        assert_eq!(out.iter().map(|t| t.tick).collect::<Vec<_>>(), vec![2], "tick 2 two ticks late, tick 3 not yet");
        assert!(!out[0].agents[1].reported && out[0].agents[1].estimate.is_none());
        let json: serde_json::Value = serde_json::from_str(&out[0].to_json()).expect("json");
        assert_eq!(json["schema"], 1);
        assert!(json["agents"][1]["error_m"].is_null());
    }

    #[test]
    fn agents_behind_the_target_sim_are_waited_for_and_a_stalled_network_still_moves() {
        let mut f = feed(2);
        let mut c = Collected::default();
        for a in [0, 1] {
            c.on_presence(Presence::Joined(Role::Agent, Some(a)));
        }
        let measure = |c: &mut Collected, tick| {
            c.on_truth(TruthMsg { tick: Tick(tick), state: [0.0; 6], measurements: Vec::new() });
            c.attacked.insert(tick, Vec::new());
        };
        for tick in 1..=8 {
            measure(&mut c, tick);
        }
        let ticks = |out: Vec<Telemetry>| {
            out.iter().map(|t| (t.tick, t.agents.iter().filter(|a| a.reported).count())).collect::<Vec<_>>()
        };
        c.on_report(report(0, 1));
        c.on_report(report(1, 1));
        assert_eq!(
            ticks(f.due(&c, 0)),
            vec![(1, 2)],
            "the target-sim 7 ticks ahead sends out no tick the agents are still on"
        );
        c.on_report(report(0, 2));
        assert!(f.due(&c, 0).is_empty(), "agent 1 is one tick behind agent 0: waited for");
        c.on_report(report(1, 2));
        assert_eq!(ticks(f.due(&c, 0)), vec![(2, 2)]);
        // Nobody reports again: the view moves on once the target-sim is 20 ticks further.
        for tick in 9..=22 {
            measure(&mut c, tick);
        }
        assert!(f.due(&c, 0).is_empty(), "target-sim at 22, next tick 3");
        measure(&mut c, 23);
        assert_eq!(ticks(f.due(&c, 0)), vec![(3, 0)]);
    }
}
