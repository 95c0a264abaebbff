//! Small statistics used by the calibration: means and variances over rows, pooled variances,
//! an errors-in-variables slope and a one-dimensional minimum search.

use std::ops::Range;

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// A value with its standard error (1σ), in the value's unit.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// Its standard error.
    pub std_err: f64,
}

impl Estimate {
    /// A value with its standard error.
    pub fn new(value: f64, std_err: f64) -> Self {
        Estimate { value, std_err }
    }
}

/// Mean of `f(k)` over the rows `rows`, per component.
pub fn mean(rows: Range<usize>, f: impl Fn(usize) -> V3) -> V3 {
    let n = rows.len() as f64;
    rows.map(f).sum::<V3>() / n
}

/// Mean and sample variance (divisor `n − 1`, at least 1) of `f(k)` over the rows `rows`, per
/// component.
pub fn mean_var(rows: Range<usize>, f: impl Fn(usize) -> V3) -> (V3, V3) {
    let n = rows.len() as f64;
    let mean = rows.clone().map(&f).sum::<V3>() / n;
    let var = rows
        .map(|k| {
            let d = f(k) - mean;
            d.component_mul(&d)
        })
        .sum::<V3>()
        / (n - 1.0).max(1.0);
    (mean, var)
}

/// Pooled variance of groups given as `(sample variance, sample count)`, each weighted by its
/// degrees of freedom `n − 1`.
pub fn pooled_variance(groups: impl Iterator<Item = (V3, usize)> + Clone) -> V3 {
    let dof = |n: usize| (n as f64 - 1.0).max(0.0);
    let total: f64 = groups.clone().map(|(_, n)| dof(n)).sum();
    groups.map(|(var, n)| var * dof(n)).sum::<V3>() / total.max(1.0)
}

/// Sample variance (divisor `n − 1`) of `values`; 0 with fewer than two values.
pub fn variance_of(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let (n, s) = values
        .clone()
        .fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    if n < 2 {
        return 0.0;
    }
    let mean = s / n as f64;
    values.map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)
}

/// An errors-in-variables slope through the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemingFit {
    /// The slope `K` of `φ = K y`.
    pub slope: f64,
    /// Its standard error.
    pub std_err: f64,
    /// Correlation of `φ` and `y` (about the origin).
    pub correlation: f64,
}

/// Errors-in-variables slope of `φ = K y` through the origin (Deming regression), both signals
/// noisy with per-sample variances `var_phi` and `var_y`.
pub fn deming_slope(phi: &[f64], y: &[f64], var_phi: f64, var_y: f64) -> DemingFit {
    let n = phi.len() as f64;
    let syy: f64 = y.iter().map(|v| v * v).sum();
    let sff: f64 = phi.iter().map(|v| v * v).sum();
    let sfy: f64 = phi.iter().zip(y).map(|(a, b)| a * b).sum();
    let correlation = if sff > 0.0 && syy > 0.0 {
        sfy / (sff * syy).sqrt()
    } else {
        0.0
    };
    let k = if var_y <= 0.0 || sfy == 0.0 {
        if syy > 0.0 { sfy / syy } else { 0.0 }
    } else {
        let lambda = var_phi / var_y;
        let d = sff - lambda * syy;
        (d + (d * d + 4.0 * lambda * sfy * sfy).sqrt()) / (2.0 * sfy)
    };
    let res: f64 = phi.iter().zip(y).map(|(a, b)| (a - k * b).powi(2)).sum();
    let signal = (syy - n * var_y).max(0.5 * syy).max(f64::MIN_POSITIVE);
    let std_err = (res / (n - 1.0).max(1.0) / signal).sqrt();
    DemingFit {
        slope: k,
        std_err,
        correlation,
    }
}

/// Golden-section minimum of `f` on `[lo, hi]` to `tol`.
pub fn golden_section(mut lo: f64, mut hi: f64, tol: f64, f: &mut impl FnMut(f64) -> f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = hi - r * (hi - lo);
    let mut x2 = lo + r * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    while hi - lo > tol {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - r * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + r * (hi - lo);
            f2 = f(x2);
        }
    }
    0.5 * (lo + hi)
}

