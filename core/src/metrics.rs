//! The paper's metrics: MSEE (eq. 14) per agent and averaged (eq. 15), for position and
//! full state; detection rates per (agent, tick); detection delay per attack episode.

use crate::ncv::State;
use serde::{Deserialize, Serialize};

/// The median of `values` (sorting them in place): the middle one, or the mean of the two
/// middle ones; `None` for none.
pub fn median(values: &mut [f64]) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2]),
        _ => Some((values[n / 2 - 1] + values[n / 2]) / 2.0),
    }
}

/// `(||p^ - p||^2, ||x^ - x||^2)`.
pub fn squared_errors(estimate: &State, truth: &State) -> (f64, f64) {
    let d = estimate - truth;
    let pos = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    (pos, pos + d[3] * d[3] + d[4] * d[4] + d[5] * d[5])
}

/// Average MSEE (eq. 15) over agents of eq. 14 over ticks 1..=K: `estimates[k - 1][i]`,
/// `truth[k]` (truth includes k = 0). Returns (position, full state).
pub fn average_msee(estimates: &[Vec<State>], truth: &[State]) -> (f64, f64) {
    let ticks = estimates.len();
    if ticks == 0 {
        return (f64::NAN, f64::NAN);
    }
    let agents = estimates[0].len();
    let (mut pos, mut full) = (0.0, 0.0);
    for (k, row) in estimates.iter().enumerate() {
        for estimate in row {
            let (p, f) = squared_errors(estimate, &truth[k + 1]);
            pos += p;
            full += f;
        }
    }
    let count = (ticks * agents) as f64;
    (pos / count, full / count)
}

/// The running mean of a series: the MSEE curve `e_i(k)` of eq. 14 over time.
pub fn running_mean(values: &[f64]) -> Vec<f64> {
    let mut sum = 0.0;
    values
        .iter()
        .enumerate()
        .map(|(k, v)| {
            sum += v;
            sum / (k + 1) as f64
        })
        .collect()
}

/// Detection quality of one run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    /// Flagged among attacked (agent, tick) pairs; `None` without any attack.
    pub tpr: Option<f64>,
    /// Flagged among benign (agent, tick) pairs.
    pub fpr: Option<f64>,
    /// The same for ticks after the warm-up.
    pub fpr_after_warmup: Option<f64>,
    /// Per episode, ticks from onset to the first flag within it; the mean and the worst.
    pub delay_mean: Option<f64>,
    /// The worst episode's ticks from onset to its first flag.
    pub delay_max: Option<u32>,
    /// Attack episodes in the run.
    pub episodes: usize,
    /// Episodes never flagged.
    pub episodes_missed: usize,
    /// Agents flagged at least once after the warm-up.
    pub flagged_agents: Vec<u32>,
    /// Agents attacked at least once.
    pub attacked_agents: Vec<u32>,
}

/// How a detector treats faulty measurements that no attacker made (case 3's outliers), over
/// the (agent, tick) pairs after the warm-up that are not attacked.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultDetection {
    /// Of the flagged pairs, the share whose own range is outlier-hit.
    pub precision: Option<f64>,
    /// Of the outlier-hit pairs, the share flagged.
    pub recall: Option<f64>,
    /// Of the clean pairs (no attack, no outlier), the share flagged.
    pub fpr_clean: Option<f64>,
}

/// How the honest agents' suspicions of their neighbours match the liars, after the warm-up.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Suspicion {
    /// Of the (honest agent, lying neighbour, tick) triples, the share suspected.
    pub tpr: Option<f64>,
    /// Of the (honest agent, honest neighbour, tick) triples, the share suspected.
    pub fpr: Option<f64>,
    /// Each agent some honest neighbour suspected in more than half of the ticks after the
    /// warm-up, with those neighbours: `(agent, [suspected by])`, ascending.
    pub suspected_by: Vec<(u32, Vec<u32>)>,
}

/// `suspects[k - 1][i]`: whom honest agent i suspected at tick k (`None` for a liar or a
/// missing report); `lying(j, k)` is the ground truth.
pub fn suspicion(
    suspects: &[Vec<Option<Vec<u32>>>],
    neighbours: &[Vec<u32>],
    lying: &dyn Fn(u32, u32) -> bool,
    warmup: u32,
) -> Suspicion {
    let (mut hit, mut lies, mut false_alarms, mut honest) = (0u64, 0u64, 0u64, 0u64);
    // `counts[i][slot]`: how often agent i suspected its slot-th neighbour, of the ticks it reported.
    let mut counts: Vec<Vec<(u32, u32)>> = neighbours.iter().map(|n| vec![(0, 0); n.len()]).collect();
    for (k, tick) in suspects.iter().enumerate().skip(warmup as usize) {
        let k = k as u32 + 1;
        for (i, list) in tick.iter().enumerate() {
            let Some(list) = list else { continue };
            for (&j, entry) in neighbours[i].iter().zip(counts[i].iter_mut()) {
                let suspected = list.contains(&j);
                entry.1 += 1;
                entry.0 += u32::from(suspected);
                if lying(j, k) {
                    lies += 1;
                    hit += u64::from(suspected);
                } else {
                    honest += 1;
                    false_alarms += u64::from(suspected);
                }
            }
        }
    }
    let share = |a: u64, b: u64| (b > 0).then(|| a as f64 / b as f64);
    // (suspected agent, by whom) for every pair suspected in more than half its ticks.
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for (i, (neighbours_of_i, counts_of_i)) in neighbours.iter().zip(&counts).enumerate() {
        for (&j, (suspected, seen)) in neighbours_of_i.iter().zip(counts_of_i) {
            if 2 * suspected > *seen {
                pairs.push((j, i as u32));
            }
        }
    }
    pairs.sort_unstable();
    let mut suspected_by: Vec<(u32, Vec<u32>)> = Vec::new();
    for (j, i) in pairs {
        match suspected_by.last_mut() {
            Some((agent, by)) if *agent == j => by.push(i),
            _ => suspected_by.push((j, vec![i])),
        }
    }
    Suspicion { tpr: share(hit, lies), fpr: share(false_alarms, honest), suspected_by }
}

