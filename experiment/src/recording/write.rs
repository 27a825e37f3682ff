//! Writing a recording: every run of an experiment on one seed, tick by tick.

use super::messages::{self, AgentRow, AgentTicks, Inputs, Metrics, Setup, Truth, Xyz};
use super::{scene, schemas};
use crate::runs::SeedResult;
use crate::scenario::{Algorithm, ResolvedRun};
use anyhow::{Context, Result};
use cotrack_core::world::World;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// One run on one seed, with the world it ran in.
pub struct RunToRecord<'a> {
    pub run: &'a ResolvedRun,
    pub world: &'a World,
    pub result: &'a SeedResult,
    /// What a wire recorder received during the run (`--record-wire`).
    pub wire: Option<&'a super::wire::WireLog>,
}

/// What a written recording holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    pub path: PathBuf,
    pub bytes: u64,
    pub messages: u64,
    /// Ticks over all runs.
    pub ticks: u64,
    /// Of the messages, those of the runs' wire.
    pub wire_messages: u64,
}

/// The file's description of itself, in its metadata record `cotrack`.
pub const FORMAT: &str = "cotrack recording 1";

/// A tick's time in the recording: simulated seconds since the start, as nanoseconds.
pub fn tick_nanos(tick: u32, dt: f64) -> u64 {
    (f64::from(tick) * dt * 1e9).round() as u64
}

struct Channels {
    setup: u16,
    inputs: u16,
    truth: u16,
    agents: u16,
    metrics: u16,
    scene: u16,
}

pub(super) struct Recorder<W: std::io::Write + std::io::Seek> {
    pub(super) writer: mcap::Writer<W>,
    schemas: BTreeMap<&'static str, u16>,
    pub(super) wire_schemas: BTreeMap<&'static str, u16>,
    messages: u64,
}

impl Recorder<BufWriter<std::fs::File>> {
    /// A new file at `path` with the metadata record `cotrack` (`mode` where it is not a
    /// lockstep recording).
    fn create(path: &Path, scenario: &str, mode: Option<&str>) -> Result<Self> {
        let file = std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
        let options = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).profile("");
        let writer =
            options.create(BufWriter::new(file)).with_context(|| format!("cannot write {}", path.display()))?;
        let mut recorder = Recorder { writer, schemas: BTreeMap::new(), wire_schemas: BTreeMap::new(), messages: 0 };
        let mut metadata = BTreeMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("scenario".to_string(), scenario.to_string()),
            ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ]);
        if let Some(mode) = mode {
            metadata.insert("mode".into(), mode.into());
        }
        recorder.writer.write_metadata(&mcap::records::Metadata { name: "cotrack".into(), metadata })?;
        Ok(recorder)
    }
}

impl<W: std::io::Write + std::io::Seek> Recorder<W> {
    fn channel(&mut self, run: &str, (kind, schema): (&str, &'static str)) -> Result<u16> {
        let schema_id = match self.schemas.get(schema) {
            Some(id) => *id,
            None => {
                let body = match schema {
                    "cotrack.Setup" => schemas::setup(),
                    "cotrack.Inputs" => schemas::inputs(),
                    "cotrack.Truth" => schemas::truth(),
                    "cotrack.AgentTicks" => schemas::agents(),
                    "cotrack.Metrics" => schemas::metrics(),
                    _ => schemas::scene_update(),
                };
                let id = self.writer.add_schema(schema, "jsonschema", &serde_json::to_vec(&body)?)?;
                self.schemas.insert(schema, id);
                id
            }
        };
        let metadata = BTreeMap::from([("run".to_string(), run.to_string())]);
        Ok(self.writer.add_channel(schema_id, &messages::topic(run, kind), "json", &metadata)?)
    }

    fn write<T: serde::Serialize>(&mut self, channel: u16, nanos: u64, message: &T) -> Result<()> {
        let data = serde_json::to_vec(message)?;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.messages as u32,
            log_time: nanos,
            publish_time: nanos,
        };
        self.writer.write_to_known_channel(&header, &data)?;
        self.messages += 1;
        Ok(())
    }
}

