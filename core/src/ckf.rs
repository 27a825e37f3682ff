//! The centralised Kalman filter: one extended Kalman filter over every agent's (clean) range,
//! the accuracy floor that every report shows. It is a reference computed from the logged
//! measurements, never part of the distributed estimate.

use crate::config::Config;
use crate::ncv::{self, State};
use nalgebra::{Matrix6, RowVector6, Vector3};

/// The CKF's prior: the mean of the agents' initial estimates, position variance `x0_sigma^2`
/// and velocity standard deviation of this many m/s.
pub const PRIOR_VELOCITY_SIGMA: f64 = 2.0;

/// The CKF's estimates `x(k)` for k = 1..=K. `ranges[k - 1][i]` is agent i's range at tick k
/// (`None` where it was missing or not finite).
pub fn run_ckf(
    config: &Config,
    positions: &[Vector3<f64>],
    initial_estimates: &[State],
    ranges: &[Vec<Option<f64>>],
) -> Vec<State> {
    run_ckf_with_covariance(config, positions, initial_estimates, ranges).into_iter().map(|(x, _)| x).collect()
}

/// [`run_ckf`]'s estimates, each with its covariance `P(k)`.
pub fn run_ckf_with_covariance(
    config: &Config,
    positions: &[Vector3<f64>],
    initial_estimates: &[State],
    ranges: &[Vec<Option<f64>>],
) -> Vec<(State, Matrix6<f64>)> {
    let n = initial_estimates.len().max(1) as f64;
    let mut x = initial_estimates.iter().fold(State::zeros(), |acc, e| acc + e) / n;
    let mut p = Matrix6::zeros();
    for axis in 0..3 {
        p[(axis, axis)] = config.x0_sigma * config.x0_sigma;
        p[(axis + 3, axis + 3)] = PRIOR_VELOCITY_SIGMA * PRIOR_VELOCITY_SIGMA;
    }
    let a = ncv::transition(config.dt);
    let q = ncv::process_covariance(config.dt, config.sigma_w);
    // A range noise of zero would make the update singular; the floor of 1 mm keeps it defined.
    let r = config.sigma_r.max(1e-3).powi(2);
    let mut estimates = Vec::with_capacity(ranges.len());
    for tick_ranges in ranges {
        x = a * x;
        p = a * p * a.transpose() + q;
        // Linearise every range at the prediction (a batch EKF update, done row by row since R
        // is diagonal).
        let predicted = x.fixed_rows::<3>(0).into_owned();
        for (agent, range) in positions.iter().zip(tick_ranges) {
            let Some(range) = range else { continue };
            let diff = predicted - agent;
            let distance = diff.norm();
            if distance < 1e-9 {
                continue;
            }
            let u = diff / distance;
            let h = RowVector6::new(u.x, u.y, u.z, 0.0, 0.0, 0.0);
            let expected = distance + u.dot(&(x.fixed_rows::<3>(0) - predicted));
            let s = (h * p * h.transpose())[(0, 0)] + r;
            let k = p * h.transpose() / s;
            x += k * (range - expected);
            let i_kh = Matrix6::identity() - k * h;
            p = i_kh * p * i_kh.transpose() + k * k.transpose() * r;
        }
        estimates.push((x, p));
    }
    estimates
}
