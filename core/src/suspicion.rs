//! Suspecting neighbours (docs/src/byzantine.md): each agent checks, once per tick, each
//! neighbour's message against the others'. After the measurement update the honest estimates
//! of a neighbourhood differ by what their own ranges told them; a lie that matters stands out
//! from that spread. A neighbour is suspected when its distance to the componentwise median
//! of the neighbourhood (one's own value included) exceeds `SPREAD_FACTOR` times the median
//! such distance plus `FLOOR_M`; for the max/min hull, when its diameter does. Robust
//! statistics, so that up to half the neighbourhood lying cannot hide a lie by widening the
//! spread. Suspicion is reported, and with resilient consensus (`resilient_f > 0`,
//! `exclude_suspects`) the tick's suspects are left out of its rounds, each one lowering the F
//! that W-MSR trims for the rest.

use crate::ncv::State;

/// How many typical deviations away a neighbour must be.
pub const SPREAD_FACTOR: f64 = 6.0;
/// Metres added to the bound, so that a neighbourhood in near agreement does not suspect
/// rounding-sized differences.
pub const FLOOR_M: f64 = 1.0;

/// The median of a non-empty neighbourhood's values (every caller has two or more).
fn median(values: &mut [f64]) -> f64 {
    crate::metrics::median(values).unwrap_or(0.0)
}

/// Which of `values` (the neighbours', in slot order) stand out from the neighbourhood.
pub fn outlying_estimates(own: &State, values: &[State]) -> Vec<bool> {
    if values.len() < 2 {
        return vec![false; values.len()];
    }
    let mut centre = State::zeros();
    let mut column = Vec::with_capacity(values.len() + 1);
    for c in 0..6 {
        column.clear();
        column.push(own[c]);
        column.extend(values.iter().map(|x| x[c]));
        centre[c] = median(&mut column);
    }
    let distances: Vec<f64> = values.iter().map(|x| (x - centre).norm()).collect();
    let mut typical = Vec::with_capacity(values.len() + 1);
    typical.extend_from_slice(&distances);
    typical.push((own - centre).norm());
    let bound = SPREAD_FACTOR * median(&mut typical) + FLOOR_M;
    distances.iter().map(|d| *d > bound).collect()
}

/// Which of the neighbours' hull diameters stand out above the neighbourhood's (own included).
pub fn outlying_diameters(own: f64, values: &[f64]) -> Vec<bool> {
    if values.len() < 2 {
        return vec![false; values.len()];
    }
    let mut all = Vec::with_capacity(values.len() + 1);
    all.extend_from_slice(values);
    all.push(own);
    // The medians do not depend on order: `all` may be sorted in place.
    let centre = median(&mut all);
    let mut spread: Vec<f64> = all.iter().map(|v| (v - centre).abs()).collect();
    let bound = centre + SPREAD_FACTOR * median(&mut spread) + FLOOR_M;
    values.iter().map(|v| *v > bound).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lie_stands_out_and_the_spread_does_not() {
        let own = State::repeat(0.0);
        let mut values: Vec<State> = [0.3, -0.2, 0.5, -0.4, 0.1].iter().map(|v| State::repeat(*v)).collect();
        assert_eq!(outlying_estimates(&own, &values), [false; 5]);
        values.push(State::new(20.0, 20.0, 0.0, 0.0, 0.0, 0.0));
        assert_eq!(outlying_estimates(&own, &values), [false, false, false, false, false, true]);
        assert_eq!(outlying_diameters(2.0, &[2.1, 1.9, 2.0, 60.0]), [false, false, false, true]);
        assert_eq!(outlying_diameters(2.0, &[2.1, 1.9, 2.0, 2.5]), [false; 4]);
        assert_eq!(outlying_estimates(&own, &values[..1]), [false], "one neighbour has nobody to be compared with");
    }
}