fn state(x: &cotrack_core::ncv::State) -> [f64; 6] {
    [x[0], x[1], x[2], x[3], x[4], x[5]]
}

/// Writes the runs (of one seed) to `path`.
pub fn write(path: &Path, scenario: &str, description: &str, runs: &[RunToRecord]) -> Result<Written> {
    let mut recorder = Recorder::create(path, scenario, None)?;
    let (mut ticks, mut wire_messages) = (0, 0);
    for entry in runs {
        ticks += record_run(&mut recorder, scenario, description, entry)
            .with_context(|| format!("{}: recording {}", path.display(), entry.run.label))?;
        if let Some(log) = entry.wire {
            wire_messages += recorder
                .wire(&entry.run.label, log)
                .with_context(|| format!("{}: recording the wire of {}", path.display(), entry.run.label))?;
        }
    }
    recorder.writer.finish().with_context(|| format!("cannot finish {}", path.display()))?;
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(Written { path: path.to_path_buf(), bytes, messages: recorder.messages + wire_messages, ticks, wire_messages })
}

fn record_run<W: std::io::Write + std::io::Seek>(
    recorder: &mut Recorder<W>,
    scenario: &str,
    description: &str,
    entry: &RunToRecord,
) -> Result<u64> {
    let RunToRecord { run, world, result, .. } = *entry;
    let label = run.label.as_str();
    let channels = Channels {
        setup: recorder.channel(label, messages::SETUP)?,
        inputs: recorder.channel(label, messages::INPUTS)?,
        truth: recorder.channel(label, messages::TRUTH)?,
        agents: recorder.channel(label, messages::AGENTS)?,
        metrics: recorder.channel(label, messages::METRICS)?,
        scene: recorder.channel(label, messages::SCENE)?,
    };
    let config = &run.config;
    let positions: Vec<[f64; 3]> = world.positions.iter().map(|p| [p.x, p.y, p.z]).collect();
    let adjacency = world.graph.adjacency();
    let setup = Setup {
        scenario: scenario.to_string(),
        description: description.to_string(),
        run: label.to_string(),
        variant: run.variant.clone(),
        algorithm: run.algorithm.name().to_string(),
        profile: run.profile.name().to_string(),
        seed: world.seed,
        config: serde_json::to_value(config)?,
        positions: positions.clone(),
        adjacency: adjacency.clone(),
        x0: world.initial_estimates.iter().map(state).collect(),
        truth_at_start: state(&world.truth[0]),
        liars: result.network.byzantine_agents.clone(),
    };
    recorder.write(channels.setup, 0, &setup)?;
    let mut rows_by_tick: BTreeMap<u32, Vec<AgentRow>> = BTreeMap::new();
    for row in &result.rows {
        rows_by_tick.entry(row.tick).or_default().push(AgentRow::of(row));
    }
    let geometries: Vec<_> = (0..world.agents()).map(|i| world.normalised_geometry(i)).collect();
    let (mut sum_pos, mut sum_full, mut count) = (0.0, 0.0, 0u64);
    let no_rows = Vec::new();
    for k in 1..=world.ticks() as u32 {
        let nanos = tick_nanos(k, config.dt);
        let n = world.agents();
        let inputs = Inputs {
            tick: k,
            ranges: world.measurements[k as usize - 1].iter().map(|m| m.range(config.signal_speed)).collect(),
            injection: (0..n)
                .map(|i| match run.algorithm {
                    Algorithm::Dkf => world.range_injection(i, k).map(|m| m.unwrap_or_else(|| vec![0.0])),
                    _ => Ok(world.injection(i, k, &geometries[i]).unwrap_or_else(|| vec![0.0; world.graph.degree(i)])),
                })
                .collect::<Result<_, _>>()?,
            attacked: (0..n).filter(|&i| world.attacked(i, k)).map(|i| i as u32).collect(),
            outliers: match world.outliers.get(k as usize - 1) {
                Some(tick) => (0..n).filter(|&i| tick[i]).map(|i| i as u32).collect(),
                None => Vec::new(),
            },
        };
        recorder.write(channels.inputs, nanos, &inputs)?;
        let truth = state(&world.truth[k as usize]);
        let xyz = |o: usize| Xyz { x: truth[o], y: truth[o + 1], z: truth[o + 2] };
        recorder.write(channels.truth, nanos, &Truth { tick: k, state: truth, position: xyz(0), velocity: xyz(3) })?;
        let rows = rows_by_tick.get(&k).unwrap_or(&no_rows);
        recorder.write(channels.agents, nanos, &AgentTicks { tick: k, agents: rows.clone() })?;
        let (mut tick_sum, mut tick_count) = (0.0, 0u32);
        for row in rows.iter().filter(|r| !r.byzantine) {
            if let (Some(p), Some(f)) = (row.err_pos, row.err_full) {
                sum_pos += p;
                sum_full += f;
                count += 1;
                tick_sum += p;
                tick_count += 1;
            }
        }
        let mean = |sum: f64, count: u64| (count > 0).then(|| sum / count as f64);
        let suspected: std::collections::BTreeSet<u32> = rows.iter().flat_map(|r| r.suspects.iter().copied()).collect();
        let metrics = Metrics {
            tick: k,
            msee_pos: mean(sum_pos, count),
            msee_full: mean(sum_full, count),
            err_pos_mean: mean(tick_sum, u64::from(tick_count)),
            flagged: rows.iter().filter(|r| r.flagged).count() as u32,
            attacked: inputs.attacked.len() as u32,
            suspected: suspected.len() as u32,
        };
        recorder.write(channels.metrics, nanos, &metrics)?;
        let scene = scene::scene(&scene::SceneInput {
            nanos,
            positions: &positions,
            adjacency: &adjacency,
            rows,
            target: [truth[0], truth[1], truth[2]],
            scale: config.box_size,
        });
        recorder.write(channels.scene, nanos, &scene)?;
    }
    Ok(world.ticks() as u64)
}