/// `flagged`, `attacked` and `faulty` as `[K][n]` (`None` where an agent did not report).
pub fn fault_detection(
    flagged: &[Vec<Option<bool>>],
    attacked: &[Vec<bool>],
    faulty: &[Vec<bool>],
    warmup: u32,
) -> FaultDetection {
    let (mut flags, mut hits, mut faults, mut clean, mut clean_flags) = (0, 0, 0, 0, 0);
    for (k, row) in flagged.iter().enumerate().skip(warmup as usize) {
        for (i, f) in row.iter().enumerate() {
            let Some(f) = *f else { continue };
            if attacked[k][i] {
                continue;
            }
            let fault = faulty[k][i];
            flags += usize::from(f);
            hits += usize::from(f && fault);
            faults += usize::from(fault);
            clean += usize::from(!fault);
            clean_flags += usize::from(f && !fault);
        }
    }
    FaultDetection { precision: ratio(hits, flags), recall: ratio(hits, faults), fpr_clean: ratio(clean_flags, clean) }
}

fn ratio(hits: usize, total: usize) -> Option<f64> {
    (total > 0).then(|| hits as f64 / total as f64)
}

/// `flagged[k - 1][i]` and `attacked[k - 1][i]` for k = 1..=K; warm-up is ticks 1..=`warmup`.
pub fn detection(flagged: &[Vec<bool>], attacked: &[Vec<bool>], warmup: u32) -> Detection {
    let reported: Vec<Vec<Option<bool>>> = flagged.iter().map(|row| row.iter().map(|f| Some(*f)).collect()).collect();
    detection_of_reports(&reported, attacked, warmup)
}

/// The same where some (tick, agent) have no report (`None`: the agent was dead or silent):
/// those count neither as detections nor as misses, and do not split an episode.
pub fn detection_of_reports(flagged: &[Vec<Option<bool>>], attacked: &[Vec<bool>], warmup: u32) -> Detection {
    let ticks = flagged.len();
    let agents = flagged.first().map_or(0, Vec::len);
    let (mut tp, mut pos, mut fp, mut neg, mut fp_late, mut neg_late) = (0, 0, 0, 0, 0, 0);
    let mut flagged_agents = vec![false; agents];
    let mut attacked_agents = vec![false; agents];
    for k in 0..ticks {
        let after_warmup = k as u32 + 1 > warmup;
        for i in 0..agents {
            let a = attacked[k][i];
            attacked_agents[i] |= a;
            let Some(f) = flagged[k][i] else { continue };
            flagged_agents[i] |= f && after_warmup;
            if a {
                pos += 1;
                tp += usize::from(f);
            } else {
                neg += 1;
                fp += usize::from(f);
                if after_warmup {
                    neg_late += 1;
                    fp_late += usize::from(f);
                }
            }
        }
    }
    let mut delays = Vec::new();
    let mut episodes = 0;
    for i in 0..agents {
        let mut k = 0;
        while k < ticks {
            if !attacked[k][i] {
                k += 1;
                continue;
            }
            let onset = k;
            let mut first_flag = None;
            while k < ticks && attacked[k][i] {
                if flagged[k][i] == Some(true) && first_flag.is_none() {
                    first_flag = Some(k - onset);
                }
                k += 1;
            }
            episodes += 1;
            if let Some(d) = first_flag {
                delays.push(d as u32);
            }
        }
    }
    let ids = |marks: &[bool]| marks.iter().enumerate().filter(|(_, m)| **m).map(|(i, _)| i as u32).collect();
    Detection {
        tpr: ratio(tp, pos),
        fpr: ratio(fp, neg),
        fpr_after_warmup: ratio(fp_late, neg_late),
        delay_mean: (!delays.is_empty())
            .then(|| delays.iter().map(|d| f64::from(*d)).sum::<f64>() / delays.len() as f64),
        delay_max: delays.iter().copied().max(),
        episodes,
        episodes_missed: episodes - delays.len(),
        flagged_agents: ids(&flagged_agents),
        attacked_agents: ids(&attacked_agents),
    }
}