/// Nelder–Mead minimum of `f` over `N` parameters from `x0`, the initial simplex spanned by
/// `step` along each coordinate (reflection 1, expansion 2, contraction and shrink ½). Stops
/// when the simplex's values agree within `tol` (absolute) and its vertices within `tol` of its
/// best vertex on every coordinate, or after `max_evals` evaluations. Returns the best vertex
/// and its value; a non-finite value ranks worst.
pub fn nelder_mead<const N: usize>(
    f: &mut impl FnMut(&[f64; N]) -> f64,
    x0: [f64; N],
    step: [f64; N],
    tol: f64,
    max_evals: usize,
) -> ([f64; N], f64) {
    let rank = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
    let mut simplex: Vec<([f64; N], f64)> = Vec::with_capacity(N + 1);
    simplex.push((x0, rank(f(&x0))));
    for i in 0..N {
        let mut x = x0;
        x[i] += step[i];
        simplex.push((x, rank(f(&x))));
    }
    let mut evals = N + 1;
    let affine = |a: &[f64; N], b: &[f64; N], t: f64| -> [f64; N] {
        std::array::from_fn(|i| a[i] + t * (b[i] - a[i]))
    };
    while evals < max_evals {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0], simplex[N]);
        let spread = simplex
            .iter()
            .flat_map(|(x, _)| x.iter().zip(&best.0).map(|(a, b)| (a - b).abs()))
            .fold(0.0f64, f64::max);
        if (worst.1 - best.1).abs() <= tol && spread <= tol {
            break;
        }
        let centroid: [f64; N] =
            std::array::from_fn(|i| simplex[..N].iter().map(|(x, _)| x[i]).sum::<f64>() / N as f64);
        let reflected = affine(&centroid, &worst.0, -1.0);
        let fr = rank(f(&reflected));
        evals += 1;
        if fr < best.1 {
            let expanded = affine(&centroid, &worst.0, -2.0);
            let fe = rank(f(&expanded));
            evals += 1;
            simplex[N] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[N - 1].1 {
            simplex[N] = (reflected, fr);
        } else {
            let contracted = if fr < worst.1 {
                affine(&centroid, &reflected, 0.5)
            } else {
                affine(&centroid, &worst.0, 0.5)
            };
            let fc = rank(f(&contracted));
            evals += 1;
            if fc < worst.1.min(fr) {
                simplex[N] = (contracted, fc);
            } else {
                for v in simplex.iter_mut().skip(1) {
                    v.0 = affine(&best.0, &v.0, 0.5);
                    v.1 = rank(f(&v.0));
                }
                evals += N;
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nelder_mead_finds_the_minimum_of_a_rosenbrock_valley() {
        let mut rosenbrock =
            |x: &[f64; 2]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let (x, v) = nelder_mead(&mut rosenbrock, [-1.2, 1.0], [0.1, 0.1], 1e-12, 10_000);
        assert!(
            (x[0] - 1.0).abs() < 1e-5 && (x[1] - 1.0).abs() < 1e-5,
            "{x:?}"
        );
        assert!(v < 1e-10, "{v}");
    }

    #[test]
    fn deming_recovers_slope_with_noisy_regressor() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise_y = Normal::new(0.0, 0.3).unwrap();
        let noise_phi = Normal::new(0.0, 0.01).unwrap();
        let k_true = 0.05;
        let n = 4000;
        let truth: Vec<f64> = (0..n).map(|k| 3.0 * (k as f64 * 0.05).sin()).collect();
        let y: Vec<f64> = truth.iter().map(|t| t + noise_y.sample(&mut rng)).collect();
        let phi: Vec<f64> = truth
            .iter()
            .map(|t| k_true * t + noise_phi.sample(&mut rng))
            .collect();
        let DemingFit {
            slope: k,
            std_err: se,
            ..
        } = deming_slope(&phi, &y, 1e-4, 0.09);
        // Plain least squares of φ on y is attenuated by 4.5 / (4.5 + 0.09) ≈ 2 %.
        let ols = phi.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>()
            / y.iter().map(|b| b * b).sum::<f64>();
        assert!((ols / k_true - 1.0).abs() > 0.01, "ols {ols}");
        assert!(
            (k / k_true - 1.0).abs() < 4.0 * se / k_true + 1e-3,
            "k {k} se {se}"
        );
    }

    #[test]
    fn golden_section_finds_parabola_minimum() {
        let x = golden_section(0.0, 5e-3, 1e-9, &mut |x: f64| (x - 7.96e-4).powi(2));
        assert!((x - 7.96e-4).abs() < 1e-8);
    }
}
