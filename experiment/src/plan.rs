//! What a scenario resolves to before anything runs (its runs, seeds and any recorded
//! inputs), and what a finished experiment leaves in its results directory: the result files
//! and figures, and the table `cotrack sim` prints.

use crate::inputs::RecordedInputs;
use crate::keys::Assignment;
use crate::output;
use crate::runs::RunResults;
use crate::scenario::{Algorithm, ResolvedRun, Scenario};
pub use crate::seeds::Seeds;
use anyhow::{bail, Context, Result};
use cotrack_core::config::Profile;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What `sim` resolved before running anything: useful to tests and to `report`.
pub struct Plan {
    pub name: String,
    pub description: String,
    pub runs: Vec<ResolvedRun>,
    pub seeds: Vec<u64>,
    pub recorded: Option<RecordedInputs>,
}

/// Seeds were given for recorded inputs, which draw nothing.
#[derive(Debug, thiserror::Error)]
#[error("{}: recorded inputs draw nothing, so seeds do not apply (the file fixes seed {seed})", path.display())]
pub struct SeedsDoNotApply {
    pub path: PathBuf,
    pub seed: u64,
}

/// What a plan is made of besides its scenario file, typed (the command line parses its flags
/// into these).
#[derive(Clone, Debug, Default)]
pub struct PlanOptions {
    /// The seeds to run (default: the scenario's `seed` key, or a recorded file's seed).
    pub seeds: Option<Seeds>,
    pub profile: Option<Profile>,
    /// Keys set over the scenario's, in order, last.
    pub overrides: Vec<Assignment>,
    /// Only the runs of these algorithms (all when empty); one the scenario has no run of gets
    /// one, named after it, with the scenario's keys.
    pub algorithms: Vec<Algorithm>,
}

/// The plan of the scenario (TOML) or recorded-inputs (JSON) file at `path`.
pub fn plan(path: &Path, options: &PlanOptions) -> Result<Plan> {
    let PlanOptions { seeds, profile, overrides, algorithms } = options;
    let profile = *profile;
    let overrides: Vec<(String, serde_json::Value)> =
        overrides.iter().map(|a| (a.key.clone(), a.value.clone())).collect();
    let is_json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let (mut scenario, recorded) = if is_json {
        let recorded = RecordedInputs::load(path)?;
        let name = path.file_stem().map_or("recorded".into(), |s| s.to_string_lossy().into_owned());
        let mut scenario = Scenario::parse("", path)?;
        scenario.name = name;
        scenario.keys = recorded.keys.clone();
        if let Some(names) = &recorded.runs {
            scenario.runs = names
                .iter()
                .map(|n| {
                    let algorithm = Algorithm::parse(n).with_context(|| {
                        format!("{}: config.runs: {n:?} is not {}", path.display(), Algorithm::NAMES.join(" | "))
                    })?;
                    Ok(crate::scenario::RunSpec { name: n.clone(), algorithm, keys: Vec::new() })
                })
                .collect::<Result<_>>()?;
        }
        (scenario, Some(recorded))
    } else {
        let scenario = Scenario::load(path)?;
        let recorded = match &scenario.inputs {
            Some(file) => Some(RecordedInputs::load(file)?),
            None => None,
        };
        (scenario, recorded)
    };
    if let Some(recorded) = &recorded {
        // The recorded file's own config comes first; the scenario's keys refine it.
        let mut keys = recorded.keys.clone();
        keys.extend(std::mem::take(&mut scenario.keys));
        scenario.keys = keys;
    }
    if !algorithms.is_empty() {
        scenario.runs.retain(|r| algorithms.contains(&r.algorithm));
        for algorithm in algorithms {
            if !scenario.runs.iter().any(|r| r.algorithm == *algorithm) {
                scenario.runs.push(crate::scenario::RunSpec {
                    name: algorithm.name().into(),
                    algorithm: *algorithm,
                    keys: Vec::new(),
                });
            }
        }
    }
    let runs = scenario.resolve(profile, &overrides).with_context(|| format!("in {}", path.display()))?;
    if let Some(recorded) = &recorded {
        for run in &runs {
            if run.config.agents as usize != recorded.world.agents()
                || run.config.ticks as usize != recorded.world.ticks()
            {
                bail!(
                    "{}: keys `agents` = {} and `ticks` = {} do not match the recorded inputs ({} agents, {} ticks)",
                    run.label,
                    run.config.agents,
                    run.config.ticks,
                    recorded.world.agents(),
                    recorded.world.ticks()
                );
            }
        }
    }
    let seeds = match (seeds, &recorded) {
        (Some(_), Some(r)) => return Err(SeedsDoNotApply { path: path.to_path_buf(), seed: r.world.seed }.into()),
        (None, Some(r)) => vec![r.world.seed],
        (Some(seeds), None) => seeds.0.clone(),
        (None, None) => vec![runs.first().map_or(1, |r| r.config.seed)],
    };
    Ok(Plan { name: scenario.name, description: scenario.description, runs, seeds, recorded })
}

