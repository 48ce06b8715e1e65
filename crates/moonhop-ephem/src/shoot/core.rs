//! The multiple-shooting core shared by the impulsive chains ([`super::impulsive`]) and the
//! low-thrust transcription ([`super::lowthrust`]): what does not depend on what a node is.
//!
//! - Equality rows ([`Row`], [`Lin`]): a value (in km, or km-equivalent) and its sparse
//!   gradient over the unknowns `z`, from a problem's [`Defects::linearise`].
//! - The unknowns that move ([`Active`]): those of nonzero scale; steps are taken in the
//!   scaled unknowns `w = dz / s`.
//! - The restoration ([`restore`]): Levenberg-Marquardt on the equalities (Marquardt's scaling,
//!   Nielsen's update of the damping from the gain ratio, each step a sparse factorisation of
//!   the damped least-squares problem's augmented system, [`crate::lsq`]); unknowns with a
//!   floor that a step would cross are held at it for the rest of the restoration; it gives up
//!   when [`STALL_ITERATIONS`] iterations have not halved the defects' norm.
//! - The convex step ([`ConicProgram`]): rows `A x + s = b` grouped into Clarabel's cones (zero,
//!   nonnegative, second-order) in the order they are pushed, a diagonal quadratic and a linear
//!   objective, assembled once into compressed columns ([`csc`]) and solved by Clarabel.
//! - The trust region ([`trust_region`]): the loop of trial steps, accepted or rejected by the
//!   caller's true measure, the radius scaled after each.

use crate::error::{EphemError, Result};
use crate::lsq::DampedLsq;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus, SupportedConeT, ZeroConeT};

/// Velocity rows are multiplied by this (s), so that every row reads in km.
pub(crate) const VEL_ROW_S: f64 = 1e5;
/// First damping of a restoration (Marquardt's scaling: the columns of unit norm). Small, as
/// for a good first guess: the gain ratio of these steps stays near 0.6, where the damping
/// hardly falls, and a first damping of 1e-3 crawls for a hundred iterations.
const FIRST_LAMBDA: f64 = 1e-6;
/// A restoration stops when this many iterations have not halved the defects' norm.
pub(crate) const STALL_ITERATIONS: usize = 40;
/// Trial dampings of one restoration iteration before it gives up.
const DAMPING_TRIALS: usize = 20;
/// Iteration budget of one convex program (Clarabel's interior point).
const CONE_MAX_ITER: u32 = 200;

/// One equality row: value (km) and sparse gradient over the unknowns.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub(crate) c: f64,
    pub(crate) g: Vec<(usize, f64)>,
}

/// Every equality row at a point, and the largest position (km) and velocity (km/s) defects.
#[derive(Debug, Clone)]
pub(crate) struct Lin {
    pub(crate) eq: Vec<Row>,
    pub(crate) max_pos: f64,
    pub(crate) max_vel: f64,
}

impl Lin {
    /// The largest row, in absolute value.
    pub(crate) fn max_abs(&self) -> f64 {
        self.eq.iter().map(|r| r.c.abs()).fold(0.0, f64::max)
    }
    /// The sum of the squared rows.
    pub(crate) fn sq(&self) -> f64 {
        self.eq.iter().map(|r| r.c * r.c).sum()
    }
    /// The sum of the rows' absolute values (the l1 norm of the defects).
    pub(crate) fn l1(&self) -> f64 {
        self.eq.iter().map(|r| r.c.abs()).sum()
    }
}

/// A problem's equality rows as a function of the unknowns.
pub(crate) trait Defects {
    /// Every equality row at `z`, with the gradients when `grads` (else empty ones).
    fn linearise(&self, z: &[f64], grads: bool) -> Result<Lin>;
}

/// The unknowns that move (nonzero scale) and the column of each in a step.
pub(crate) struct Active {
    /// The moving unknowns, in order.
    pub(crate) idx: Vec<usize>,
    /// Per unknown, its column (`usize::MAX` for a fixed one).
    pub(crate) col: Vec<usize>,
}

impl Active {
    pub(crate) fn from_scales(scales: &[f64]) -> Self {
        let idx: Vec<usize> = (0..scales.len()).filter(|&i| scales[i] > 0.0).collect();
        let mut col = vec![usize::MAX; scales.len()];
        for (k, &i) in idx.iter().enumerate() {
            col[i] = k;
        }
        Self { idx, col }
    }
    pub(crate) fn len(&self) -> usize {
        self.idx.len()
    }
    /// The rows' gradients in the scaled step's columns: (row, column, value).
    pub(crate) fn triplets<'a>(&'a self, lin: &'a Lin, scales: &'a [f64]) -> impl Iterator<Item = (usize, usize, f64)> + 'a {
        let col = &self.col;
        lin.eq.iter().enumerate().flat_map(move |(r, row)| row.g.iter().filter(|&&(i, _)| col[i] != usize::MAX).map(move |&(i, v)| (r, col[i], v * scales[i])))
    }
}

