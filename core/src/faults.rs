//! Seeded faults of the network between agents (the `[faults]` table of a scenario): message
//! loss per message kind, silent agents, partitions and delays. Each is decided per (sender,
//! receiver, tick, stage) from the fault seed alone, never from arrival order or a clock, so
//! the simulator's network and the agent process's receive path (both through
//! [`crate::node::Node`]) lose and delay exactly the same messages.

use crate::config::KeyValue;
use crate::ids::AgentId;
use crate::rng::{self, Stream};
use crate::wire::{Body, NeighborMessage};
use serde::Serialize;
use std::time::Duration;
use toml::Value;

/// Agents cut off from the rest for ticks `ticks[0]..=ticks[1]`: no message crosses the cut
/// either way (messages within each side still pass). Their liveliness is not touched, so the
/// stages on both sides close by the round deadline, as when a link fails but no lease ends.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Partition {
    pub agents: Vec<u32>,
    pub ticks: [u32; 2],
}

/// An agent whose messages reach no neighbour for ticks `ticks[0]..=ticks[1]`, while it keeps
/// receiving and stays present: a hung sender, not a dead process.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Silence {
    pub agent: u32,
    pub ticks: [u32; 2],
}

/// The `[faults]` keys. All zero or empty (the default) is a perfect network.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FaultConfig {
    /// The fault draws' seed; 0 = the run's seed.
    pub seed: u64,
    /// Probability that a neighbour message is lost on its way to one receiver, every kind.
    pub loss: f64,
    /// Per kind, instead of `loss`: start-up, range and consensus-round messages.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loss_startup: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loss_ranges: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loss_consensus: Option<f64>,
    /// Probability that a message reaches its receiver `delay_ms` late.
    pub delay: f64,
    pub delay_ms: u64,
    /// The simulator delivers messages in flight in a seeded random order.
    pub reorder: bool,
    pub silent: Vec<Silence>,
    pub partitions: Vec<Partition>,
}

/// What happens to one message on its way to one receiver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    Delivered,
    Lost,
    Delayed(Duration),
}

fn ticks_of(value: &Value, key: &str) -> Result<[u32; 2], String> {
    let [first, last] = <[u32; 2]>::from_value(value).map_err(|e| format!("{key}: {e}"))?;
    if last < first {
        return Err(format!("{key}: [{first}, {last}] is empty (the last tick is before the first)"));
    }
    Ok([first, last])
}

fn table<'v>(value: &'v Value, what: &str) -> Result<&'v toml::Table, String> {
    value.as_table().ok_or_else(|| format!("{what}: expected a table like {{ agent = 3, ticks = [50, 80] }}"))
}

impl KeyValue for Silence {
    fn from_value(value: &Value) -> Result<Silence, String> {
        let t = table(value, "silent")?;
        if let Some(unknown) = t.keys().find(|k| *k != "agent" && *k != "ticks") {
            return Err(format!("unknown key `{unknown}`; a silence has agent and ticks"));
        }
        let agent = t.get("agent").ok_or("a silence needs agent")?;
        let ticks = t.get("ticks").ok_or("a silence needs ticks = [first, last]")?;
        Ok(Silence { agent: u32::from_value(agent)?, ticks: ticks_of(ticks, "ticks")? })
    }
}

impl KeyValue for Partition {
    fn from_value(value: &Value) -> Result<Partition, String> {
        let t = table(value, "partitions")?;
        if let Some(unknown) = t.keys().find(|k| *k != "agents" && *k != "ticks") {
            return Err(format!("unknown key `{unknown}`; a partition has agents and ticks"));
        }
        let agents = t.get("agents").ok_or("a partition needs agents = [ids]")?;
        let ticks = t.get("ticks").ok_or("a partition needs ticks = [first, last]")?;
        Ok(Partition { agents: Vec::<u32>::from_value(agents)?, ticks: ticks_of(ticks, "ticks")? })
    }
}