/// Writes the first seed's drawn inputs (of the first run) as a recorded-inputs JSON file.
pub fn record_inputs(file: &Path, plan: &Plan) -> Result<()> {
    let run = plan.runs.first().context("the scenario has no runs")?;
    let world = match &plan.recorded {
        Some(r) => r.world.clone(),
        None => cotrack_core::world::World::draw(&run.config, plan.seeds[0])
            .with_context(|| format!("{}: seed {}", run.label, plan.seeds[0]))?,
    };
    let value = crate::inputs::record(&world, &run.config)?;
    let text = serde_json::to_string(&value)?;
    std::fs::write(file, text + "\n").with_context(|| format!("cannot write {}", file.display()))?;
    eprintln!("recorded inputs of {} seed {}: {}", run.label, plan.seeds[0], file.display());
    Ok(())
}

/// Writes the first seed's world as a sensor would see it (`agent,tick,t_s,range_m`: each
/// agent's measured range of each tick, noisy and never attacked, stamped `t_s` seconds after
/// tick 1's window opens, in the middle of its tick) and its truth (`tick,t_s,x,y,z,vx,vy,vz`)
/// to `truth`: the input of `examples/sensor.py`, and what a run fed by it is scored against.
pub fn export_ranges(file: &Path, truth: &Path, plan: &Plan) -> Result<()> {
    use std::fmt::Write as _;
    let run = plan.runs.first().context("the scenario has no runs")?;
    let world = match &plan.recorded {
        Some(r) => r.world.clone(),
        None => cotrack_core::world::World::draw(&run.config, plan.seeds[0])
            .with_context(|| format!("{}: seed {}", run.label, plan.seeds[0]))?,
    };
    let dt = run.config.dt;
    let stamp = |k: usize| (k as f64 + 0.5) * dt;
    let mut ranges = String::from("agent,tick,t_s,range_m\n");
    for (k, row) in world.measurements.iter().enumerate() {
        for (i, m) in row.iter().enumerate() {
            let range = m.range(run.config.signal_speed).map_or("nan".to_string(), |r| format!("{r:?}"));
            let _ = writeln!(ranges, "{i},{},{:?},{range}", k + 1, stamp(k));
        }
    }
    let mut states = String::from("tick,t_s,x,y,z,vx,vy,vz\n");
    // truth[k] is x(k), from k = 0.
    for (k, x) in world.truth.iter().enumerate().skip(1) {
        let _ = writeln!(
            states,
            "{k},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            stamp(k - 1),
            x[0],
            x[1],
            x[2],
            x[3],
            x[4],
            x[5]
        );
    }
    std::fs::write(file, ranges).with_context(|| format!("cannot write {}", file.display()))?;
    std::fs::write(truth, states).with_context(|| format!("cannot write {}", truth.display()))?;
    eprintln!(
        "ranges of seed {} ({} agents, {} ticks): {}; truth: {}",
        plan.seeds[0],
        world.positions.len(),
        world.measurements.len(),
        file.display(),
        truth.display()
    );
    Ok(())
}

pub fn write_results(out: &Path, plan: &Plan, results: &[RunResults], plot_seed: Option<u64>) -> Result<Vec<PathBuf>> {
    crate::summary::SummaryFile::of(&plan.name, &plan.description, results).write(out)?;
    output::write_ticks_csv(&out.join("ticks.csv"), results)?;
    output::write_json(&out.join("network.json"), &output::networks(results))?;
    match plot_seed {
        Some(seed) => crate::report::draw(out, seed),
        None => Ok(Vec::new()),
    }
}

