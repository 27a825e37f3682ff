//! Scenario keys: one flat set of named values with defaults, deserialised
//! with serde from any self-describing format (the experiment layer merges a scenario file's
//! layers and `--set` into one tree; a distributed run's processes read the resolved keys as
//! JSON), so every source goes through the same types and checks and errors name the key.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A key that could not be set or a combination of values that cannot run.
#[derive(Debug, Error, PartialEq)]
#[error("key `{key}`: {message}")]
pub struct ConfigError {
    /// The key, dotted below its table (`attack.onset`).
    pub key: String,
    /// What is wrong with its value.
    pub message: String,
}

impl ConfigError {
    /// An error on `key`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError { key: key.into(), message: message.into() }
    }
}

mod values;
pub use values::KeyValue;
mod listing;
pub use listing::key_listing;
mod live;
pub use live::{default_injection, Lie};

/// A key whose value is one of a fixed set of names.
macro_rules! named_values {
    ($(#[$meta:meta])* $name:ident { $($variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
        pub enum $name { $(#[doc = concat!("`", $text, "`")] #[serde(rename = $text)] $variant),+ }

        impl $name {
            /// Every name, as a scenario writes it.
            pub const NAMES: &'static [&'static str] = &[$($text),+];
            /// Its name, as a scenario writes it.
            pub fn name(self) -> &'static str {
                match self { $($name::$variant => $text),+ }
            }
            /// The value of a name; `None` for any other text.
            pub fn parse(text: &str) -> Option<$name> {
                match text { $($text => Some($name::$variant),)+ _ => None }
            }
        }

        impl KeyValue for $name {
            const NAMES: &'static [&'static str] = $name::NAMES;
        }
    };
}

named_values!(
    /// `mu_i` of the saturated update.
    Step { InvLmax = "inv_lmax", One = "one" }
);
named_values!(
    /// The weights of the dkf's consensus rounds: `metropolis` gives the link between agents of
    /// degrees `d_i` and `d_j` the weight `1 / (1 + max(d_i, d_j))` (local, symmetric, so the
    /// average is kept, and much faster to agree on these graphs); `eps` gives every link `eps`,
    /// as Algorithms 1 and 2 do.
    ConsensusWeights { Metropolis = "metropolis", Eps = "eps" }
);
named_values!(
    /// The factor on `rho_{k-1}` in eq. 11: `forget` uses `lambda_rho`, `paper` uses `||A||_2`.
    RhoMode { Forget = "forget", Paper = "paper" }
);
named_values!(
    /// The detection statistic: `rms` is `||gamma|| / sqrt(|N_i|)`, `norm` is `||gamma||`.
    Statistic { Rms = "rms", Norm = "norm" }
);
named_values!(
    /// How an agent learns `f(k-1)` of eq. 10.
    FMode { Distributed = "distributed", Exact = "exact" }
);
named_values!(
    /// Where each agent's own range comes from: `target_sim` (the project's simulated target)
    /// or `external` (a sensor's readings on `range/<i>`, binned on the run's shared clock).
    MeasurementSource { TargetSim = "target_sim", External = "external" }
);
named_values!(
    /// `literal` is the paper's equations as written; `stable` the smallest changes that work.
    Profile { Stable = "stable", Literal = "literal" }
);
named_values!(
    /// How an attack's magnitude evolves within an episode.
    Shape { Bias = "bias", Ramp = "ramp", Random = "random", Stealthy = "stealthy" }
);

named_values!(
    /// What a compromised agent sends instead of its honest messages (docs/src/byzantine.md).
    Strategy { Offset = "offset", Noise = "noise", Pull = "pull", Hull = "hull", Equivocate = "equivocate" }
);

/// An attack level: a name (low / medium / high = 3 / 8 / 25 m) or metres RMS per row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Level(pub f64);

impl Level {
    /// 3 m.
    pub const LOW: Level = Level(3.0);
    /// 8 m.
    pub const MEDIUM: Level = Level(8.0);
    /// 25 m.
    pub const HIGH: Level = Level(25.0);

