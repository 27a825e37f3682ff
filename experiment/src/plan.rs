//! What a scenario resolves to before anything runs (its runs, seeds and any recorded
//! inputs), and what a finished experiment leaves in its results directory: the result files
//! and figures, and the table `cotrack sim` prints.

use crate::inputs::RecordedInputs;
use crate::keys::parse_assignment;
use crate::output;
use crate::runs::RunResults;
use crate::scenario::{Algorithm, ResolvedRun, Scenario};
use anyhow::{bail, Context, Result};
use cotrack_core::config::Profile;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let (a, b) = text.split_once("..").with_context(|| format!("--seeds {text}: expected A..B, e.g. 1..20"))?;
    let b = b.trim_start_matches('=');
    let a: u64 = a.trim().parse().with_context(|| format!("--seeds {text}: {a:?} is not a whole number"))?;
    let b: u64 = b.trim().parse().with_context(|| format!("--seeds {text}: {b:?} is not a whole number"))?;
    if b < a {
        bail!("--seeds {text}: the range is empty ({b} < {a})");
    }
    if b - a >= 100_000 {
        bail!("--seeds {text}: {} seeds is more than 100000", b - a + 1);
    }
    Ok((a..=b).collect())
}

/// What `sim` resolved before running anything: useful to tests and to `report`.
pub struct Plan {
    pub name: String,
    pub description: String,
    pub runs: Vec<ResolvedRun>,
    pub seeds: Vec<u64>,
    pub recorded: Option<RecordedInputs>,
}

pub fn plan(
    path: &Path,
    seed: Option<u64>,
    seeds: Option<&str>,
    profile: Option<Profile>,
    set: &[String],
) -> Result<Plan> {
    plan_of(path, seed, seeds, profile, set, &[])
}

/// [`plan`] with only the runs of `algorithms` (all when empty); an algorithm the scenario
/// has no run of gets one, named after it, with the scenario's keys.
pub fn plan_of(
    path: &Path,
    seed: Option<u64>,
    seeds: Option<&str>,
    profile: Option<Profile>,
    set: &[String],
    algorithms: &[Algorithm],
) -> Result<Plan> {
    let overrides = set
        .iter()
        .map(|s| parse_assignment(s).map_err(|e| anyhow::anyhow!("--set {s}: {e:#}")))
        .collect::<Result<Vec<_>>>()?;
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
    let seeds = match (seed, seeds, &recorded) {
        (_, _, Some(r)) if seed.is_some() || seeds.is_some() => {
            bail!(
                "{}: recorded inputs draw nothing, so --seed/--seeds do not apply (the file fixes seed {})",
                path.display(),
                r.world.seed
            )
        }
        (_, _, Some(r)) => vec![r.world.seed],
        (Some(s), _, None) => vec![s],
        (None, Some(text), None) => parse_seeds(text)?,
        (None, None, None) => vec![runs.first().map_or(1, |r| r.config.seed)],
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_are_inclusive() {
        assert_eq!(parse_seeds("1..20").expect("valid").len(), 20);
        assert_eq!(parse_seeds("3..=4").expect("valid"), vec![3, 4]);
        assert!(parse_seeds("4..3").is_err());
        assert!(parse_seeds("x..3").is_err());
    }
}
