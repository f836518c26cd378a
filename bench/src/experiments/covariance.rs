//! Covariance analysis of a least-squares Jacobian at the optimum: standard errors,
//! correlations, the condition number, and which parameters the data do not resolve (see
//! [`super::fit`], "What is reported").

use nalgebra_lm::DMatrix;

/// Covariance analysis of J at the optimum: (standard errors of x, correlation, condition,
/// parameters not identified with the reason).
pub type Analysis = (Vec<f64>, Vec<Vec<f64>>, f64, Vec<(usize, String)>);

/// `meat` (n × n), if given, is added as the sandwich term `A⁻¹·meat·A⁻¹` (A = JᵀJ) to the
/// noise term `s²·A⁻¹` (see [`super::timing`]).
pub fn analyse(jac: &DMatrix<f64>, s2: f64, meat: Option<&DMatrix<f64>>) -> Analysis {
    let n = jac.ncols();
    let svd = jac.clone().svd(false, true);
    let sv = &svd.singular_values;
    let smax = sv.iter().copied().fold(0.0, f64::max);
    let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
    let condition = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    let mut not_identified: Vec<(usize, String)> = Vec::new();
    let Some(vt) = svd.v_t.as_ref() else {
        return (vec![f64::NAN; n], Vec::new(), condition, not_identified);
    };
    // covariance = s² · V Σ⁻² Vᵀ over the resolved directions
    let floor = 1e-8 * smax;
    let mut cov = DMatrix::<f64>::zeros(n, n);
    for k in 0..sv.len() {
        let row = vt.row(k);
        if sv[k] <= floor || smax == 0.0 {
            // an unresolved direction: the parameters it is made of are not identified
            for j in 0..n {
                if row[j].abs() > 0.5 {
                    not_identified.push((
                        j,
                        format!(
                            "the data do not resolve it (Jacobian singular value {:.1e} of {:.1e})",
                            sv[k], smax
                        ),
                    ));
                }
            }
            continue;
        }
        let w = s2 / (sv[k] * sv[k]);
        for a in 0..n {
            for b in 0..n {
                cov[(a, b)] += w * row[a] * row[b];
            }
        }
    }
    if let Some(meat) = meat.filter(|m| m.nrows() == n && m.ncols() == n) {
        // A⁻¹ = V Σ⁻² Vᵀ over the resolved directions
        let mut inv = DMatrix::<f64>::zeros(n, n);
        for k in 0..sv.len() {
            if sv[k] <= floor || smax == 0.0 {
                continue;
            }
            let row = vt.row(k);
            let w = 1.0 / (sv[k] * sv[k]);
            for a in 0..n {
                for b in 0..n {
                    inv[(a, b)] += w * row[a] * row[b];
                }
            }
        }
        cov += &inv * meat * &inv;
    }
    let se: Vec<f64> = (0..n).map(|j| cov[(j, j)].max(0.0).sqrt()).collect();
    for (j, &s) in se.iter().enumerate() {
        if s > 1.0 && !not_identified.iter().any(|(k, _)| *k == j) {
            not_identified.push((
                j,
                format!(
                    "its standard error exceeds its value (±{:.0} % of it)",
                    100.0 * s.exp_m1()
                ),
            ));
        }
    }
    let corr = (0..n)
        .map(|a| {
            (0..n)
                .map(|b| {
                    let d = (cov[(a, a)] * cov[(b, b)]).sqrt();
                    if d > 0.0 { cov[(a, b)] / d } else { f64::NAN }
                })
                .collect()
        })
        .collect();
    (se, corr, condition, not_identified)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unresolved_direction_is_not_identified() {
        // two identical columns: only their sum is resolved
        let jac = DMatrix::from_row_slice(3, 2, &[1.0, 1.0, 2.0, 2.0, 3.0, 3.0]);
        let (_, _, condition, unresolved) = analyse(&jac, 1.0, None);
        assert!(condition > 1e8);
        let ids: Vec<usize> = unresolved.iter().map(|u| u.0).collect();
        assert_eq!(ids, [0, 1]);
        // independent columns are resolved, with the textbook covariance
        let jac = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]);
        let (se, corr, _, unresolved) = analyse(&jac, 0.01, None);
        assert!(unresolved.is_empty());
        assert!((se[0] - 0.1).abs() < 1e-12 && (se[1] - 0.05).abs() < 1e-12);
        assert!(corr[0][1].abs() < 1e-12);
    }
}