impl KeyValue for FaultConfig {
    fn from_value(value: &Value) -> Result<FaultConfig, String> {
        let mut faults = FaultConfig::default();
        let table = value.as_table().ok_or("expected a table of fault keys")?;
        for (key, item) in table {
            match faults.set_known(key, item) {
                Some(result) => result.map_err(|e| format!("faults.{key}: {e}"))?,
                None => return Err(format!("unknown key `faults.{key}`; known: {}", FaultConfig::KEYS.join(", "))),
            }
        }
        Ok(faults)
    }
}

impl FaultConfig {
    pub const KEYS: &'static [&'static str] =
        &["seed", "loss", "loss_startup", "loss_ranges", "loss_consensus", "delay", "delay_ms", "reorder", "silent", "partitions"];

    /// Sets `faults.<key>`; `None` if the key is unknown.
    pub fn set_known(&mut self, key: &str, value: &Value) -> Option<Result<(), String>> {
        let probability = |v: &Value| {
            let p = f64::from_value(v)?;
            if (0.0..=1.0).contains(&p) { Ok(p) } else { Err(format!("a probability in [0, 1], found {p}")) }
        };
        let result = match key {
            "seed" => u64::from_value(value).map(|v| self.seed = v),
            "loss" => probability(value).map(|v| self.loss = v),
            "loss_startup" => probability(value).map(|v| self.loss_startup = Some(v)),
            "loss_ranges" => probability(value).map(|v| self.loss_ranges = Some(v)),
            "loss_consensus" => probability(value).map(|v| self.loss_consensus = Some(v)),
            "delay" => probability(value).map(|v| self.delay = v),
            "delay_ms" => u64::from_value(value).map(|v| self.delay_ms = v),
            "reorder" => bool::from_value(value).map(|v| self.reorder = v),
            "silent" => Vec::<Silence>::from_value(value).map(|v| self.silent = v),
            "partitions" => Vec::<Partition>::from_value(value).map(|v| self.partitions = v),
            _ => return None,
        };
        Some(result)
    }

    /// Whether any fault is configured.
    pub fn any(&self) -> bool {
        self.loss > 0.0
            || [self.loss_startup, self.loss_ranges, self.loss_consensus].iter().any(|p| p.is_some_and(|p| p > 0.0))
            || (self.delay > 0.0 && self.delay_ms > 0)
            || self.reorder
            || !self.silent.is_empty()
            || !self.partitions.is_empty()
    }

    /// The checks that need the number of agents: `(key, message)` on failure.
    pub fn validate(&self, agents: u32) -> Result<(), (String, String)> {
        for s in &self.silent {
            if s.agent >= agents {
                return Err(("faults.silent".into(), format!("agent {} does not exist (agents are 0..{agents})", s.agent)));
            }
        }
        for p in &self.partitions {
            if let Some(bad) = p.agents.iter().find(|a| **a >= agents) {
                return Err(("faults.partitions".into(), format!("agent {bad} does not exist (agents are 0..{agents})")));
            }
            if p.agents.is_empty() || p.agents.len() >= agents as usize {
                return Err(("faults.partitions".into(), format!("a partition cuts off some agents, not none or all: {:?}", p.agents)));
            }
        }
        if self.delay > 0.0 && self.delay_ms == 0 {
            return Err(("faults.delay_ms".into(), "delay > 0 needs delay_ms > 0".into()));
        }
        Ok(())
    }

    /// The faults of a run of `run_seed`.
    pub fn plan(&self, run_seed: u64) -> Option<FaultPlan> {
        self.any().then(|| FaultPlan { config: self.clone(), seed: if self.seed == 0 { run_seed } else { self.seed } })
    }
}

/// The faults of one run: the config and the seed its draws use.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultPlan {
    config: FaultConfig,
    seed: u64,
}

