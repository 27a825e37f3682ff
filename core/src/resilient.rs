//! Resilient consensus (docs/src/byzantine.md): W-MSR after LeBlanc et al. (2013) for the
//! estimates of Algorithms 1 and 2, a trimmed max/min for their hull, and a trimmed consensus
//! on the `dkf`'s information pairs. With at most F liars among the neighbours, whatever is
//! kept lies within the honest neighbours' values (and one's own), so no liar can drag an
//! honest agent outside them. Sums run in ascending neighbour id, as everywhere.

use crate::consensus::Hull;
use crate::information::{self, Information};
use crate::ncv::State;

/// Which of `values` W-MSR keeps against `own`: if F or more are above `own`, the F largest
/// are left out, else all of those above; the same below. Ties in value are broken by
/// position (the later one counts as larger), so the choice does not depend on anything else.
pub fn kept(own: f64, values: &[f64], f: usize) -> Vec<bool> {
    let mut keep = vec![true; values.len()];
    mark_kept(own, values, f, &mut keep);
    keep
}

/// [`kept`] into a buffer (F passes of a max search: F is small, and the rounds allocate nothing).
fn mark_kept(own: f64, values: &[f64], f: usize, keep: &mut [bool]) {
    keep.iter_mut().for_each(|k| *k = true);
    for _ in 0..f {
        // The largest value above `own` still kept (the later of equal ones), and the smallest below.
        let mut high: Option<usize> = None;
        let mut low: Option<usize> = None;
        for (j, &v) in values.iter().enumerate() {
            if !keep[j] {
                continue;
            }
            if v > own && high.is_none_or(|h| v >= values[h]) {
                high = Some(j);
            }
            if v < own && low.is_none_or(|l| v < values[l]) {
                low = Some(j);
            }
        }
        // Both searches ran over the same kept set, so neither can take the other's pick.
        if let Some(h) = high {
            keep[h] = false;
        }
        if let Some(l) = low {
            keep[l] = false;
        }
    }
}

/// One W-MSR round of eq. 7, component by component: `x_i - eps * sum_{j kept} (x_i - x_j)`.
/// Each component is a convex combination of `own` and the kept values (`eps * degree < 1`).
pub fn wmsr_step(own: &State, neighbours: &[State], eps: f64, f: usize) -> State {
    let mut next = *own;
    let mut column = vec![0.0; neighbours.len()];
    let mut keep = vec![true; neighbours.len()];
    for c in 0..6 {
        for (slot, x) in column.iter_mut().zip(neighbours) {
            *slot = x[c];
        }
        mark_kept(own[c], &column, f, &mut keep);
        let mut disagreement = 0.0;
        for (value, k) in column.iter().zip(&keep) {
            if *k {
                disagreement += own[c] - value;
            }
        }
        next[c] = own[c] - eps * disagreement;
    }
    next
}

/// The mean of `values` per component with the F largest and F smallest left out (fewer
/// when there are too few: at least one value always stays), `None` for none. Without an own
/// value to trust (an agent back from an absence) this is W-MSR's choice: with at most F
/// liars, each component lies within the honest values'.
pub fn trimmed_mean(values: &[State], f: usize) -> Option<State> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let trim = f.min((n - 1) / 2);
    let mut column = vec![0.0; n];
    let mut mean = State::zeros();
    for c in 0..6 {
        for (slot, x) in column.iter_mut().zip(values) {
            *slot = x[c];
        }
        column.sort_by(f64::total_cmp);
        let kept = &column[trim..n - trim];
        mean[c] = kept.iter().sum::<f64>() / kept.len() as f64;
    }
    Some(mean)
}

/// The (F+1)-th largest of `values` (`None` with F or fewer): at most F of them can be lies,
/// so it is at most some honest value.
fn nth_largest(values: &mut [f64], f: usize) -> Option<f64> {
    if values.len() <= f {
        return None;
    }
    values.sort_by(|a, b| b.total_cmp(a));
    Some(values[f])
}