/// [`restore_from`], where a trial point whose trajectory cannot be flown (an integration
/// error) is no restoration (`None`) rather than an error.
pub(crate) fn restore(p: &impl Defects, z: Vec<f64>, scales: &[f64], bounds: &[(usize, f64, f64)], feas_tol: f64, iterations: usize, steps: &mut usize) -> Result<Option<(Vec<f64>, Lin)>> {
    match restore_from(p, z, scales, bounds, feas_tol, iterations, steps) {
        Err(EphemError::Integration { .. }) => Ok(None),
        r => r,
    }
}

/// Levenberg-Marquardt on `p`'s equalities from `z` to a point where every row is at most
/// `feas_tol`, moving the unknowns of nonzero `scales` (in those scales); `None` where there
/// is none near (a restoration that stalls or whose dampings all fail). An unknown `i` of
/// bounds `(i, lo, hi)` that a step would take out of `[lo, hi]` is held at the bound for the
/// rest of the restoration. `steps` counts the trial steps.
pub(crate) fn restore_from(p: &impl Defects, mut z: Vec<f64>, scales: &[f64], bounds: &[(usize, f64, f64)], feas_tol: f64, iterations: usize, steps: &mut usize) -> Result<Option<(Vec<f64>, Lin)>> {
    let feasible = |lin: &Lin| lin.max_abs() <= feas_tol;
    let mut lin = p.linearise(&z, true)?;
    let mut scales = scales.to_vec();
    let mut lambda_rel = FIRST_LAMBDA;
    let mut nu = 2.0;
    // The defects' norm at each iteration: a restoration that has not halved it in
    // STALL_ITERATIONS iterations stops.
    let mut merits: Vec<f64> = Vec::new();
    for it in 0..iterations {
        if feasible(&lin) {
            return Ok(Some((z, lin)));
        }
        merits.push(lin.sq().sqrt());
        if it >= STALL_ITERATIONS && merits[it] > 0.5 * merits[it - STALL_ITERATIONS] {
            return Ok(None);
        }
        let active = Active::from_scales(&scales);
        let (m, n) = (lin.eq.len(), active.len());
        let c: Vec<f64> = lin.eq.iter().map(|r| r.c).collect();
        // min |A w + c|^2 + lambda |D w|^2 (Marquardt's scaling), by a sparse factorisation
        // per trial lambda (crate::lsq).
        let mut lsq = DampedLsq::new(m, n, active.triplets(&lin, &scales), c.clone());
        let m0 = lin.sq();
        let mut accepted = None;
        for _ in 0..DAMPING_TRIALS {
            let Some(v) = lsq.step(lambda_rel) else {
                lambda_rel *= nu;
                nu *= 2.0;
                continue;
            };
            let mut zt = z.clone();
            for (k, &i) in active.idx.iter().enumerate() {
                zt[i] += v[k] * scales[i];
            }
            let mut held = Vec::new();
            for &(i, lo, hi) in bounds {
                if scales[i] > 0.0 && !(lo..=hi).contains(&zt[i]) {
                    zt[i] = zt[i].clamp(lo, hi);
                    held.push(i);
                }
            }
            *steps += 1;
            // The model's decrease: |c|^2 - |c + A w|^2.
            let predicted = m0 - lsq.apply(&v).iter().zip(&c).map(|(a, b)| (a + b).powi(2)).sum::<f64>();
            // A trial whose segments cannot be flown counts as no decrease.
            if let Ok(l) = p.linearise(&zt, false) {
                let actual = m0 - l.sq();
                if actual > 0.0 && predicted > 0.0 {
                    let rho = actual / predicted;
                    lambda_rel = (lambda_rel * (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-15);
                    nu = 2.0;
                    accepted = Some((zt, held));
                    break;
                }
            }
            lambda_rel *= nu;
            nu *= 2.0;
        }
        let Some((zt, held)) = accepted else { return Ok(None) };
        for i in held {
            scales[i] = 0.0;
        }
        z = zt;
        lin = p.linearise(&z, true)?;
    }
    Ok(feasible(&lin).then_some((z, lin)))
}

/// A cone of [`ConicProgram`]'s rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cone {
    /// `b - A x = 0`.
    Zero,
    /// `b - A x >= 0`.
    Nonnegative,
    /// `(b - A x)_0 >= |(b - A x)_1..|`.
    SecondOrder,
}

/// A conic program `min x' P x / 2 + q' x` subject to `A x + s = b`, `s` in a product of
/// cones, built row by row (see the module's notes).
#[derive(Debug, Default)]
pub(crate) struct ConicProgram {
    trip: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// Rows pushed since the last cone was closed.
    open: usize,
}