/// Records seed `seed` of every run of a finished plan, each in the world it met (drawn again
/// from the seed, which gives the same world, or the plan's recorded one), and the wire of the
/// runs `wire` has, by label.
pub fn record_plan(
    path: &Path,
    plan: &crate::plan::Plan,
    results: &[crate::runs::RunResults],
    seed: u64,
    wire: &BTreeMap<String, super::wire::WireLog>,
) -> Result<Written> {
    let mut worlds = Vec::new();
    for result in results {
        let world = crate::runs::world_for(&result.run, seed, plan.recorded.as_ref())?;
        let seed_result = result
            .seeds
            .iter()
            .find(|s| s.seed == seed)
            .with_context(|| format!("{}: seed {seed} was not run", result.run.label))?;
        worlds.push((world, seed_result));
    }
    let runs: Vec<RunToRecord> = results
        .iter()
        .zip(&worlds)
        .map(|(result, (world, seed_result))| RunToRecord {
            run: &result.run,
            world,
            result: seed_result,
            wire: wire.get(&result.run.label),
        })
        .collect();
    write(path, &plan.name, &plan.description, &runs)
}

/// A recording written tick by tick as a live network's ticks come in (`cotrack up --record`,
/// by the collector). It has no inputs channel: a realtime run cannot be run again to the same
/// bits, and `cotrack watch FILE` plays it instead.
pub struct LiveRecording {
    recorder: Recorder<BufWriter<std::fs::File>>,
    channels: Channels,
    positions: Vec<[f64; 3]>,
    adjacency: Vec<Vec<u8>>,
    dt: f64,
    scale: f64,
    path: PathBuf,
    ticks: u64,
    /// The run's label, its channels' prefix.
    run: String,
    /// The wire's channels (`--record-wire`) and those opened so far.
    wire: Option<(super::wire::WireLog, super::wire::WireChannels)>,
}

