//! The nearly-constant-velocity model of the paper's eq. 1-2: state `x = [p; v]` in R^6.

use nalgebra::{Matrix6, Matrix6x3, Vector3, Vector6};

/// The state vector `[px, py, pz, vx, vy, vz]`.
pub type State = Vector6<f64>;

/// The transition matrix `A` of eq. 2 for sampling interval `dt`.
pub fn transition(dt: f64) -> Matrix6<f64> {
    let mut a = Matrix6::identity();
    for axis in 0..3 {
        a[(axis, axis + 3)] = dt;
    }
    a
}

/// The input matrix `B` of eq. 2 for sampling interval `dt`.
pub fn input(dt: f64) -> Matrix6x3<f64> {
    let mut b = Matrix6x3::zeros();
    for axis in 0..3 {
        b[(axis, axis)] = dt * dt / 2.0;
        b[(axis + 3, axis)] = dt;
    }
    b
}

/// `A x`, written out so that it costs six multiply-adds instead of a 6x6 product
/// (and gives the same bits as `transition(dt) * x`: each row has exactly two terms).
pub fn predict(x: &State, dt: f64) -> State {
    State::new(x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5], x[3], x[4], x[5])
}

/// Spectral norm `||A||_2`. `A` is a Kronecker product of `[[1, dt], [0, 1]]` with `I3`, whose
/// largest singular value is `(dt + sqrt(dt^2 + 4)) / 2` (1.0512 for dt = 0.1).
pub fn transition_norm(dt: f64) -> f64 {
    (dt.abs() + (dt * dt + 4.0).sqrt()) / 2.0
}

/// `x(k) = A x(k-1) + B w(k-1)`.
pub fn propagate(x: &State, w: &Vector3<f64>, dt: f64) -> State {
    let mut next = predict(x, dt);
    let half_dt2 = dt * dt / 2.0;
    for axis in 0..3 {
        next[axis] += half_dt2 * w[axis];
        next[axis + 3] += dt * w[axis];
    }
    next
}

/// The process noise covariance `sigma_w^2 B B^T`.
pub fn process_covariance(dt: f64, sigma_w: f64) -> Matrix6<f64> {
    let b = input(dt);
    b * b.transpose() * (sigma_w * sigma_w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn spectral_norm_matches_svd_and_the_design_value() {
        let dt = 0.1;
        let svd = transition(dt).svd(false, false);
        let largest = svd.singular_values.max();
        assert_relative_eq!(transition_norm(dt), largest, epsilon = 1e-12);
        assert_relative_eq!(transition_norm(dt), 1.051249, epsilon = 1e-6);
    }

    #[test]
    fn predict_equals_matrix_product_bit_for_bit() {
        let x = State::new(1.25, -3.5, 7.0, 0.3, -0.7, 1.1);
        assert_eq!(predict(&x, 0.1), transition(0.1) * x);
    }

    #[test]
    fn propagate_by_hand() {
        // p = 1 + 0.1*2 + 0.005*4 = 1.22, v = 2 + 0.1*4 = 2.4
        let x = State::new(1.0, 0.0, 0.0, 2.0, 0.0, 0.0);
        let next = propagate(&x, &Vector3::new(4.0, 0.0, 0.0), 0.1);
        assert_relative_eq!(next[0], 1.22, epsilon = 1e-12);
        assert_relative_eq!(next[3], 2.4, epsilon = 1e-12);
        let direct = transition(0.1) * x + input(0.1) * Vector3::new(4.0, 0.0, 0.0);
        assert_relative_eq!(next, direct, epsilon = 1e-12);
    }
}