    /// A level's name, or metres as a finite number >= 0.
    pub fn parse(text: &str) -> Option<Level> {
        match text {
            "low" => Some(Level::LOW),
            "medium" => Some(Level::MEDIUM),
            "high" => Some(Level::HIGH),
            _ => text.parse::<f64>().ok().filter(|m| m.is_finite() && *m >= 0.0).map(Level),
        }
    }
}

/// The spoofed direction of an attack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Direction {
    /// One random unit direction shared by every episode of the scenario.
    Common,
    /// A fresh random unit direction for each episode.
    PerEpisode,
    /// This direction (normalised before use).
    Fixed([f64; 3]),
}

/// Declares a struct of keys with their defaults and a by-name setter.
macro_rules! keys {
    ($(#[$meta:meta])* $name:ident { $($(#[$doc:meta])* $key:literal => $field:ident : $ty:ty = $default:expr),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name { $(#[doc = concat!("Key `", $key, "`.")] $(#[$doc])* #[serde(rename = $key)] pub $field: $ty,)+ }

        impl Default for $name {
            fn default() -> Self { $name { $($field: $default,)+ } }
        }

        impl $name {
            /// Every key, in declaration order.
            pub const KEYS: &'static [&'static str] = &[$($key),+];
            /// Each key's names, where it takes one of a fixed set (as `KEYS`).
            pub const KEY_NAMES: &'static [&'static [&'static str]] = &[$(<$ty as KeyValue>::NAMES),+];

        }

        impl KeyValue for $name {
            fn non_finite(&self) -> Option<String> {
                $(if let Some(inner) = self.$field.non_finite() {
                    return Some(if inner.is_empty() { $key.to_string() } else { format!("{}.{inner}", $key) });
                })+
                None
            }
        }
    };
}

keys!(
    /// The scenario's attack; no victims means no attack.
    AttackConfig {
        /// How many victims to draw at random (ignored when `victim_ids` is given).
        "victims" => victims: u32 = 0,
        /// Explicit victims (0-based agent ids).
        "victim_ids" => victim_ids: Vec<u32> = Vec::new(),
        /// Levels; see `assign_levels`.
        "levels" => levels: Vec<Level> = vec![Level::HIGH],
        /// true: `levels` has one entry per victim, dealt in random order; false: each episode
        /// draws its level uniformly from `levels`.
        "assign_levels" => assign_levels: bool = false,
        "shape" => shape: Shape = Shape::Bias,
        "direction" => direction: Direction = Direction::Common,
        /// First attacked tick of a continuous attack (`k > 40` is onset 41).
        "onset" => onset: u32 = 41,
        /// Last attacked tick of a continuous attack; 0 = the last tick.
        "until" => until: u32 = 0,
        /// Ticks over which a `ramp` grows from 0 to its level.
        "ramp_ticks" => ramp_ticks: u32 = 20,
        /// Bursts per victim; 0 = one continuous episode from `onset` to `until`.
        "bursts" => bursts: u32 = 0,
        "burst_length" => burst_length: u32 = 5,
        /// Bursts start in [first, end).
        "burst_window" => burst_window: [u32; 2] = [30, 195],
    }
);

keys!(
    /// Compromised agents (`[byzantine]`, docs/src/byzantine.md): they hold valid credentials and
    /// send whatever their strategy says in their range, consensus and hull messages.
    ByzantineConfig {
        /// How many agents to draw at random (ignored when `ids` is given).
        "count" => count: u32 = 0,
        /// Explicit compromised agents (0-based ids).
        "ids" => ids: Vec<u32> = Vec::new(),
        /// First tick whose messages lie; 0 = the start-up phase too.
        "onset" => onset: u32 = 0,
        "strategy" => strategy: Strategy = Strategy::Offset,
        /// Metres: the offset in x and in y (`offset`, `pull`), the noise's standard deviation
        /// in x and y (`noise`), the hull's widening on every component (`hull`), the length of
        /// the x-y offset each neighbour gets in its own direction (`equivocate`).
        "magnitude" => magnitude: f64 = 20.0,
        /// Ticks over which `pull` moves its fake trajectory away to the full offset.
        "pull_ticks" => pull_ticks: u32 = 100,
    }
);

keys!(
    /// Every numeric and switch key of a scenario, with the stable defaults.
    Config {
        "agents" => agents: u32 = 20,
        "p" => p: f64 = 0.5,
        "dt" => dt: f64 = 0.1,
        "ticks" => ticks: u32 = 200,
        "rounds" => rounds: u32 = 20,
        "eps" => eps: f64 = 0.04,
        "xi" => xi: f64 = 4.0,
        "b_w" => b_w: f64 = 0.1,
        "b_v" => b_v: f64 = 2.0,
        "beta" => beta: f64 = 0.1,
        "lambda_rho" => lambda_rho: f64 = 0.8,
        "rho0" => rho0: f64 = 15.0,
        "row_norm" => row_norm: bool = true,
        "step" => step: Step = Step::InvLmax,
        "rho_mode" => rho_mode: RhoMode = RhoMode::Forget,
        "statistic" => statistic: Statistic = Statistic::Rms,
        "f_mode" => f_mode: FMode = FMode::Distributed,
        /// D of the distributed f^; 0 = the graph's true diameter.
        "diameter_bound" => diameter_bound: u32 = 0,
        "sigma_w" => sigma_w: f64 = 0.3,
        "sigma_r" => sigma_r: f64 = 0.3,
        "x0_sigma" => x0_sigma: f64 = 5.0,
        "box" => box_size: f64 = 100.0,
        /// Default: the centre of the box.
        "target_start" => target_start: Option<[f64; 3]> = None,
        "target_velocity" => target_velocity: [f64; 3] = [1.5, 1.0, 0.3],
        "signal_speed" => signal_speed: f64 = 299_792_458.0,
        "seed" => seed: u64 = 1,
        /// Probability that a range gets an added outlier (case 3).
        "outlier_prob" => outlier_prob: f64 = 0.0,
        /// Standard deviation of such an outlier, metres.
        "outlier_sigma" => outlier_sigma: f64 = 15.0,
        /// A legitimate change of the target's velocity, m/s, at `velocity_jump_tick` (0 = none).
        "velocity_jump" => velocity_jump: [f64; 3] = [0.0; 3],
        "velocity_jump_tick" => velocity_jump_tick: u32 = 0,
        /// Ticks up to and including this one are warm-up for `fpr_after_warmup`.
        "warmup" => warmup: u32 = 20,
        /// The `dkf`'s per-tick false-alarm probability: its NIS test flags above the
        /// chi-square quantile of 1 - this.
        "false_alarm" => false_alarm: f64 = 1e-4,
        /// The dkf's CUSUM on the NIS, `g = max(0, g + NIS - cusum_drift)`, flags while
        /// `g` reaches `cusum_threshold` (where it is capped): a small bias the per-tick
        /// test lets through adds up.
        "cusum_drift" => cusum_drift: f64 = 2.0,
        "cusum_threshold" => cusum_threshold: f64 = 15.0,
        /// The dkf's flagged own range is used again once its bias, tracked against the
        /// neighbours' ranges, is learnt (a constant or slowly changing bias), less that bias;
        /// false = a flagged range is left out, as Algorithm 2 does.
        "compensate" => compensate: bool = true,
        /// The dkf's plain rounds: `metropolis` (local weights from both ends' degrees) or
        /// `eps` (every link `eps`, as Algorithms 1 and 2). W-MSR's rounds always use `eps`.
        "dkf_weights" => dkf_weights: ConsensusWeights = ConsensusWeights::Metropolis,
        /// W-MSR's F for every algorithm's rounds (docs/src/byzantine.md): per component, the F
        /// largest neighbour values above one's own and the F smallest below it are left out;
        /// the hull takes the (F+1)-th largest / smallest. 0 = plain consensus.
        "resilient_f" => resilient_f: u32 = 0,
        /// With `resilient_f > 0`: the rest of a tick's rounds also leave out the neighbours
        /// whose first-round message stood out (suspected) this tick.
        "exclude_suspects" => exclude_suspects: bool = true,
        "attack" => attack: AttackConfig = AttackConfig::default(),
        "byzantine" => byzantine: ByzantineConfig = ByzantineConfig::default(),
        /// The network's seeded faults (`[faults]`); none by default.
        "faults" => faults: crate::faults::FaultConfig = crate::faults::FaultConfig::default(),
        /// `external`: the agents take their ranges from sensors outside the project
        /// (docs/src/sensors.md), on a clock the deployment's start time and `dt` set.
        "measurement_source" => measurement_source: MeasurementSource = MeasurementSource::TargetSim,
    }
);

/// The keys that `profile = "literal"` sets.
pub const LITERAL_PRESETS: &[&str] = &["row_norm", "step", "beta", "rho_mode", "statistic"];

impl Config {
    /// The keys `keys` holds over the stable defaults, e.g. a JSON object or a TOML table;
    /// the error names the key, as `attack.onset` or `faults.silent[0].ticks`. Not validated.
    pub fn from_keys<'de, D: serde::Deserializer<'de>>(keys: D) -> Result<Config, ConfigError> {
        values::deserialize(keys)
    }

    /// Sets the keys a profile presets.
    pub fn apply_profile(&mut self, profile: Profile) {
        let stable = Config::default();
        let (row_norm, step, beta, rho_mode, statistic) = match profile {
            Profile::Stable => (stable.row_norm, stable.step, stable.beta, stable.rho_mode, stable.statistic),
            Profile::Literal => (false, Step::One, 0.0, RhoMode::Paper, Statistic::Norm),
        };
        self.row_norm = row_norm;
        self.step = step;
        self.beta = beta;
        self.rho_mode = rho_mode;
        self.statistic = statistic;
    }

    /// The target's start position: `target_start`, or the centre of the box.
    pub fn target_start(&self) -> [f64; 3] {
        self.target_start.unwrap_or([self.box_size / 2.0; 3])
    }

    /// Checks everything that can be checked without a graph.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64| {
            if v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(key, format!("must be > 0, found {v}")))
            }
        };
        let non_negative = |key: &str, v: f64| {
            if v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(key, format!("must be >= 0, found {v}")))
            }
        };
        if let Some(key) = self.non_finite() {
            return Err(ConfigError::new(key, "expected a finite number, found NaN or an infinity"));
        }
        if self.agents < 2 {
            return Err(ConfigError::new("agents", format!("at least 2 agents are needed, found {}", self.agents)));
        }
        if !(self.p > 0.0 && self.p <= 1.0) {
            return Err(ConfigError::new("p", format!("an edge probability in (0, 1], found {}", self.p)));
        }
        positive("dt", self.dt)?;
        if self.ticks == 0 {
            return Err(ConfigError::new("ticks", "at least 1 tick"));
        }
        if self.rounds == 0 {
            return Err(ConfigError::new("rounds", "at least 1 consensus round (L)"));
        }
        positive("eps", self.eps)?;
        positive("xi", self.xi)?;
        non_negative("b_w", self.b_w)?;
        non_negative("b_v", self.b_v)?;
        non_negative("beta", self.beta)?;
        non_negative("lambda_rho", self.lambda_rho)?;
        non_negative("rho0", self.rho0)?;
        non_negative("sigma_w", self.sigma_w)?;
        non_negative("sigma_r", self.sigma_r)?;
        non_negative("x0_sigma", self.x0_sigma)?;
        positive("box", self.box_size)?;
        positive("signal_speed", self.signal_speed)?;
        if !(0.0..=1.0).contains(&self.outlier_prob) {
            return Err(ConfigError::new(
                "outlier_prob",
                format!("a probability in [0, 1], found {}", self.outlier_prob),
            ));
        }
        non_negative("outlier_sigma", self.outlier_sigma)?;
        positive("cusum_drift", self.cusum_drift)?;
        positive("cusum_threshold", self.cusum_threshold)?;
        if !(self.false_alarm > 0.0 && self.false_alarm < 1.0) {
            return Err(ConfigError::new(
                "false_alarm",
                format!("a probability in (0, 1), found {}", self.false_alarm),
            ));
        }
        if self.diameter_bound > self.rounds && self.f_mode == FMode::Distributed {
            return Err(ConfigError::new(
                "diameter_bound",
                format!(
                    "D = {} exceeds rounds L = {}: the max/min consensus needs D of the L rounds",
                    self.diameter_bound, self.rounds
                ),
            ));
        }
        self.faults.validate(self.agents).map_err(|(key, message)| ConfigError::new(key, message))?;
        if !self.faults.outages.is_empty() && self.f_mode == FMode::Exact {
            // The exact f(k-1) is handed to every agent each tick; one that an outage silences
            // would wait for one it never gets.
            return Err(ConfigError::new(
                "faults.outages",
                "outages need f_mode = \"distributed\" (the exact f is the simulator's comparison)",
            ));
        }
        self.validate_byzantine()?;
        self.validate_attack()
    }

    fn validate_byzantine(&self) -> Result<(), ConfigError> {
        let b = &self.byzantine;
        if let Some(bad) = b.ids.iter().find(|id| **id >= self.agents) {
            return Err(ConfigError::new(
                "byzantine.ids",
                format!("agent {bad} does not exist (agents are 0..{})", self.agents),
            ));
        }
        let mut ids = b.ids.clone();
        ids.sort_unstable();
        if ids.windows(2).any(|w| w[0] == w[1]) {
            return Err(ConfigError::new("byzantine.ids", "an agent is listed twice"));
        }
        if b.count >= self.agents {
            return Err(ConfigError::new(
                "byzantine.count",
                format!("{} of {} agents: at least one must be honest", b.count, self.agents),
            ));
        }
        Lie::from(b).check()?;
        if b.onset > self.ticks {
            return Err(ConfigError::new(
                "byzantine.onset",
                format!("a tick in 0..={}, found {}", self.ticks, b.onset),
            ));
        }
        Ok(())
    }

    fn validate_attack(&self) -> Result<(), ConfigError> {
        let a = &self.attack;
        if let Some(bad) = a.victim_ids.iter().find(|id| **id >= self.agents) {
            return Err(ConfigError::new(
                "attack.victim_ids",
                format!("agent {bad} does not exist (agents are 0..{})", self.agents),
            ));
        }
        let victims = self.victim_count();
        if victims > self.agents {
            return Err(ConfigError::new(
                "attack.victims",
                format!("{victims} victims but only {} agents", self.agents),
            ));
        }
        if victims == 0 {
            return Ok(());
        }
        if a.levels.is_empty() {
            return Err(ConfigError::new("attack.levels", "at least one level"));
        }
        if a.assign_levels && a.levels.len() != victims as usize {
            return Err(ConfigError::new(
                "attack.levels",
                format!("assign_levels needs one level per victim: {} levels for {victims} victims", a.levels.len()),
            ));
        }
        if a.bursts == 0 {
            if a.onset == 0 || a.onset > self.ticks {
                return Err(ConfigError::new(
                    "attack.onset",
                    format!("a tick in 1..={}, found {}", self.ticks, a.onset),
                ));
            }
            if a.until != 0 && a.until < a.onset {
                return Err(ConfigError::new("attack.until", format!("{} is before onset {}", a.until, a.onset)));
            }
        } else {
            let [first, end] = a.burst_window;
            if a.burst_length == 0 {
                return Err(ConfigError::new("attack.burst_length", "at least 1 tick"));
            }
            if first == 0 || end <= first || end + a.burst_length - 1 > self.ticks + 1 {
                return Err(ConfigError::new(
                    "attack.burst_window",
                    format!(
                        "[{first}, {end}) must be a non-empty range of start ticks >= 1 whose bursts end by tick {}",
                        self.ticks
                    ),
                ));
            }
            // Bursts are separated by at least one quiet tick, so n bursts need n * (len + 1) slots.
            let needed = a.bursts * (a.burst_length + 1);
            if needed > end - first + a.burst_length {
                return Err(ConfigError::new(
                    "attack.bursts",
                    format!(
                        "{} bursts of {} ticks do not fit in the window [{first}, {end})",
                        a.bursts, a.burst_length
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Victims of the attack: `victim_ids` if given, else `victims`.
    pub fn victim_count(&self) -> u32 {
        if self.attack.victim_ids.is_empty() {
            self.attack.victims
        } else {
            self.attack.victim_ids.len() as u32
        }
    }
}

#[cfg(test)]
mod tests;