fn mean_of(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = values.flatten().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The table of a finished experiment, one line per run, then each detecting run's verdict.
pub fn table(plan: &Plan, results: &[RunResults]) -> String {
    let mut out = String::new();
    let fmt = |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |v| format!("{v:.digits$}"));
    let _ = writeln!(
        out,
        "{:<24} {:>14} {:>14} {:>8} {:>10} {:>10} {:>8}  flagged (first seed)",
        "run", "MSEE pos (m²)", "MSEE full", "TPR", "FPR", "FPR k>wu", "delay"
    );
    for r in results {
        let d = |f: fn(&cotrack_core::metrics::Detection) -> Option<f64>| {
            mean_of(r.seeds.iter().map(|s| s.detection.as_ref().and_then(f)))
        };
        let flagged = r
            .seeds
            .first()
            .and_then(|s| s.detection.as_ref())
            .map_or("-".to_string(), |d| format!("{:?}", d.flagged_agents));
        let _ = writeln!(
            out,
            "{:<24} {:>14} {:>14} {:>8} {:>10} {:>10} {:>8}  {}",
            r.run.label,
            fmt(mean_of(r.seeds.iter().map(|s| Some(s.msee_pos))), 4),
            fmt(mean_of(r.seeds.iter().map(|s| Some(s.msee_full))), 4),
            fmt(d(|d| d.tpr), 3),
            fmt(d(|d| d.fpr), 4),
            fmt(d(|d| d.fpr_after_warmup), 4),
            fmt(d(|d| d.delay_mean), 2),
            flagged
        );
    }
    let _ = writeln!(out, "means over {} seed(s); FPR k>wu counts ticks after the warm-up", plan.seeds.len());
    for r in results {
        let verdicts: Vec<_> = r.seeds.iter().filter_map(|s| s.robustness.as_ref()).collect();
        let Some(first) = verdicts.first() else { continue };
        let count =
            |holds: fn(&cotrack_core::robustness::Robustness) -> bool| verdicts.iter().filter(|v| holds(v)).count();
        let f = first.f;
        let _ = writeln!(
            out,
            "robustness ({}, F = {f}): ({}, {})-robust on {} of {} seeds, {}-robust on {} (W-MSR's conditions for F liars per neighbourhood / in all)",
            r.run.label,
            f + 1,
            f + 1,
            count(|v| v.f_local.holds() == Some(true)),
            verdicts.len(),
            2 * f + 1,
            count(|v| v.f_total.holds() == Some(true)),
        );
    }
    for r in results.iter().filter(|r| r.seeds.iter().any(|s| s.detection.is_some())) {
        let Some(seed) = r.seeds.first() else { continue };
        let Some(d) = seed.detection.as_ref() else { continue };
        let verdict = if d.episodes == 0 {
            "no attack".to_string()
        } else if d.episodes_missed == 0 && d.delay_max == Some(0) {
            "every attack episode flagged at its first tick".to_string()
        } else {
            format!(
                "{} of {} attack episodes flagged, worst delay {:?} ticks",
                d.episodes - d.episodes_missed,
                d.episodes,
                d.delay_max
            )
        };
        let _ = writeln!(
            out,
            "detection ({}, seed {}): attacked {:?}, flagged after warm-up {:?}: {verdict}",
            r.run.label, seed.seed, d.attacked_agents, d.flagged_agents
        );
    }
    out
}

/// One warning per seed whose graph is known not to (or not known to) meet W-MSR's condition
/// for the F a run asks for.
pub fn robustness_warnings(results: &[RunResults]) -> Vec<String> {
    let mut seen = std::collections::BTreeSet::new();
    let mut warnings = Vec::new();
    for r in results {
        for seed in &r.seeds {
            let Some(robustness) = &seed.robustness else { continue };
            if let Some(warning) = robustness.warning() {
                if seen.insert((seed.seed, robustness.f)) {
                    warnings.push(format!("seed {}: {warning}", seed.seed));
                }
            }
        }
    }
    warnings
}
