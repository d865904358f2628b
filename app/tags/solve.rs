//! Levenberg-Marquardt least squares with a forward-difference Jacobian, for the few
//! parameters of a pose fitted to tag corners (reprojection errors in pixels).

use nalgebra::{DMatrix, DVector};

/// Minimises the sum of squares of `residuals(params)` from `params`, in place; returns the
/// root-mean-square residual at the end.
pub fn least_squares(params: &mut [f64], residuals: &dyn Fn(&[f64]) -> Vec<f64>) -> f64 {
    let n = params.len();
    let mut r = residuals(params);
    let mut cost: f64 = r.iter().map(|x| x * x).sum();
    let mut lambda = 1e-3;
    for _ in 0..100 {
        let m = r.len();
        let mut jac = DMatrix::<f64>::zeros(m, n);
        for k in 0..n {
            let h = 1e-7 * params[k].abs().max(1e-2);
            let mut p = params.to_vec();
            p[k] += h;
            let rk = residuals(&p);
            for i in 0..m {
                jac[(i, k)] = (rk[i] - r[i]) / h;
            }
        }
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * DVector::from_column_slice(&r);
        let mut improved = false;
        for _ in 0..20 {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = params.iter().zip(step.iter()).map(|(p, s)| p + s).collect();
            let rt = residuals(&trial);
            let ct: f64 = rt.iter().map(|x| x * x).sum();
            if ct.is_finite() && ct < cost {
                let small =
                    step.norm() < 1e-12 * (1.0 + params.iter().map(|p| p * p).sum::<f64>().sqrt());
                params.copy_from_slice(&trial);
                let gain = cost - ct;
                r = rt;
                cost = ct;
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if small || gain < 1e-14 * (1.0 + cost) {
                    return (cost / r.len().max(1) as f64).sqrt();
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (cost / r.len().max(1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_a_curve() {
        // y = a exp(b x) through exact points.
        let xs: Vec<f64> = (0..10).map(|i| i as f64 * 0.3).collect();
        let ys: Vec<f64> = xs.iter().map(|x| 2.0 * (0.7 * x).exp()).collect();
        let mut p = [1.0, 0.1];
        let rms = least_squares(&mut p, &|p| {
            xs.iter()
                .zip(&ys)
                .map(|(x, y)| p[0] * (p[1] * x).exp() - y)
                .collect()
        });
        assert!(rms < 1e-8, "{rms}");
        assert!(
            (p[0] - 2.0).abs() < 1e-6 && (p[1] - 0.7).abs() < 1e-6,
            "{p:?}"
        );
    }
}
