//! A prediction-free check of one range against others (the dkf's detector): the target's
//! position fitted to the other ranges alone (Gauss-Newton least squares from a starting
//! point), then the own range's normalised residual against that fit. A wrong prediction (a
//! manoeuvre the motion model did not expect) moves every range the same way against the
//! prediction, but not against each other; a wrong own range stands out against the others.

use nalgebra::{Matrix3, Vector3};

/// Gauss-Newton steps from the starting point: the prediction is within metres of the target
/// at tens of metres' range, where one step already leaves a linearisation error far below
/// the range noise; the second makes sure.
const STEPS: usize = 2;

/// Fewest ranges that fix a position in 3D (with a margin over 3 against near-degenerate
/// geometry, judged by the fit's covariance too).
const MIN_RANGES: usize = 4;

/// The fitted position of a target with ranges `ranges` (sensor position, range) of standard
/// deviation `sigma_r`, from `start`, and its covariance. `None` with fewer than
/// [`MIN_RANGES`] ranges or a geometry that does not fix the position.
pub fn fit_position(
    start: &Vector3<f64>,
    ranges: &[(Vector3<f64>, f64)],
    sigma_r: f64,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    if ranges.len() < MIN_RANGES {
        return None;
    }
    let mut x = *start;
    let mut covariance = Matrix3::zeros();
    for _ in 0..STEPS {
        let mut normal = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        for (at, r) in ranges {
            let offset = x - at;
            let distance = offset.norm();
            if !(distance > 0.0 && r.is_finite()) {
                return None;
            }
            let u = offset / distance;
            normal += u * u.transpose();
            rhs += u * (r - distance);
        }
        let inverse = normal.try_inverse()?;
        x += inverse * rhs;
        covariance = inverse * (sigma_r * sigma_r);
    }
    let finite = x.iter().chain(covariance.iter()).all(|v| v.is_finite());
    finite.then_some((x, covariance))
}

/// The range `range` measured at `position` against the position fitted to others.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossCheck {
    /// `r - ||x - p||`, metres.
    pub residual: f64,
    /// Its variance when every range is clean, `u^T C u + sigma_r^2`, m^2.
    pub variance: f64,
}

impl CrossCheck {
    /// The squared normalised residual: chi-square with one degree of freedom when clean.
    pub fn nis(&self) -> f64 {
        self.residual * self.residual / self.variance
    }
}

/// [`fit_position`] with a single range that disagrees with the rest of the fit by more than
/// `outlier` (a squared normalised residual) left out, so that one bad range does not move it.
pub fn fit_position_robust(
    start: &Vector3<f64>,
    ranges: &[(Vector3<f64>, f64)],
    sigma_r: f64,
    outlier: f64,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    let fit = fit_position(start, ranges, sigma_r)?;
    let worst = ranges
        .iter()
        .enumerate()
        .map(|(k, (at, r))| (k, ((r - (fit.0 - at).norm()) / sigma_r).powi(2)))
        .max_by(|a, b| a.1.total_cmp(&b.1));
    match worst {
        Some((k, residual)) if residual > outlier => {
            let rest: Vec<(Vector3<f64>, f64)> =
                ranges.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, o)| *o).collect();
            Some(fit_position(&fit.0, &rest, sigma_r).unwrap_or(fit))
        }
        _ => Some(fit),
    }
}

/// The range `range` measured at `position` against a fitted position `fit` and its covariance.
pub fn check_range(
    fit: &(Vector3<f64>, Matrix3<f64>),
    position: &Vector3<f64>,
    range: f64,
    sigma_r: f64,
) -> Option<CrossCheck> {
    let offset = fit.0 - position;
    let distance = offset.norm();
    if !(distance > 0.0) {
        return None;
    }
    let u = offset / distance;
    let variance = (u.transpose() * fit.1 * u)[(0, 0)] + sigma_r * sigma_r;
    Some(CrossCheck { residual: range - distance, variance })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensors() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(0.0, 100.0, 0.0),
            Vector3::new(0.0, 0.0, 100.0),
            Vector3::new(100.0, 100.0, 100.0),
            Vector3::new(100.0, 0.0, 100.0),
        ]
    }

    fn ranges_to(target: &Vector3<f64>, at: &[Vector3<f64>]) -> Vec<(Vector3<f64>, f64)> {
        at.iter().map(|p| (*p, (target - p).norm())).collect()
    }

    #[test]
    fn exact_ranges_give_the_target_from_a_start_metres_off() {
        let target = Vector3::new(40.0, 55.0, 30.0);
        let (x, covariance) =
            fit_position(&(target + Vector3::new(3.0, -2.0, 1.0)), &ranges_to(&target, &sensors()), 0.3)
                .expect("a fit");
        // Two Gauss-Newton steps from 3.7 m off leave micrometres (measured 8e-6 m): far below
        // the range noise of 0.3 m.
        assert!((x - target).norm() < 1e-4, "{x} vs {target}");
        assert!(
            covariance.trace() > 0.0 && covariance.trace() < 0.3,
            "a few ranges of 0.3 m fix it to tenths of a metre: {covariance}"
        );
        assert_eq!(
            fit_position(&target, &ranges_to(&target, &sensors()[..3]), 0.3),
            None,
            "three ranges do not fix a point in 3D"
        );
    }

    #[test]
    fn a_wrong_prediction_is_not_a_wrong_range_but_a_biased_range_is() {
        let target = Vector3::new(40.0, 55.0, 30.0);
        let all = sensors();
        let (own, others) = (all[0], ranges_to(&target, &all[1..]));
        // A prediction 4 m off (a manoeuvre): the own exact range still agrees with the others.
        let start = target + Vector3::new(-4.0, 3.0, 0.0);
        let fit = fit_position_robust(&start, &others, 0.3, 15.0).expect("a fit");
        let clean = check_range(&fit, &own, (target - own).norm(), 0.3).expect("a check").nis();
        assert!(clean < 1e-6, "{clean}");
        // 3 m on the own range: far beyond the chi-square (1) quantile of 1e-4, 15.1.
        let biased = check_range(&fit, &own, (target - own).norm() + 3.0, 0.3).expect("a check").nis();
        assert!(biased > 15.1, "{biased}");
    }

    #[test]
    fn one_bad_neighbour_range_is_left_out() {
        let target = Vector3::new(40.0, 55.0, 30.0);
        let all: Vec<Vector3<f64>> =
            sensors().into_iter().chain([Vector3::new(0.0, 100.0, 100.0), Vector3::new(50.0, 0.0, 0.0)]).collect();
        let (own, mut others) = (all[0], ranges_to(&target, &all[1..]));
        others[2].1 += 20.0;
        let fit = fit_position_robust(&target, &others, 0.3, 15.0).expect("a fit");
        let nis = check_range(&fit, &own, (target - own).norm(), 0.3).expect("a check").nis();
        assert!(nis < 1e-6, "the 20 m outlier left out, the own clean range agrees: {nis}");
    }
}
