//! Bounded nonlinear least squares: Levenberg–Marquardt on nalgebra, the Jacobian by
//! forward differences (its columns evaluated in parallel), bounds kept by projection
//! with an active set, and after convergence the statistics a user needs to trust a
//! fit: each parameter's standard error, the correlations, and the parameters the data
//! cannot determine (a near-zero or near-dependent column of the Jacobian), which are
//! held at their given values and the rest fitted again.
//!
//! Generic over the model: `residuals(params) -> Vec<f64>` for the full parameter
//! vector (held ones included). The sensor's distance-curve fit uses it; so can a
//! robot calibration.
#![warn(unreachable_pub)]

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// One parameter of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub name: String,
    /// The starting value; a held or undetermined parameter keeps it.
    pub value: f64,
    pub lower: f64,
    pub upper: f64,
    /// The parameter's typical size: the unit the solver steps in (finite differences
    /// take 1e-6 of it).
    pub scale: f64,
    /// Fitted (true) or held at `value` (false).
    pub free: bool,
    /// Never held as undetermined (a scale the model cannot do without); its standard
    /// error still says how well it is known.
    pub required: bool,
}

impl Parameter {
    pub fn free(name: &str, value: f64, lower: f64, upper: f64, scale: f64) -> Self {
        Self {
            name: name.to_string(),
            value,
            lower,
            upper,
            scale,
            free: true,
            required: false,
        }
    }

    /// This parameter, never held as undetermined.
    pub fn required(mut self) -> Self {
        self.required = true;
        self
    }
}

/// How hard the solver tries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Jacobian evaluations at most (each costs one residual call per free parameter).
    pub max_iterations: usize,
    /// Converged when two accepted steps in a row lower the sum of squares by less than
    /// this fraction each, or one moves no parameter by more than this many of its
    /// scales × 1e-3.
    pub tolerance: f64,
    /// Forward-difference step, in units of each parameter's scale.
    pub difference_step: f64,
    /// A parameter is undetermined where the normalised normal matrix has an
    /// eigenvalue below this (1e-8 ~ a correlation of 0.99999999 between two).
    pub determinacy: f64,
    /// A parameter is undetermined where its standard error exceeds this many of its
    /// scales.
    pub vagueness: f64,
    /// Threads for the Jacobian's columns.
    pub threads: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            tolerance: 1e-7,
            difference_step: 1e-6,
            determinacy: 1e-8,
            vagueness: 1.0,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
}

/// What became of a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// Fitted inside its bounds.
    Fitted,
    /// Fitted, and ended on a bound (its standard error is not meaningful).
    AtBound,
    /// Not free: held at the given value.
    Held,
    /// Free, but the data cannot determine it: held at the given value.
    Undetermined,
}

/// One parameter after the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedParameter {
    pub name: String,
    pub value: f64,
    /// One standard deviation, from the residual variance and the inverse normal
    /// matrix (fitted parameters only).
    pub std_error: Option<f64>,
    pub status: Status,
}

/// The result of [`fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Every parameter, in the order given.
    pub parameters: Vec<FittedParameter>,
    /// Names of the parameters `correlations` is over (those with status `fitted`).
    pub correlated: Vec<String>,
    /// Correlation matrix of the fitted parameters, row by row.
    pub correlations: Vec<Vec<f64>>,
    /// The residuals at the solution.
    pub residuals: Vec<f64>,
    pub sum_of_squares: f64,
    /// Whether the solver met its tolerance within `max_iterations`.
    pub converged: bool,
    pub iterations: usize,
    /// The free parameters held because the data cannot determine them.
    pub undetermined: Vec<String>,
}