/// One live tick: the rows of the agents that reported it, and what else is known of it.
pub struct LiveTick {
    pub tick: u32,
    pub rows: Vec<AgentRow>,
    pub truth: Option<[f64; 6]>,
    pub metrics: Metrics,
}

impl LiveRecording {
    pub fn create(path: &Path, setup: &Setup, config: &cotrack_core::config::Config) -> Result<LiveRecording> {
        let mut recorder = Recorder::create(path, &setup.scenario, Some("realtime"))?;
        let label = setup.run.as_str();
        let channels = Channels {
            setup: recorder.channel(label, messages::SETUP)?,
            inputs: 0,
            truth: recorder.channel(label, messages::TRUTH)?,
            agents: recorder.channel(label, messages::AGENTS)?,
            metrics: recorder.channel(label, messages::METRICS)?,
            scene: recorder.channel(label, messages::SCENE)?,
        };
        recorder.write(channels.setup, 0, setup)?;
        Ok(LiveRecording {
            recorder,
            channels,
            positions: setup.positions.clone(),
            adjacency: setup.adjacency.clone(),
            dt: config.dt,
            scale: config.box_size,
            path: path.to_path_buf(),
            ticks: 0,
            run: setup.run.clone(),
            wire: None,
        })
    }

    /// Writes wire messages received since the last call: `log` names the recorder's channels
    /// (its messages are not read), `messages` are the new ones.
    pub fn wire(&mut self, log: &super::wire::WireLog, messages: &[super::wire::WireMessage]) -> Result<()> {
        let (header, opened) = self.wire.get_or_insert_with(|| {
            let header = super::wire::WireLog { messages: Vec::new(), ..log.clone() };
            (header, super::wire::WireChannels::default())
        });
        self.recorder.wire_messages(&self.run, header, messages, opened)
    }

    /// Writes one tick; the ticks come in order, each once.
    pub fn tick(&mut self, tick: &LiveTick) -> Result<()> {
        let nanos = tick_nanos(tick.tick, self.dt);
        if let Some(state) = tick.truth {
            let xyz = |o: usize| Xyz { x: state[o], y: state[o + 1], z: state[o + 2] };
            let truth = Truth { tick: tick.tick, state, position: xyz(0), velocity: xyz(3) };
            self.recorder.write(self.channels.truth, nanos, &truth)?;
        }
        let agents = AgentTicks { tick: tick.tick, agents: tick.rows.clone() };
        self.recorder.write(self.channels.agents, nanos, &agents)?;
        self.recorder.write(self.channels.metrics, nanos, &tick.metrics)?;
        if let Some(state) = tick.truth {
            let scene = scene::scene(&scene::SceneInput {
                nanos,
                positions: &self.positions,
                adjacency: &self.adjacency,
                rows: &tick.rows,
                target: [state[0], state[1], state[2]],
                scale: self.scale,
            });
            self.recorder.write(self.channels.scene, nanos, &scene)?;
        }
        self.ticks += 1;
        Ok(())
    }

    /// Writes the file's index and closes it.
    pub fn finish(mut self) -> Result<Written> {
        let mut wire_messages = 0;
        if let Some((header, opened)) = self.wire.take() {
            self.recorder.wire_metadata(&self.run, &header, opened.messages)?;
            wire_messages = opened.messages;
        }
        self.recorder.writer.finish().with_context(|| format!("cannot finish {}", self.path.display()))?;
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(Written {
            path: self.path,
            bytes,
            messages: self.recorder.messages + wire_messages,
            ticks: self.ticks,
            wire_messages,
        })
    }
}
