//! The dynamic threshold of Algorithm 2 (eq. 9, 11) and the detection statistic.

use crate::config::Statistic;

/// The statistic compared with the threshold: `||gamma||` (`norm`) or `||gamma|| / sqrt(rows)`
/// (`rms`, so that one `b_v` fits every degree).
pub fn statistic(gamma_norm: f64, rows: usize, kind: Statistic) -> f64 {
    match kind {
        Statistic::Norm => gamma_norm,
        Statistic::Rms if rows > 0 => gamma_norm / (rows as f64).sqrt(),
        Statistic::Rms => gamma_norm,
    }
}

/// Eq. 9: `phi_i(k) = ||A||_2 (rho_{k-1,i} + f(k-1) + b_w + b_v)`.
pub fn threshold(norm_a: f64, rho_prev: f64, f_prev: f64, b_w: f64, b_v: f64) -> f64 {
    norm_a * (rho_prev + f_prev + b_w + b_v)
}

/// Eq. 11 with the factor of the profile: `rho_{k,i} = a_rho rho_{k-1,i} + eps delta_{k-1,i} + b_w`.
pub fn next_error_bound(a_rho: f64, rho_prev: f64, eps: f64, delta_prev: f64, b_w: f64) -> f64 {
    a_rho * rho_prev + eps * delta_prev + b_w
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn threshold_and_bound_by_hand() {
        // phi = 1.0512 * (15 + 10 + 0.1 + 2) = 28.48752
        assert_relative_eq!(threshold(1.0512, 15.0, 10.0, 0.1, 2.0), 28.48752, epsilon = 1e-9);
        // rho = 0.8 * 15 + 0.04 * 10 + 0.1 = 12.5
        assert_relative_eq!(next_error_bound(0.8, 15.0, 0.04, 10.0, 0.1), 12.5, epsilon = 1e-12);
    }

    #[test]
    fn forgetting_bound_converges_and_the_papers_diverges() {
        let (mut forget, mut paper) = (15.0, 15.0);
        for _ in 0..200 {
            forget = next_error_bound(0.8, forget, 0.04, 2.0, 0.1);
            paper = next_error_bound(1.0512, paper, 0.04, 2.0, 0.1);
        }
        // Fixed point (0.04 * 2 + 0.1) / 0.2 = 0.9.
        assert_relative_eq!(forget, 0.9, epsilon = 1e-9);
        assert!(paper > 1e5, "{paper}");
    }

    #[test]
    fn statistic_by_hand() {
        assert_relative_eq!(statistic(6.0, 4, Statistic::Rms), 3.0);
        assert_eq!(statistic(6.0, 4, Statistic::Norm), 6.0);
    }
}
