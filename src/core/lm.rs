//! Weighted Levenberg-Marquardt for small problems (paper eqs. 5-7).
//!
//! Normal matrix `X_ik = Σ_j w_j⁻² ∂f_j/∂α_i ∂f_j/∂α_k`, right side
//! `Y_i = Σ_j w_j⁻² (M_j - f_j) ∂f_j/∂α_i`; the step solves
//! `(X + λ diag X) Δα = Y`. With λ = 0 it is the paper's Gauss-Newton step.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The step fell below the tolerance relative to the parameters.
    Converged,
    /// The cost no longer decreased measurably.
    CostStalled,
    MaxIterations,
    /// The normal matrix could not be factored even with damping.
    Singular,
}

/// Result of a fit, as the `levenberg-marquardt` crate's `MinimizationReport`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverReport {
    pub termination: Termination,
    pub iterations: usize,
    /// Root mean square of the unweighted residuals at the solution.
    pub residual_rms: f64,
}

/// One observation: measured value, weight (its 1σ), and the model input.
pub struct Observation<X> {
    pub measured: f64,
    pub sigma: f64,
    pub input: X,
}

/// A model `f(α; x)` with its analytic gradient in α.
pub trait Model<X> {
    fn value_and_gradient(&self, params: &DVector<f64>, input: &X) -> (f64, DVector<f64>);
}

fn cost<X>(model: &impl Model<X>, p: &DVector<f64>, data: &[Observation<X>]) -> f64 {
    data.iter()
        .map(|o| ((o.measured - model.value_and_gradient(p, &o.input).0) / o.sigma).powi(2))
        .sum()
}

pub fn minimise<X>(
    model: &impl Model<X>,
    start: DVector<f64>,
    data: &[Observation<X>],
    max_iterations: usize,
) -> (DVector<f64>, SolverReport) {
    let n = start.len();
    let mut params = start;
    let mut lambda = 1e-6;
    let mut current = cost(model, &params, data);
    let mut termination = Termination::MaxIterations;
    let mut iterations = 0;
    'outer: while iterations < max_iterations {
        iterations += 1;
        let mut normal = DMatrix::<f64>::zeros(n, n);
        let mut right = DVector::<f64>::zeros(n);
        for o in data {
            let (f, grad) = model.value_and_gradient(&params, &o.input);
            let w = o.sigma.powi(-2);
            normal += &grad * grad.transpose() * w;
            right += &grad * ((o.measured - f) * w);
        }
        loop {
            let mut damped = normal.clone();
            for i in 0..n {
                damped[(i, i)] += lambda * normal[(i, i)].max(1e-300);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&right)) else {
                lambda *= 10.0;
                if lambda > 1e12 {
                    termination = Termination::Singular;
                    break 'outer;
                }
                continue;
            };
            let trial = &params + &step;
            let trial_cost = cost(model, &trial, data);
            if trial_cost <= current {
                let small_step = step.norm() <= 1e-12 * (1.0 + params.norm());
                let stalled = current - trial_cost <= 1e-15 * current.max(1e-300);
                params = trial;
                current = trial_cost;
                lambda = (lambda / 10.0).max(1e-12);
                if small_step {
                    termination = Termination::Converged;
                    break 'outer;
                }
                if stalled {
                    termination = Termination::CostStalled;
                    break 'outer;
                }
                break;
            }
            lambda *= 10.0;
            if lambda > 1e12 {
                termination = Termination::CostStalled;
                break 'outer;
            }
        }
    }
    let residual_rms = (data
        .iter()
        .map(|o| (o.measured - model.value_and_gradient(&params, &o.input).0).powi(2))
        .sum::<f64>()
        / data.len().max(1) as f64)
        .sqrt();
    (
        params,
        SolverReport {
            termination,
            iterations,
            residual_rms,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Exponential;
    impl Model<f64> for Exponential {
        fn value_and_gradient(&self, p: &DVector<f64>, x: &f64) -> (f64, DVector<f64>) {
            let e = (p[1] * x).exp();
            (p[0] * e, DVector::from_vec(vec![e, p[0] * x * e]))
        }
    }

    #[test]
    fn recovers_a_nonlinear_model() {
        let data: Vec<_> = (0..20)
            .map(|k| {
                let x = k as f64 * 0.1;
                Observation {
                    measured: 2.0 * (-1.3 * x).exp(),
                    sigma: 0.01,
                    input: x,
                }
            })
            .collect();
        let (p, report) = minimise(&Exponential, DVector::from_vec(vec![1.0, 0.0]), &data, 100);
        assert!(
            (p[0] - 2.0).abs() < 1e-9 && (p[1] + 1.3).abs() < 1e-9,
            "{p}"
        );
        assert!(report.residual_rms < 1e-10);
        assert_ne!(report.termination, Termination::MaxIterations);
    }
}