impl FitReport {
    /// The fitted value of `name`.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.value)
    }

    pub fn values(&self) -> Vec<f64> {
        self.parameters.iter().map(|p| p.value).collect()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("{points} residuals cannot determine {free} free parameters")]
    TooFewResiduals { points: usize, free: usize },
    #[error("parameter {name}: bounds [{lower}, {upper}] and scale {scale} must be ordered and finite, and the start {value} inside them")]
    BadParameter {
        name: String,
        value: f64,
        lower: f64,
        upper: f64,
        scale: f64,
    },
    #[error("the residuals are not finite at the start ({name} = {value} and the rest given)")]
    NotFiniteAtStart { name: String, value: f64 },
    #[error("the residual function returned {got} residuals, then {now}")]
    LengthChanged { got: usize, now: usize },
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Fits the free parameters of `params` so that the sum of squares of `residuals` is
/// least, within the bounds; see the crate's documentation.
pub fn fit<F>(
    residuals: F,
    params: &[Parameter],
    options: &FitOptions,
) -> Result<FitReport, FitError>
where
    F: Fn(&[f64]) -> Vec<f64> + Sync,
{
    for p in params {
        let ok = p.lower.is_finite()
            && p.upper.is_finite()
            && p.lower <= p.upper
            && p.scale.is_finite()
            && p.scale > 0.0
            && p.value >= p.lower
            && p.value <= p.upper;
        if !ok {
            return Err(FitError::BadParameter {
                name: p.name.clone(),
                value: p.value,
                lower: p.lower,
                upper: p.upper,
                scale: p.scale,
            });
        }
    }
    let start: Vec<f64> = params.iter().map(|p| p.value).collect();
    let r0 = residuals(&start);
    if r0.iter().any(|v| !v.is_finite()) {
        let p = params.first();
        return Err(FitError::NotFiniteAtStart {
            name: p.map_or(String::new(), |p| p.name.clone()),
            value: p.map_or(f64::NAN, |p| p.value),
        });
    }
    let free = params.iter().filter(|p| p.free).count();
    if r0.len() < free {
        return Err(FitError::TooFewResiduals {
            points: r0.len(),
            free,
        });
    }
    let mut held: Vec<bool> = params.iter().map(|p| !p.free).collect();
    let mut undetermined = Vec::new();
    let mut total_iterations = 0;
    let mut from = start.clone();
    loop {
        let solved = solve(&residuals, params, &held, &from, r0.len(), options)?;
        total_iterations += solved.iterations;
        let stats = statistics(&residuals, params, &held, &solved.x, &solved.r, options)?;
        match stats.undetermined {
            Some(i) => {
                held[i] = true;
                undetermined.push(params[i].name.clone());
                // Go on from where the fit stopped, this parameter back at its value.
                from = solved.x.clone();
                from[i] = start[i];
            }
            None => {
                let parameters = params
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let status = if !p.free {
                            Status::Held
                        } else if undetermined.contains(&p.name) {
                            Status::Undetermined
                        } else if stats.at_bound[i] {
                            Status::AtBound
                        } else {
                            Status::Fitted
                        };
                        FittedParameter {
                            name: p.name.clone(),
                            value: solved.x[i],
                            std_error: stats.std_error[i],
                            status,
                        }
                    })
                    .collect();
                return Ok(FitReport {
                    parameters,
                    correlated: stats
                        .correlated
                        .iter()
                        .map(|&i| params[i].name.clone())
                        .collect(),
                    correlations: stats.correlations,
                    sum_of_squares: sum_sq(&solved.r),
                    residuals: solved.r,
                    converged: solved.converged,
                    iterations: total_iterations,
                    undetermined,
                });
            }
        }
    }
}

struct Solved {
    x: Vec<f64>,
    r: Vec<f64>,
    converged: bool,
    iterations: usize,
}