/// The hull grown from the neighbours' hulls with F trimmed each way: per component the
/// (F+1)-th largest max and the (F+1)-th smallest min, never less than one's own hull.
pub fn merge_hulls(own: &Hull, hulls: &[Hull], f: usize) -> Hull {
    let mut merged = *own;
    let mut column = Vec::with_capacity(hulls.len());
    for c in 0..6 {
        column.clear();
        column.extend(hulls.iter().map(|h| h.max[c]));
        if let Some(max) = nth_largest(&mut column, f) {
            merged.max[c] = merged.max[c].max(max);
        }
        column.clear();
        column.extend(hulls.iter().map(|h| -h.min[c]));
        if let Some(neg_min) = nth_largest(&mut column, f) {
            merged.min[c] = merged.min[c].min(-neg_min);
        }
    }
    merged
}

/// How much further than the (F+1)-th furthest neighbour (squared, in one's own information
/// metric) one of the F furthest may be and still be kept: a factor of `sqrt(1.5)`, about 1.22,
/// in distance. Measured on `scenarios/byzantine.toml`, seeds 1..=20 (docs/src/byzantine.md):
/// F = 2 without liars costs the dkf 1.28 times its plain MSEE, against 1.51 when the
/// F furthest always go; the liars of every strategy do less harm, not more; at 3 (1.73 in
/// distance) two equivocating liars break through on seed 7, whose graph is not 5-robust.
pub const SPREAD_TOLERANCE: f64 = 1.5;

/// One round of consensus on information pairs with whole pairs trimmed: of the F neighbours
/// whose implied estimates (`V^{-1} v`) are furthest from one's own (in one's own information
/// metric), those further than [`SPREAD_TOLERANCE`] times the (F+1)-th furthest are left out,
/// as is any whose matrix is not positive definite; of the rest, a pair more confident (trace
/// of `V`) than the (F+1)-th most confident of them, or one's own if larger, is scaled down to
/// that trace, its implied estimate unchanged. Whole pairs, so that the result stays a
/// combination of valid pairs (positive definite). With at most F liars, at least one of the
/// F+1 furthest is honest, so a liar that is kept is at most `sqrt(SPREAD_TOLERANCE)` times as
/// far as some honest neighbour, and weighs no more than some honest neighbour or oneself: it
/// can pull hardly further than an honest neighbour could, and cannot outweigh the honest ones
/// by claiming certainty. Always leaving out the F furthest (W-MSR's rule) also left out the
/// honest neighbours whose information differs most, which 20 rounds did not get back: the
/// price of F = 2 without liars was 1.51 times the plain dkf. Capping rather than leaving out
/// the most confident keeps the round nearer to symmetric where nobody lies (1.76 before).
/// Without a usable own pair the round keeps its own.
pub fn information_step(own: &Information, neighbours: &[Information], eps: f64, f: usize) -> Information {
    let Some(mine) = own.state() else { return *own };
    let own_trace = own.matrix.trace();
    let implied: Vec<Option<State>> = neighbours.iter().map(Information::state).collect();
    let mut keep: Vec<bool> = implied.iter().map(Option::is_some).collect();
    let usable: Vec<usize> = (0..neighbours.len()).filter(|&j| keep[j]).collect();
    let distance: Vec<f64> = usable
        .iter()
        .map(|&j| {
            let d = implied[j].expect("usable") - mine;
            d.dot(&(own.matrix * d))
        })
        .collect();
    // Distances are never below one's own (0): W-MSR's upper side alone, with the tolerance.
    let mut by_distance = distance.clone();
    let within = nth_largest(&mut by_distance, f).map(|d| SPREAD_TOLERANCE * d);
    for ((k, &j), &d) in kept(0.0, &distance, f).iter().zip(&usable).zip(&distance) {
        keep[j] &= *k || within.is_some_and(|limit| d <= limit);
    }
    // Confidence is capped, not trimmed: a pair whose trace is above the (F+1)-th largest of
    // the kept ones (or one's own, if larger) is scaled down to it, its implied estimate
    // unchanged. With at most F liars that cap is some honest agent's confidence.
    let mut traces: Vec<f64> =
        (0..neighbours.len()).filter(|&j| keep[j]).map(|j| neighbours[j].matrix.trace()).collect();
    let cap = nth_largest(&mut traces, f).map_or(own_trace, |t| t.max(own_trace));
    let capped = neighbours.iter().zip(&keep).filter(|(_, k)| **k).map(|(p, _)| {
        let trace = p.matrix.trace();
        if trace > cap {
            let scale = cap / trace;
            Information { vector: p.vector * scale, matrix: p.matrix * scale }
        } else {
            *p
        }
    });
    information::consensus_step(own, capped, eps)
}

#[cfg(test)]
mod tests;
