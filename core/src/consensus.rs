//! Consensus on estimates (eq. 7), the local and global mismatches (eq. 10, 12), and the
//! componentwise hull that the distributed `f^` is computed from (Algorithm 2).

use crate::ncv::State;
use serde::{Deserialize, Serialize};

/// One round of eq. 7: `x_i - eps * sum_j (x_i - x_j)`, summed in the order given (the callers
/// give ascending neighbour id, so that every driver gets the same bits).
pub fn consensus_step<'a>(own: &State, neighbours: impl IntoIterator<Item = &'a State>, eps: f64) -> State {
    let mut disagreement = State::zeros();
    for neighbour in neighbours {
        disagreement += own - neighbour;
    }
    own - disagreement * eps
}

/// Eq. 12: `max_j ||x_i - x_j||` over the given neighbours, 0 for none.
pub fn local_mismatch<'a>(own: &State, neighbours: impl IntoIterator<Item = &'a State>) -> f64 {
    neighbours.into_iter().map(|x| distance(own, x)).fold(0.0, f64::max)
}

/// `||a - b||`, componentwise differences summed in index order. `f`, `delta` and the hull's
/// diameter all use this one function: since a hull contains each point componentwise and
/// rounding is monotone, the computed `f` can then never exceed the computed `f^`.
pub fn distance(a: &State, b: &State) -> f64 {
    let mut sum = 0.0;
    for c in 0..6 {
        let d = a[c] - b[c];
        sum += d * d;
    }
    sum.sqrt()
}

/// Eq. 10: `max_{i,j} ||x_i - x_j||` over all pairs. Only the in-process simulator can compute it.
pub fn global_mismatch(estimates: &[State]) -> f64 {
    let mut worst: f64 = 0.0;
    for (i, a) in estimates.iter().enumerate() {
        for b in &estimates[i + 1..] {
            worst = worst.max(distance(a, b));
        }
    }
    worst
}

/// The componentwise max and min of a set of states.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hull {
    /// Componentwise maxima.
    pub max: [f64; 6],
    /// Componentwise minima.
    pub min: [f64; 6],
}

impl Hull {
    /// The hull of one point.
    pub fn point(x: &State) -> Hull {
        let v: [f64; 6] = (*x).into();
        Hull { max: v, min: v }
    }

    /// Grows to hold `other` too.
    pub fn merge(&mut self, other: &Hull) {
        for c in 0..6 {
            self.max[c] = self.max[c].max(other.max[c]);
            self.min[c] = self.min[c].min(other.min[c]);
        }
    }

    /// `||max - min||`: no two points of the hull are further apart.
    pub fn diameter(&self) -> f64 {
        distance(&State::from(self.max), &State::from(self.min))
    }

    /// Whether `x` lies inside, componentwise.
    pub fn contains(&self, x: &State) -> bool {
        (0..6).all(|c| self.min[c] <= x[c] && x[c] <= self.max[c])
    }

    /// Every bound is finite.
    pub fn is_finite(&self) -> bool {
        all_finite(&self.max) & all_finite(&self.min)
    }
}

/// Every value is finite. Every message is checked, so without a branch per value: `v * 0.0`
/// is zero for every finite `v` and NaN for an infinity or a NaN, and a NaN stays in a sum.
#[inline]
pub fn all_finite(values: &[f64]) -> bool {
    values.iter().fold(0.0, |sum, v| sum + v * 0.0) == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn all_finite_agrees_with_is_finite_at_every_position() {
        let finite = [0.0, -0.0, f64::MAX, f64::MIN, f64::MIN_POSITIVE, 5e-324, -1.5];
        assert!(all_finite(&finite));
        assert!(all_finite(&[]));
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN] {
            for at in 0..finite.len() {
                let mut values = finite;
                values[at] = bad;
                assert!(!all_finite(&values), "{bad} at {at}");
            }
        }
    }

    #[test]
    fn consensus_step_by_hand() {
        // x = 1, neighbours 3 and 5, eps 0.1: 1 - 0.1 * ((1-3) + (1-5)) = 1.6
        let own = State::repeat(1.0);
        let n = [State::repeat(3.0), State::repeat(5.0)];
        assert_relative_eq!(consensus_step(&own, &n, 0.1), State::repeat(1.6), epsilon = 1e-12);
    }

    #[test]
    fn mismatches_by_hand() {
        let a = State::zeros();
        let b = State::new(3.0, 4.0, 0.0, 0.0, 0.0, 0.0);
        let c = State::new(0.0, 0.0, 0.0, 0.0, 0.0, 12.0);
        assert_relative_eq!(local_mismatch(&a, &[b, c]), 12.0);
        assert_relative_eq!(global_mismatch(&[a, b, c]), 13.0);
        assert_eq!(local_mismatch(&a, &[]), 0.0);
        let mut hull = Hull::point(&a);
        hull.merge(&Hull::point(&b));
        hull.merge(&Hull::point(&c));
        assert_relative_eq!(hull.diameter(), 13.0);
        assert!(hull.contains(&State::new(1.0, 1.0, 0.0, 0.0, 0.0, 1.0)));
    }
}