/// The Jacobian's columns for parameters `cols` at `x` (residuals `r` there), in units
/// of each parameter's scale; steps turn back at an upper bound.
fn jacobian<F>(
    residuals: &F,
    params: &[Parameter],
    cols: &[usize],
    x: &[f64],
    r: &[f64],
    options: &FitOptions,
) -> Result<DMatrix<f64>, FitError>
where
    F: Fn(&[f64]) -> Vec<f64> + Sync,
{
    let column = |i: usize| -> Vec<f64> {
        let p = &params[i];
        let mut h = options.difference_step * p.scale;
        if x[i] + h > p.upper {
            h = -h;
        }
        let mut xh = x.to_vec();
        xh[i] += h;
        let rh = residuals(&xh);
        let f = p.scale / h;
        rh.iter()
            .zip(r)
            .map(|(a, b)| (a - b) * f)
            .chain(std::iter::repeat(f64::NAN))
            .take(r.len().max(rh.len()))
            .collect()
    };
    let threads = options.threads.max(1).min(cols.len().max(1));
    let mut out: Vec<Vec<f64>> = vec![Vec::new(); cols.len()];
    if threads <= 1 {
        for (o, &i) in out.iter_mut().zip(cols) {
            *o = column(i);
        }
    } else {
        let chunk = cols.len().div_ceil(threads);
        std::thread::scope(|s| {
            for (os, is) in out.chunks_mut(chunk).zip(cols.chunks(chunk)) {
                let column = &column;
                s.spawn(move || {
                    for (o, &i) in os.iter_mut().zip(is) {
                        *o = column(i);
                    }
                });
            }
        });
    }
    for c in &out {
        if c.len() != r.len() {
            return Err(FitError::LengthChanged {
                got: r.len(),
                now: c.len(),
            });
        }
    }
    Ok(DMatrix::from_fn(r.len(), cols.len(), |row, col| {
        let v = out[col][row];
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }))
}

fn at_lower(p: &Parameter, x: f64) -> bool {
    x <= p.lower + 1e-12 * p.scale
}

fn at_upper(p: &Parameter, x: f64) -> bool {
    x >= p.upper - 1e-12 * p.scale
}

fn solve<F>(
    residuals: &F,
    params: &[Parameter],
    held: &[bool],
    start: &[f64],
    n: usize,
    options: &FitOptions,
) -> Result<Solved, FitError>
where
    F: Fn(&[f64]) -> Vec<f64> + Sync,
{
    let mut x = start.to_vec();
    let mut r = residuals(&x);
    let mut ssr = sum_sq(&r);
    let free: Vec<usize> = (0..params.len()).filter(|&i| !held[i]).collect();
    if free.is_empty() {
        return Ok(Solved {
            x,
            r,
            converged: true,
            iterations: 0,
        });
    }
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut small_before = false;
    while iterations < options.max_iterations {
        iterations += 1;
        let j = jacobian(residuals, params, &free, &x, &r, options)?;
        let rv = DVector::from_column_slice(&r);
        let g = j.transpose() * &rv; // gradient / 2, in scaled units
                                     // Active set: a parameter on a bound whose descent direction points out of it.
        let active: Vec<usize> = (0..free.len())
            .filter(|&c| {
                let p = &params[free[c]];
                (at_lower(p, x[free[c]]) && g[c] > 0.0) || (at_upper(p, x[free[c]]) && g[c] < 0.0)
            })
            .collect();
        let inactive: Vec<usize> = (0..free.len()).filter(|c| !active.contains(c)).collect();
        if inactive.is_empty() {
            return Ok(Solved {
                x,
                r,
                converged: true,
                iterations,
            });
        }
        let ji = j.select_columns(&inactive);
        let a = ji.transpose() * &ji;
        let gi = ji.transpose() * &rv;
        let gnorm = gi.amax();
        if gnorm <= 1e-15 * (1.0 + ssr) || ssr == 0.0 {
            return Ok(Solved {
                x,
                r,
                converged: true,
                iterations,
            });
        }
        let diag_max = (0..a.nrows()).map(|i| a[(i, i)]).fold(0.0, f64::max);
        let mut accepted = false;
        while lambda < 1e16 {
            let mut m = a.clone();
            for i in 0..m.nrows() {
                m[(i, i)] += lambda * a[(i, i)].max(1e-12 * diag_max.max(1e-300));
            }
            let Some(chol) = m.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-&gi));
            let mut xn = x.clone();
            let mut biggest: f64 = 0.0;
            for (c, &col) in inactive.iter().enumerate() {
                let i = free[col];
                let p = &params[i];
                let v = (x[i] + step[c] * p.scale).clamp(p.lower, p.upper);
                biggest = biggest.max(((v - x[i]) / p.scale).abs());
                xn[i] = v;
            }
            let rn = residuals(&xn);
            if rn.len() != n {
                return Err(FitError::LengthChanged {
                    got: n,
                    now: rn.len(),
                });
            }
            let sn = sum_sq(&rn);
            if sn.is_finite() && sn <= ssr {
                let gain = ssr - sn;
                x = xn;
                r = rn;
                ssr = sn;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                // Two small gains in a row (one can be a damped step), or no movement.
                let small = gain <= options.tolerance * ssr.max(1e-300);
                if (small && small_before) || biggest <= options.tolerance * 1e-3 {
                    return Ok(Solved {
                        x,
                        r,
                        converged: true,
                        iterations,
                    });
                }
                if biggest <= 1e-14 {
                    return Ok(Solved {
                        x,
                        r,
                        converged: true,
                        iterations,
                    });
                }
                small_before = small;
                break;
            }
            lambda *= 4.0;
        }
        if !accepted {
            // No step lowers the sum of squares: a minimum, to the model's precision.
            return Ok(Solved {
                x,
                r,
                converged: true,
                iterations,
            });
        }
    }
    Ok(Solved {
        x,
        r,
        converged: false,
        iterations,
    })
}

