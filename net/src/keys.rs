//! Every key expression of a run, built here and nowhere else, all under `cotrack/<run-id>/`.

/// The key expressions of one run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    run: String,
}

/// A run id that cannot be one chunk of a key expression.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id {0:?}: use letters, digits, - and _ only")]
pub struct BadRunId(pub String);

impl Keys {
    /// A run id is one key chunk: letters, digits, `-` and `_`.
    pub fn new(run: &str) -> Result<Keys, BadRunId> {
        if run.is_empty() || !run.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return Err(BadRunId(run.to_string()));
        }
        Ok(Keys { run: run.to_string() })
    }

    /// The run id.
    pub fn run(&self) -> &str {
        &self.run
    }

    fn key(&self, rest: &str) -> String {
        format!("cotrack/{}/{rest}", self.run)
    }

    /// target-sim -> agent i: its measurement of a tick.
    pub fn measurement(&self, agent: u32) -> String {
        self.key(&format!("measurement/{agent}"))
    }

    /// sensor i -> agent i: a range from outside the project (JSON, [`crate::messages::RangeMsg`]).
    pub fn range(&self, agent: u32) -> String {
        self.key(&format!("range/{agent}"))
    }

    /// attacker -> agent i: data injected on its measurement channel.
    pub fn injection(&self, agent: u32) -> String {
        self.key(&format!("injection/{agent}"))
    }

    /// agent i -> its neighbours: ranges and consensus rounds.
    pub fn neighbour(&self, agent: u32) -> String {
        self.key(&format!("agent/{agent}"))
    }

    /// agent i -> neighbour j alone: what an equivocating (compromised) agent sends.
    pub fn neighbour_to(&self, agent: u32, to: u32) -> String {
        self.key(&format!("agent/{agent}/to/{to}"))
    }

    /// agent i -> the orchestrator: its per-tick report.
    pub fn report(&self, agent: u32) -> String {
        self.key(&format!("report/{agent}"))
    }

    /// Every agent's reports (a wildcard).
    pub fn all_reports(&self) -> String {
        self.key("report/*")
    }

    /// target-sim -> attacker: tick k is about to be measured.
    pub fn tick(&self) -> String {
        self.key("tick")
    }

    /// attacker -> target-sim: how many injections each victim gets at tick k.
    pub fn announce(&self) -> String {
        self.key("announce")
    }

    /// target-sim -> orchestrator: the true state and every measurement of a tick (the log the
    /// CKF and the metrics are computed from; no agent subscribes to it).
    pub fn truth(&self) -> String {
        self.key("truth")
    }

    /// attacker -> orchestrator: ground truth of who is attacked at each tick.
    pub fn attack_log(&self) -> String {
        self.key("attack/log")
    }

    /// orchestrator -> agent i: compromise it live (it runs a Byzantine strategy) or stop.
    pub fn byzantine(&self, agent: u32) -> String {
        self.key(&format!("byzantine/{agent}"))
    }

    /// orchestrator -> attacker: live attack commands.
    pub fn attack_control(&self) -> String {
        self.key("attack/control")
    }

    /// orchestrator -> everyone: shut down.
    pub fn control(&self) -> String {
        self.key("control")
    }

    /// The collector's queryable for `cotrack status`.
    pub fn status(&self) -> String {
        self.key("status")
    }

    /// collector -> anyone with the CLI's credential: each tick as JSON ([`crate::telemetry`]).
    pub fn telemetry(&self) -> String {
        self.key("telemetry")
    }

    /// Liveliness token of one process.
    pub fn alive(&self, role: Role, id: Option<u32>) -> String {
        match id {
            Some(id) => self.key(&format!("alive/{}/{id}", role.name())),
            None => self.key(&format!("alive/{}", role.name())),
        }
    }

    /// Every liveliness token of the run (a wildcard).
    pub fn alive_all(&self) -> String {
        self.key("alive/**")
    }

    /// Every token of one role with ids (`alive/agent/*`).
    pub fn alive_every(&self, role: Role) -> String {
        self.key(&format!("alive/{}/*", role.name()))
    }

    /// `cotrack bench net`'s latency probe: `probe/ping`, `probe/pong`.
    pub fn probe(&self, name: &str) -> String {
        self.key(&format!("probe/{name}"))
    }

    /// Every probe key of `cotrack bench net` (a wildcard).
    pub fn probe_all(&self) -> String {
        self.key("probe/*")
    }

    /// Every key of the run (what a router of the run may forward to another).
    pub fn everything(&self) -> String {
        self.key("**")
    }

    /// Parses a liveliness key of this run back into (role, id).
    pub fn parse_alive(&self, key: &str) -> Option<(Role, Option<u32>)> {
        let rest = key.strip_prefix(&format!("cotrack/{}/alive/", self.run))?;
        let mut parts = rest.split('/');
        let role = Role::parse(parts.next()?)?;
        let id = match parts.next() {
            Some(id) => Some(id.parse().ok()?),
            None => None,
        };
        parts.next().is_none().then_some((role, id))
    }

    /// The agent id at the end of an `agent/<i>`, `report/<i>`, ... key.
    pub fn agent_of(key: &str) -> Option<cotrack_core::ids::AgentId> {
        key.rsplit('/').next()?.parse().ok().map(cotrack_core::ids::AgentId)
    }
}

/// What a process is in a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// An agent (with its id).
    Agent,
    /// The target-sim.
    TargetSim,
    /// The attacker.
    Attacker,
    /// The collector.
    Collector,
}

impl Role {
    /// Its name in keys and credentials.
    pub fn name(self) -> &'static str {
        match self {
            Role::Agent => "agent",
            Role::TargetSim => "target-sim",
            Role::Attacker => "attacker",
            Role::Collector => "collector",
        }
    }

    /// The role of a name; `None` for any other text.
    pub fn parse(text: &str) -> Option<Role> {
        match text {
            "agent" => Some(Role::Agent),
            "target-sim" => Some(Role::TargetSim),
            "attacker" => Some(Role::Attacker),
            "collector" => Some(Role::Collector),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        let k = Keys::new("case4-1").expect("valid");
        assert_eq!(k.neighbour(5), "cotrack/case4-1/agent/5");
        assert_eq!(Keys::agent_of(&k.report(17)), Some(cotrack_core::ids::AgentId(17)));
        assert_eq!(k.parse_alive(&k.alive(Role::Agent, Some(3))), Some((Role::Agent, Some(3))));
        assert_eq!(k.parse_alive(&k.alive(Role::TargetSim, None)), Some((Role::TargetSim, None)));
        assert_eq!(k.parse_alive("cotrack/other/alive/agent/3"), None);
        assert!(Keys::new("a/b").is_err() && Keys::new("").is_err() && Keys::new("x*").is_err());
    }
}
