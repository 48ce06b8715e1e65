//! Scalar root finding on a bracket, for locating events on dense output.

/// Finds a root of `f` in `[a, b]` given `fa = f(a)` and `fb = f(b)` of opposite signs (or one of
/// them zero), to an absolute tolerance `xtol` on the abscissa. Brent's method (Brent,
/// *Algorithms for Minimization without Derivatives*, 1973, ch. 4): inverse quadratic
/// interpolation and secant steps safeguarded by bisection. `f` may fail; its error is returned.
pub fn brent<E, F>(mut f: F, a: f64, b: f64, fa: f64, fb: f64, xtol: f64) -> Result<f64, E>
where
    F: FnMut(f64) -> Result<f64, E>,
{
    if fa == 0.0 {
        return Ok(a);
    }
    if fb == 0.0 {
        return Ok(b);
    }
    debug_assert!(fa.signum() != fb.signum(), "brent needs a bracket");
    let (mut a, mut b, mut fa, mut fb) = (a, b, fa, fb);
    let (mut c, mut fc) = (a, fa);
    let mut d = b - a;
    let mut e = d;
    for _ in 0..200 {
        if fb.signum() == fc.signum() {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol = 2.0 * f64::EPSILON * b.abs() + 0.5 * xtol;
        let m = 0.5 * (c - b);
        if m.abs() <= tol || fb == 0.0 {
            return Ok(b);
        }
        if e.abs() >= tol && fa.abs() > fb.abs() {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * m * s;
                q = 1.0 - s;
            } else {
                let qa = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * m * qa * (qa - r) - (b - a) * (r - 1.0));
                q = (qa - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * m * q - (tol * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = m;
                e = m;
            }
        } else {
            d = m;
            e = m;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol { d } else { tol.copysign(m) };
        fb = f(b)?;
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_cubic_root_against_closed_form() {
        // x^3 - 2 has the root 2^(1/3).
        let r = brent::<(), _>(|x| Ok(x * x * x - 2.0), 0.0, 3.0, -2.0, 25.0, 1e-14).unwrap();
        assert!((r - 2f64.cbrt()).abs() < 1e-13);
    }

    #[test]
    fn returns_endpoint_roots_and_propagates_errors() {
        assert_eq!(brent::<(), _>(|_| Ok(1.0), 1.0, 2.0, 0.0, 1.0, 1e-12).unwrap(), 1.0);
        assert_eq!(brent::<(), _>(|_| Ok(1.0), 1.0, 2.0, -1.0, 0.0, 1e-12).unwrap(), 2.0);
        let e = brent(|_| Err::<f64, _>("boom"), 0.0, 1.0, -1.0, 1.0, 1e-12);
        assert_eq!(e, Err("boom"));
    }

    #[test]
    fn cosine_root_to_tight_tolerance() {
        let r = brent::<(), _>(|x| Ok(x.cos()), 1.0, 2.0, 1f64.cos(), 2f64.cos(), 1e-15).unwrap();
        assert!((r - std::f64::consts::FRAC_PI_2).abs() < 1e-14);
    }
}