struct Statistics {
    std_error: Vec<Option<f64>>,
    at_bound: Vec<bool>,
    correlated: Vec<usize>,
    correlations: Vec<Vec<f64>>,
    /// A free parameter the data cannot determine (the worst one), if any.
    undetermined: Option<usize>,
}

fn statistics<F>(
    residuals: &F,
    params: &[Parameter],
    held: &[bool],
    x: &[f64],
    r: &[f64],
    options: &FitOptions,
) -> Result<Statistics, FitError>
where
    F: Fn(&[f64]) -> Vec<f64> + Sync,
{
    let mut out = Statistics {
        std_error: vec![None; params.len()],
        at_bound: vec![false; params.len()],
        correlated: Vec::new(),
        correlations: Vec::new(),
        undetermined: None,
    };
    let free: Vec<usize> = (0..params.len()).filter(|&i| !held[i]).collect();
    if free.is_empty() {
        return Ok(out);
    }
    let j = jacobian(residuals, params, &free, x, r, options)?;
    // Columns that carry nothing: the data does not depend on the parameter at all.
    let norms: Vec<f64> = (0..free.len()).map(|c| j.column(c).norm()).collect();
    let biggest = norms.iter().copied().fold(0.0, f64::max);
    if let Some(c) = (0..free.len())
        .find(|&c| !params[free[c]].required && norms[c] <= 1e-9 * biggest.max(1e-300))
    {
        out.undetermined = Some(free[c]);
        return Ok(out);
    }
    // Near dependence: the smallest eigenvalue of the normalised normal matrix.
    let a = j.transpose() * &j;
    let d: Vec<f64> = (0..free.len()).map(|i| a[(i, i)].sqrt()).collect();
    let c = DMatrix::from_fn(free.len(), free.len(), |i, k| a[(i, k)] / (d[i] * d[k]));
    let eig = c.clone().symmetric_eigen();
    let (imin, emin) =
        eig.eigenvalues
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (i, e)| if e < b.1 { (i, e) } else { b },
            );
    if emin < options.determinacy {
        let v = eig.eigenvectors.column(imin);
        if let Some(worst) = (0..free.len())
            .filter(|&c| !params[free[c]].required)
            .max_by(|&p, &q| v[p].abs().total_cmp(&v[q].abs()))
        {
            out.undetermined = Some(free[worst]);
            return Ok(out);
        }
    }
    for &i in &free {
        out.at_bound[i] = at_lower(&params[i], x[i]) || at_upper(&params[i], x[i]);
    }
    let inner: Vec<usize> = (0..free.len())
        .filter(|&c| !out.at_bound[free[c]])
        .collect();
    if inner.is_empty() {
        return Ok(out);
    }
    let ji = j.select_columns(&inner);
    let Some(inv) = (ji.transpose() * &ji).try_inverse() else {
        return Ok(out);
    };
    let dof = (r.len() as f64 - inner.len() as f64).max(1.0);
    let s2 = sum_sq(r) / dof;
    for (a, &ca) in inner.iter().enumerate() {
        let i = free[ca];
        out.std_error[i] = Some((s2 * inv[(a, a)]).max(0.0).sqrt() * params[i].scale);
    }
    // A standard error larger than the parameter's own scale: the data cannot fix it.
    let vague = inner
        .iter()
        .map(|&c| free[c])
        .filter(|&i| !params[i].required)
        .filter_map(|i| out.std_error[i].map(|e| (i, e / params[i].scale)))
        .filter(|&(_, rel)| rel > options.vagueness)
        .max_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((i, _)) = vague {
        out.undetermined = Some(i);
        return Ok(out);
    }
    out.correlated = inner.iter().map(|&c| free[c]).collect();
    out.correlations = (0..inner.len())
        .map(|a| {
            (0..inner.len())
                .map(|b| inv[(a, b)] / (inv[(a, a)] * inv[(b, b)]).sqrt())
                .collect()
        })
        .collect();
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// An exponential decay y = a e^(−b t) + c with noise-free data: the fit recovers
    /// the parameters that made it from a poor start.
    #[test]
    fn recovers_the_parameters_of_noise_free_data() {
        let t: Vec<f64> = (0..30).map(|i| 0.2 * i as f64).collect();
        let truth = [2.5, 1.3, 0.4];
        let y: Vec<f64> = t
            .iter()
            .map(|t| truth[0] * (-truth[1] * t).exp() + truth[2])
            .collect();
        let res = |p: &[f64]| -> Vec<f64> {
            t.iter()
                .zip(&y)
                .map(|(t, y)| p[0] * (-p[1] * t).exp() + p[2] - y)
                .collect()
        };
        let params = [
            Parameter::free("a", 1.0, 0.0, 10.0, 1.0),
            Parameter::free("b", 0.3, 0.01, 10.0, 1.0),
            Parameter::free("c", 0.0, -5.0, 5.0, 1.0),
        ];
        let f = fit(res, &params, &FitOptions::default()).unwrap();
        assert!(f.converged);
        for (got, want) in f.values().iter().zip(truth) {
            assert!((got - want).abs() < 1e-7, "{got} vs {want}");
        }
        assert!(f.undetermined.is_empty());
    }

    /// A straight line through noisy points: the standard errors and the correlation
    /// agree with the textbook formulas of ordinary least squares.
    #[test]
    fn straight_line_errors_match_ordinary_least_squares() {
        let x: Vec<f64> = (0..12).map(f64::from).collect();
        let noise = [
            0.3, -0.2, 0.1, 0.4, -0.5, 0.2, -0.1, 0.0, 0.3, -0.3, 0.2, -0.4,
        ];
        let y: Vec<f64> = x
            .iter()
            .zip(noise)
            .map(|(x, e)| 1.0 + 0.5 * x + e)
            .collect();
        let res = |p: &[f64]| -> Vec<f64> {
            x.iter().zip(&y).map(|(x, y)| p[0] + p[1] * x - y).collect()
        };
        let params = [
            Parameter::free("intercept", 0.0, -10.0, 10.0, 1.0),
            Parameter::free("slope", 0.0, -10.0, 10.0, 1.0),
        ];
        let f = fit(res, &params, &FitOptions::default()).unwrap();
        let n = x.len() as f64;
        let mx = x.iter().sum::<f64>() / n;
        let my = y.iter().sum::<f64>() / n;
        let sxx: f64 = x.iter().map(|x| (x - mx).powi(2)).sum();
        let slope = x
            .iter()
            .zip(&y)
            .map(|(x, y)| (x - mx) * (y - my))
            .sum::<f64>()
            / sxx;
        let icpt = my - slope * mx;
        let ssr: f64 = x
            .iter()
            .zip(&y)
            .map(|(x, y)| (y - icpt - slope * x).powi(2))
            .sum();
        let s2 = ssr / (n - 2.0);
        let se_slope = (s2 / sxx).sqrt();
        let se_icpt = (s2 * (1.0 / n + mx * mx / sxx)).sqrt();
        let corr = -mx / (mx * mx + sxx / n).sqrt();
        let p = &f.parameters;
        assert!((p[0].value - icpt).abs() < 1e-8 && (p[1].value - slope).abs() < 1e-8);
        assert!((p[0].std_error.unwrap() - se_icpt).abs() < 1e-6 * se_icpt);
        assert!((p[1].std_error.unwrap() - se_slope).abs() < 1e-6 * se_slope);
        assert!(
            (f.correlations[0][1] - corr).abs() < 1e-6,
            "{:?}",
            f.correlations
        );
    }

    /// y = (a·b) x: only the product is determined; one of the two is named and held at
    /// its given value, the other fits the product.
    #[test]
    fn names_and_holds_a_parameter_the_data_cannot_determine() {
        let x: Vec<f64> = (1..10).map(f64::from).collect();
        let res = |p: &[f64]| -> Vec<f64> { x.iter().map(|x| p[0] * p[1] * x - 6.0 * x).collect() };
        let params = [
            Parameter::free("a", 1.5, 0.1, 10.0, 1.0),
            Parameter::free("b", 1.0, 0.1, 10.0, 1.0),
            Parameter::free("unused", 3.0, 0.0, 10.0, 1.0),
        ];
        let f = fit(res, &params, &FitOptions::default()).unwrap();
        assert_eq!(f.undetermined.len(), 2, "{f:?}");
        assert!(f.undetermined.contains(&"unused".to_string()));
        assert_eq!(f.value("unused"), Some(3.0));
        let (a, b) = (f.value("a").unwrap(), f.value("b").unwrap());
        assert!((a * b - 6.0).abs() < 1e-8, "{a} {b}");
        assert!(a == 1.5 || b == 1.0);
    }

    /// The optimum lies outside the bounds: the fit stops on the bound and says so.
    #[test]
    fn stops_on_a_bound_and_reports_it() {
        let res = |p: &[f64]| vec![p[0] - 5.0, 0.1 * (p[0] - 5.0)];
        let params = [Parameter::free("p", 1.0, 0.0, 2.0, 1.0)];
        let f = fit(res, &params, &FitOptions::default()).unwrap();
        assert_eq!(f.parameters[0].value, 2.0);
        assert_eq!(f.parameters[0].status, Status::AtBound);
    }

    #[test]
    fn refuses_fewer_residuals_than_free_parameters() {
        let res = |p: &[f64]| vec![p[0] + p[1]];
        let params = [
            Parameter::free("a", 1.0, 0.0, 2.0, 1.0),
            Parameter::free("b", 1.0, 0.0, 2.0, 1.0),
        ];
        assert_eq!(
            fit(res, &params, &FitOptions::default()).unwrap_err(),
            FitError::TooFewResiduals { points: 1, free: 2 }
        );
    }

    /// The iteration limit is reported, not hidden.
    #[test]
    fn reports_a_fit_that_runs_out_of_iterations() {
        let res = |p: &[f64]| vec![(p[0] - 3.0).powi(3) + 1e-3 * p[0], p[0] - 3.0];
        let params = [Parameter::free("p", 0.0, -10.0, 10.0, 1.0)];
        let opts = FitOptions {
            max_iterations: 1,
            ..FitOptions::default()
        };
        assert!(!fit(res, &params, &opts).unwrap().converged);
    }
}