impl ConicProgram {
    /// Pushes the row `sum_j a_j x_j + s = b` from `(j, a_j)` entries (duplicates summed).
    pub(crate) fn row(&mut self, entries: impl IntoIterator<Item = (usize, f64)>, b: f64) {
        let r = self.b.len();
        self.trip.extend(entries.into_iter().map(|(j, v)| (r, j, v)));
        self.b.push(b);
        self.open += 1;
    }
    /// Closes the rows pushed since the last call as one cone of `kind` (possibly empty).
    pub(crate) fn close(&mut self, kind: Cone) {
        let n = std::mem::take(&mut self.open);
        self.cones.push(match kind {
            Cone::Zero => ZeroConeT(n),
            Cone::Nonnegative => NonnegativeConeT(n),
            Cone::SecondOrder => SecondOrderConeT(n),
        });
    }
    /// Solves over `nx` unknowns with the quadratic `p` ((i, j, P_ij) entries of its upper
    /// triangle, `i <= j`, duplicates summed) and the linear objective `q`: the solution `x`
    /// and the rows' dual variables `z` (`P x + q + A^T z = 0`), or `None` when Clarabel does
    /// not solve it (to its reduced accuracy at worst).
    pub(crate) fn solve(&self, nx: usize, p: &[(usize, usize, f64)], q: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        assert_eq!(self.open, 0, "every row belongs to a cone");
        let mut a_cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nx];
        for &(r, c, v) in &self.trip {
            a_cols[c].push((r, v));
        }
        let a = csc(self.b.len(), nx, &mut a_cols);
        let mut p_cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nx];
        for &(i, j, v) in p {
            debug_assert!(i <= j, "the upper triangle");
            p_cols[j].push((i, v));
        }
        let p = csc(nx, nx, &mut p_cols);
        let settings = DefaultSettings { verbose: false, max_iter: CONE_MAX_ITER, ..DefaultSettings::default() };
        let mut solver = DefaultSolver::new(&p, q, &a, &self.b, &self.cones, settings).ok()?;
        solver.solve();
        if !matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return None;
        }
        Some((solver.solution.x.clone(), solver.solution.z.clone()))
    }
}

/// A compressed-column matrix from per-column (row, value) lists (duplicates summed).
pub(crate) fn csc(m: usize, n: usize, cols: &mut [Vec<(usize, f64)>]) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for c in cols.iter_mut() {
        c.sort_by_key(|e| e.0);
        let mut last = usize::MAX;
        for &(r, v) in c.iter() {
            if r == last {
                *nzval.last_mut().expect("a value") += v;
            } else {
                rowval.push(r);
                nzval.push(v);
                last = r;
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// What a trial step of [`trust_region`] came to.
pub(crate) enum Trial<P> {
    /// Move to `point`, the radius times `radius_factor` (capped); `done`: the loop ends
    /// converged there.
    Accept { point: P, radius_factor: f64, done: bool },
    /// Stay; the radius shrinks.
    Reject,
    /// The current point is the answer (no step can improve it).
    Converged,
}

/// The radius of a trust region and how it moves.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TrustRadius {
    /// First radius (scaled units).
    pub(crate) start: f64,
    /// The loop ends converged below this radius.
    pub(crate) min: f64,
    /// Largest radius.
    pub(crate) max: f64,
    /// Factor of a rejected step.
    pub(crate) shrink: f64,
}

/// How a trust-region loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LoopEnd {
    Converged,
    MaxIterations,
}

/// The trust-region loop from `point`: at most `iterations` trials, each `trial(point, radius)`
/// (the caller solves its convex step within the radius, measures it and decides); before each,
/// `converged(point)` may end it. Returns how it ended, the last point and the last radius;
/// `trials` counts the trials.
pub(crate) fn trust_region<P>(
    mut point: P,
    radius: TrustRadius,
    iterations: usize,
    mut converged: impl FnMut(&P) -> bool,
    mut trial: impl FnMut(&P, f64) -> Result<Trial<P>>,
    trials: &mut usize,
) -> Result<(LoopEnd, P, f64)> {
    let mut r = radius.start;
    for _ in 0..iterations {
        if r < radius.min || converged(&point) {
            return Ok((LoopEnd::Converged, point, r));
        }
        *trials += 1;
        match trial(&point, r)? {
            Trial::Accept { point: p, radius_factor, done } => {
                point = p;
                r = (r * radius_factor).min(radius.max);
                if done {
                    return Ok((LoopEnd::Converged, point, r));
                }
            }
            Trial::Reject => r *= radius.shrink,
            Trial::Converged => return Ok((LoopEnd::Converged, point, r)),
        }
    }
    Ok((LoopEnd::MaxIterations, point, r))
}