/// Mean, standard deviation, min, median and max of a sample (over seeds). JSON has no NaN:
/// written as `null`, it reads back as NaN.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The mean.
    #[serde(deserialize_with = "nan_if_null")]
    pub mean: f64,
    /// The standard deviation (n - 1).
    #[serde(deserialize_with = "nan_if_null")]
    pub std: f64,
    /// The smallest.
    #[serde(deserialize_with = "nan_if_null")]
    pub min: f64,
    /// The median.
    #[serde(deserialize_with = "nan_if_null")]
    pub median: f64,
    /// The largest.
    #[serde(deserialize_with = "nan_if_null")]
    pub max: f64,
    /// How many samples.
    pub n: usize,
}

fn nan_if_null<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Option::<f64>::deserialize(deserializer).map(|v| v.unwrap_or(f64::NAN))
}

impl Summary {
    /// `None` for an empty sample.
    pub fn of(values: &[f64]) -> Option<Summary> {
        if values.is_empty() {
            return None;
        }
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n as f64;
        // The sample standard deviation; 0 for a single value.
        let std =
            if n > 1 { (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt() } else { 0.0 };
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let median = if n % 2 == 1 { sorted[n / 2] } else { (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0 };
        Some(Summary { mean, std, min: sorted[0], median, max: sorted[n - 1], n })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_no_values() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }
    use approx::assert_relative_eq;

    /// A triangle 0-1-2 and a pendant 3 on 2; agent 1 lies from tick 2; warm-up 1 tick.
    #[test]
    fn suspicion_by_hand() {
        let neighbours = vec![vec![1, 2], vec![0, 2], vec![0, 1, 3], vec![2]];
        let s = |ids: &[u32]| Some(ids.to_vec());
        let suspects = vec![
            vec![s(&[1, 2]), None, s(&[1]), s(&[2])], // the warm-up: not counted
            vec![s(&[1]), None, s(&[1]), s(&[])],
            vec![s(&[1]), None, s(&[3]), s(&[])],
            vec![s(&[]), None, s(&[1]), s(&[])],
        ];
        let lying = |j: u32, k: u32| j == 1 && k >= 2;
        let got = suspicion(&suspects, &neighbours, &lying, 1);
        // Lies seen: by agents 0 and 2, three ticks each; each suspected two of them.
        assert_eq!(got.tpr, Some(4.0 / 6.0));
        // Honest pairs: 0-2, 2-0, 2-3, 3-2 over three ticks; agent 2 suspected 3 once.
        assert_eq!(got.fpr, Some(1.0 / 12.0));
        assert_eq!(got.suspected_by, vec![(1, vec![0, 2])]);
    }

    #[test]
    fn msee_by_hand() {
        let truth = vec![State::zeros(), State::zeros(), State::zeros()];
        let e = |p: f64, v: f64| State::new(p, 0.0, 0.0, v, 0.0, 0.0);
        // Tick 1: errors 1 and 3 (pos), tick 2: 2 and 0; velocity 1 everywhere.
        let estimates = vec![vec![e(1.0, 1.0), e(3.0, 1.0)], vec![e(2.0, 1.0), e(0.0, 1.0)]];
        let (pos, full) = average_msee(&estimates, &truth);
        assert_relative_eq!(pos, (1.0 + 9.0 + 4.0 + 0.0) / 4.0);
        assert_relative_eq!(full, pos + 1.0);
        assert_eq!(running_mean(&[2.0, 4.0, 0.0]), vec![2.0, 3.0, 2.0]);
    }

    #[test]
    fn detection_by_hand() {
        // One agent attacked at ticks 3-4 and 7, flagged at 4 and 7; the other flagged at 1 (warm-up) and 6.
        let t = true;
        let f = false;
        let attacked = vec![vec![f, f], vec![f, f], vec![t, f], vec![t, f], vec![f, f], vec![f, f], vec![t, f]];
        let flagged = vec![vec![f, t], vec![f, f], vec![f, f], vec![t, f], vec![f, f], vec![f, t], vec![t, f]];
        let d = detection(&flagged, &attacked, 2);
        assert_relative_eq!(d.tpr.expect("attacked"), 2.0 / 3.0);
        assert_relative_eq!(d.fpr.expect("benign"), 2.0 / 11.0);
        assert_relative_eq!(d.fpr_after_warmup.expect("benign"), 1.0 / 7.0);
        assert_eq!((d.episodes, d.episodes_missed, d.delay_max), (2, 0, Some(1)));
        assert_relative_eq!(d.delay_mean.expect("detected"), 0.5);
        assert_eq!(d.flagged_agents, vec![0, 1]);
        assert_eq!(d.attacked_agents, vec![0]);
    }

    #[test]
    fn summary_by_hand() {
        let s = Summary::of(&[1.0, 3.0, 2.0, 6.0]).expect("non-empty");
        assert_eq!((s.mean, s.min, s.median, s.max, s.n), (3.0, 1.0, 2.5, 6.0, 4));
        assert_relative_eq!(s.std, (14.0f64 / 3.0).sqrt());
        assert!(Summary::of(&[]).is_none());
    }
}