impl FaultPlan {
    pub fn reorder(&self) -> bool {
        self.config.reorder
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The fate of `message` on its way to `receiver`.
    pub fn fate(&self, message: &NeighborMessage, receiver: AgentId) -> Fate {
        let c = &self.config;
        let (sender, tick) = (message.sender.0, message.tick.0);
        let within = |ticks: [u32; 2]| (ticks[0]..=ticks[1]).contains(&tick);
        if c.silent.iter().any(|s| s.agent == sender && within(s.ticks)) {
            return Fate::Lost;
        }
        if c.partitions.iter().any(|p| within(p.ticks) && p.agents.contains(&sender) != p.agents.contains(&receiver.0)) {
            return Fate::Lost;
        }
        let loss = match message.body {
            Body::Startup { .. } => c.loss_startup,
            Body::Ranges { .. } => c.loss_ranges,
            Body::Consensus { .. } => c.loss_consensus,
        }
        .unwrap_or(c.loss);
        // One draw per (message, receiver), keyed by what the message is, not when it came.
        let link = (u64::from(sender) << 32) | u64::from(receiver.0);
        let place = (u64::from(tick) << 32) | u64::from(message.stage());
        let [lose, delay] = rng::units(self.seed, Stream::Faults, link, place);
        if lose < loss {
            Fate::Lost
        } else if delay < c.delay {
            Fate::Delayed(Duration::from_millis(c.delay_ms))
        } else {
            Fate::Delivered
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::{Round, Tick};

    fn consensus(sender: u32, tick: u32, round: u32) -> NeighborMessage {
        NeighborMessage { sender: AgentId(sender), tick: Tick(tick), body: Body::Consensus { round: Round(round), estimate: [0.0; 6], hull: None } }
    }

    #[test]
    fn loss_is_drawn_per_message_and_receiver_at_the_configured_rate() {
        let config = FaultConfig { loss: 0.1, ..FaultConfig::default() };
        let plan = config.plan(7).expect("a fault");
        let mut lost = 0;
        let mut total = 0;
        for tick in 1..=200 {
            for round in 1..=20 {
                for receiver in 1..5 {
                    total += 1;
                    let fate = plan.fate(&consensus(0, tick, round), AgentId(receiver));
                    assert_eq!(fate, plan.fate(&consensus(0, tick, round), AgentId(receiver)), "the same message, the same fate");
                    lost += u32::from(fate == Fate::Lost);
                }
            }
        }
        let rate = f64::from(lost) / f64::from(total);
        // 16000 draws: the standard deviation of the rate is 0.0024.
        assert!((rate - 0.1).abs() < 0.01, "loss rate {rate}");
        assert_ne!(plan.fate(&consensus(0, 1, 1), AgentId(1)), Fate::Delayed(Duration::ZERO));
    }

    #[test]
    fn partitions_and_silences_cut_exactly_their_ticks_and_links() {
        let config = FaultConfig {
            partitions: vec![Partition { agents: vec![0, 1], ticks: [10, 12] }],
            silent: vec![Silence { agent: 4, ticks: [5, 5] }],
            ..FaultConfig::default()
        };
        let plan = config.plan(1).expect("a fault");
        assert_eq!(plan.fate(&consensus(0, 10, 3), AgentId(2)), Fate::Lost);
        assert_eq!(plan.fate(&consensus(2, 12, 3), AgentId(1)), Fate::Lost);
        assert_eq!(plan.fate(&consensus(0, 11, 3), AgentId(1)), Fate::Delivered, "within one side");
        assert_eq!(plan.fate(&consensus(0, 13, 3), AgentId(2)), Fate::Delivered, "after the partition");
        assert_eq!(plan.fate(&consensus(4, 5, 1), AgentId(3)), Fate::Lost);
        assert_eq!(plan.fate(&consensus(3, 5, 1), AgentId(4)), Fate::Delivered, "a silent agent still hears");
    }

    #[test]
    fn keys_are_checked_and_named() {
        let mut c = FaultConfig::default();
        assert!(c.set_known("loss", &Value::Float(1.5)).expect("known").is_err());
        assert!(c.set_known("nope", &Value::Integer(1)).is_none());
        let silence: Value = toml::from_str::<toml::Table>("s = [{ agent = 3, ticks = [9, 2] }]").expect("toml")["s"].clone();
        assert!(c.set_known("silent", &silence).expect("known").expect_err("empty window").contains("empty"));
        assert!(FaultConfig::default().plan(1).is_none(), "no faults, no plan");
        let cut = FaultConfig { partitions: vec![Partition { agents: vec![0, 1, 2], ticks: [1, 2] }], ..FaultConfig::default() };
        assert!(cut.validate(3).is_err() && cut.validate(4).is_ok());
    }
}
