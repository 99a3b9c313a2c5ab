//! Trajectory optimizer for the demonstrations (Eq. 1 of the paper).
//!
//! Decision variables are the end-effector waypoints x_t = (x, y, z, yaw) for t = 0..=T, one per
//! control step. The objective is a sum of squared residuals, solved the way TrajOpt/CHOMP do:
//!
//! * smoothness: w_acc Σ‖x_{t+1} − 2x_t + x_{t−1}‖² + w_vel Σ‖Δx‖² + w_jerk Σ‖Δ³x‖², in coordinates
//!   where yaw is scaled by a length (`yaw_scale` m/rad) so that turning and moving are comparable;
//! * keyframes (start, pre-grasp, grasp hold, lift hold) as *equality constraints*: those
//!   waypoints are fixed and eliminated, so they are met exactly;
//! * inequality constraints as hinge residuals max(0, ·): workspace bounds, a per-step speed
//!   limit, and signed-distance clearance of the gripper (a set of spheres in the end-effector
//!   frame) from the table, the cube (only before the gripper closes) and box obstacles, with a
//!   margin.
//!
//! Gauss-Newton with a backtracking line search minimises the sum; the hinge weight grows 10× per
//! round (penalty continuation) until every constraint holds. Each residual touches at most four
//! consecutive waypoints, so JᵀJ is banded (half-bandwidth 15); it is assembled straight into a
//! dense band and factored by a band Cholesky (`crate::band`: nalgebra-sparse's left-looking
//! order of operations without its index lists, so the same bits).
//!
//! Without obstacles, bounds or keyframes between the ends, the optimum is the discrete
//! minimum-acceleration trajectory: a cubic polynomial in t (tested against it).

use crate::band::BandCholesky;

/// Waypoint dimension: x, y, z, yaw.
pub const DIM: usize = 4;
/// A waypoint: position (m) and yaw (rad).
pub type Waypoint = [f64; DIM];

/// Why planning failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A fixed waypoint (start or keyframe) lies outside the workspace.
    #[error("{which} at step {step} is outside the workspace: {pose:?}")]
    OutsideWorkspace {
        /// Which keyframe.
        which: String,
        /// Its control step.
        step: usize,
        /// The pose.
        pose: Waypoint,
    },
    /// A fixed waypoint puts the gripper into an obstacle (or closer than the margin).
    #[error(
        "{which} at step {step} puts the gripper {clearance:.4} m from {obstacle} (margin {margin} m)"
    )]
    InCollision {
        /// Which keyframe.
        which: String,
        /// Its control step.
        step: usize,
        /// What it collides with.
        obstacle: String,
        /// Signed clearance (negative: inside).
        clearance: f64,
        /// The required margin.
        margin: f64,
    },
    /// The optimizer ended with a constraint still violated by this much.
    #[error(
        "no feasible trajectory: constraints violated by {violation:.2e} after {iterations} iterations"
    )]
    Infeasible {
        /// Largest constraint violation (m or scaled rad).
        violation: f64,
        /// Gauss-Newton iterations spent.
        iterations: u32,
    },
    /// The problem is malformed (no free waypoint, wrong lengths).
    #[error("malformed planning problem: {0}")]
    Malformed(String),
}

/// A sphere of the gripper's collision model, in the end-effector frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre in the end-effector frame (m).
    pub center: [f64; 3],
    /// Radius (m).
    pub radius: f64,
}

/// A box obstacle (yawed about z), active over a range of control steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Name used in errors.
    pub name: String,
    /// Centre (m).
    pub center: [f64; 3],
    /// Half extents (m).
    pub half: [f64; 3],
    /// Yaw (rad).
    pub yaw: f64,
    /// Active for waypoints `t` with `active.0 <= t < active.1`.
    pub active: (usize, usize),
}

/// A trajectory optimization problem.
#[derive(Debug, Clone)]
pub struct Problem {
    /// Number of control steps T; waypoints are 0..=T.
    pub horizon: usize,
    /// Fixed waypoints (equality constraints), with the name used in errors. Step 0 must be fixed.
    pub fixed: Vec<(usize, Waypoint, String)>,
    /// Smoothness weights.
    pub w_acc: f64,
    /// Velocity weight.
    pub w_vel: f64,
    /// Jerk weight.
    pub w_jerk: f64,
    /// Metres per radian of yaw.
    pub yaw_scale: f64,
    /// Workspace box (lower, upper), yaw included.
    pub bounds: Option<(Waypoint, Waypoint)>,
    /// Speed limit per control step: position (m), yaw (rad).
    pub max_step: Option<(f64, f64)>,
    /// Table height for the clearance of the gripper spheres.
    pub table_z: Option<f64>,
    /// Gripper collision spheres.
    pub spheres: Vec<Sphere>,
    /// Box obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Clearance required from the table and obstacles (m).
    pub margin: f64,
    /// Penalty continuation rounds.
    pub rounds: u32,
    /// Gauss-Newton iterations per round.
    pub gn_iterations: u32,
}

/// A solved trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Waypoints 0..=T.
    pub waypoints: Vec<Waypoint>,
    /// Gauss-Newton iterations used.
    pub iterations: u32,
    /// Largest remaining constraint violation.
    pub max_violation: f64,
    /// Smallest clearance of the gripper from the table and active obstacles (m).
    pub min_clearance: f64,
}

/// Slack added to the margin inside the optimizer, so a tiny residual hinge violation still
/// leaves the true clearance at or above the margin.
const MARGIN_SLACK: f64 = 5e-4;
/// Violation accepted as feasible.
const FEASIBLE_TOL: f64 = 1e-6;

/// Half-bandwidth of JᵀJ in scalar variables: residuals span 4 consecutive waypoints.
const BAND: usize = 3 * DIM + (DIM - 1);

/// The sine and cosine of a yaw, computed once for all the points that share it: the solver
/// evaluates every sphere of every waypoint against every obstacle several times an iteration,
/// and the trigonometry was most of that. The same `libm` calls on the same angles, so the
/// plans keep their bits.
#[derive(Debug, Clone, Copy)]
pub struct Yaw {
    s: f64,
    c: f64,
}

impl Yaw {
    /// The sine and cosine of `angle` (rad).
    pub fn of(angle: f64) -> Self {
        Self {
            s: libm::sin(angle),
            c: libm::cos(angle),
        }
    }
}

/// Signed distance from point `p` to a yawed box, and its gradient (world frame).
pub fn box_sdf(o: &Obstacle, p: [f64; 3]) -> (f64, [f64; 3]) {
    box_sdf_at(o, Yaw::of(o.yaw), p)
}

/// [`box_sdf`] with the box's yaw given as its sine and cosine (`Yaw::of(o.yaw)`).
pub fn box_sdf_at(o: &Obstacle, yaw: Yaw, p: [f64; 3]) -> (f64, [f64; 3]) {
    let (s, c) = (yaw.s, yaw.c);
    let d = [p[0] - o.center[0], p[1] - o.center[1], p[2] - o.center[2]];
    // Into the box frame (rotate by −yaw).
    let l = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
    let q = [
        l[0].abs() - o.half[0],
        l[1].abs() - o.half[1],
        l[2].abs() - o.half[2],
    ];
    let sign = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };
    let (dist, g_local) = if q.iter().any(|&v| v > 0.0) {
        let m = [q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)];
        let n = libm::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
        (
            n,
            [
                m[0] / n * sign(l[0]),
                m[1] / n * sign(l[1]),
                m[2] / n * sign(l[2]),
            ],
        )
    } else {
        // Inside: the nearest face.
        let k = if q[0] >= q[1] && q[0] >= q[2] {
            0
        } else if q[1] >= q[2] {
            1
        } else {
            2
        };
        let mut g = [0.0; 3];
        g[k] = sign(l[k]);
        (q[k], g)
    };
    // Back to the world frame (rotate by +yaw).
    let g = [
        c * g_local[0] - s * g_local[1],
        s * g_local[0] + c * g_local[1],
        g_local[2],
    ];
    (dist, g)
}

/// World position of a sphere centre at waypoint `x`, and d(centre)/d(yaw); `yaw` is
/// `Yaw::of(x[3])`, computed once for all of the gripper's spheres.
pub fn sphere_world(x: &Waypoint, yaw: Yaw, sp: &Sphere) -> ([f64; 3], [f64; 3]) {
    let (s, c) = (yaw.s, yaw.c);
    let l = sp.center;
    let w = [
        x[0] + c * l[0] - s * l[1],
        x[1] + s * l[0] + c * l[1],
        x[2] + l[2],
    ];
    let dyaw = [-s * l[0] - c * l[1], c * l[0] - s * l[1], 0.0];
    (w, dyaw)
}

/// One residual's Jacobian. The widest residual is a speed limit's (2 waypoints × 3 dims); the
/// capacity is kept small because a row is built, zeroed, for every residual of every
/// evaluation (178 k rows for 10 plans: zeroing 16 entries was 3 % of the planner's work).
#[derive(Default)]
struct Row {
    n: usize,
    /// (waypoint, dim, ∂r/∂q) in scaled coordinates.
    e: [(usize, usize, f64); Row::CAP],
}

impl Row {
    const CAP: usize = 8;

    fn push(&mut self, t: usize, d: usize, v: f64) {
        debug_assert!(self.n < Self::CAP, "a residual wider than Row::CAP");
        if self.n < Self::CAP {
            self.e[self.n] = (t, d, v);
            self.n += 1;
        }
    }
}

/// Dense band storage of the symmetric JᵀJ (both triangles, column-major in the band).
struct Normal {
    n: usize,
    /// `col_start[j]`: first row stored in column j; values are column-major in the pattern.
    col_start: Vec<usize>,
    offsets: Vec<usize>,
    values: Vec<f64>,
    grad: Vec<f64>,
}

impl Normal {
    fn new(n: usize) -> Self {
        let mut offsets = Vec::with_capacity(n + 1);
        let mut col_start = Vec::with_capacity(n);
        offsets.push(0);
        for j in 0..n {
            let lo = j.saturating_sub(BAND);
            let hi = (j + BAND).min(n - 1);
            col_start.push(lo);
            offsets.push(offsets[j] + hi + 1 - lo);
        }
        Self {
            n,
            col_start,
            values: vec![0.0; offsets[n]],
            offsets,
            grad: vec![0.0; n],
        }
    }

    /// Entry (i, j) of the band.
    fn get(&self, i: usize, j: usize) -> f64 {
        self.values[self.offsets[j] + (i - self.col_start[j])]
    }

    /// `base`'s JᵀJ and a zero gradient: the bits of a cleared normal after `base`'s additions.
    fn load(&mut self, base: &Normal) {
        self.values.copy_from_slice(&base.values);
        self.grad.iter_mut().for_each(|v| *v = 0.0);
    }

    fn add(&mut self, i: usize, j: usize, v: f64) {
        let k = self.offsets[j] + (i - self.col_start[j]);
        self.values[k] += v;
    }
}

struct Solver<'a> {
    p: &'a Problem,
    /// Free-variable index of each waypoint, or None when fixed.
    free: Vec<Option<usize>>,
    margin_eff: f64,
    /// `Yaw::of` each obstacle's yaw, in `p.obstacles`' order.
    obstacle_yaws: Vec<Yaw>,
}

impl<'a> Solver<'a> {
    fn new(p: &'a Problem, free: Vec<Option<usize>>, margin_eff: f64) -> Self {
        Self {
            p,
            free,
            margin_eff,
            obstacle_yaws: p.obstacles.iter().map(|o| Yaw::of(o.yaw)).collect(),
        }
    }

    /// Waypoints to scaled coordinates (yaw × yaw_scale).
    fn scale(&self, x: &Waypoint) -> Waypoint {
        [x[0], x[1], x[2], x[3] * self.p.yaw_scale]
    }

    /// Evaluates ½ Σ w r²; accumulates w JᵀJ and w Jᵀr into `normal` when given.
    /// Returns (cost, largest hinge violation, smallest clearance).
    fn eval(&self, x: &[Waypoint], hinge_w: f64, normal: Option<&mut Normal>) -> (f64, f64, f64) {
        self.eval_with(x, hinge_w, normal, false)
    }

    /// The smoothness residuals' rows at scaled waypoints `q`, in the order [`Self::eval`]
    /// emits them, with their residual and weight.
    fn smooth_rows(&self, q: &[Waypoint], mut f: impl FnMut(&Row, f64, f64)) {
        let p = self.p;
        let t_max = p.horizon;
        let free = &self.free;
        // Smoothness: linear stencils per dimension.
        let stencils: [(&[f64], f64); 3] = [
            (&[-1.0, 1.0], p.w_vel),
            (&[1.0, -2.0, 1.0], p.w_acc),
            (&[-1.0, 3.0, -3.0, 1.0], p.w_jerk),
        ];
        for (st, w) in stencils {
            if w == 0.0 || st.len() > t_max + 1 {
                continue;
            }
            for t0 in 0..=(t_max + 1 - st.len()) {
                // Skip residuals whose waypoints are all fixed: they are constants.
                if (t0..t0 + st.len()).all(|t| free[t].is_none()) {
                    continue;
                }
                for d in 0..DIM {
                    let mut row = Row::default();
                    let mut r = 0.0;
                    for (k, &c) in st.iter().enumerate() {
                        r += c * q[t0 + k][d];
                        row.push(t0 + k, d, c);
                    }
                    f(&row, r, w);
                }
            }
        }
    }

    /// Adds `w ∂r/∂a ∂r/∂b` of `row` into `nm`'s JᵀJ (the one place it is summed, so a
    /// precomputed part has the bits of the sum it replaces).
    fn add_jtj(&self, nm: &mut Normal, row: &Row, w: f64) {
        for a in 0..row.n {
            let (ta, da, va) = row.e[a];
            let Some(fa) = self.free[ta] else { continue };
            let ia = fa * DIM + da;
            for b in 0..row.n {
                let (tb, db, vb) = row.e[b];
                let Some(fb) = self.free[tb] else { continue };
                let ib = fb * DIM + db;
                nm.add(ia, ib, w * va * vb);
            }
        }
    }

    /// The smoothness part of JᵀJ into a cleared `nm`: it does not depend on the waypoints
    /// (the residuals are linear), and it is the first part [`Self::eval`] sums, so
    /// [`Normal::load`] of it followed by `eval_with(…, true)` gives the bits of `eval` into a
    /// cleared normal. It was summed again at every Gauss-Newton iteration.
    fn smooth_jtj(&self, x: &[Waypoint], nm: &mut Normal) {
        let q: Vec<Waypoint> = x.iter().map(|w| self.scale(w)).collect();
        self.smooth_rows(&q, |row, _, w| self.add_jtj(nm, row, w));
    }

    /// [`Self::eval`]; with `smooth_loaded`, `normal` already holds the smoothness part of JᵀJ
    /// ([`Self::smooth_jtj`]) and only its gradient is added.
    fn eval_with(
        &self,
        x: &[Waypoint],
        hinge_w: f64,
        mut normal: Option<&mut Normal>,
        smooth_loaded: bool,
    ) -> (f64, f64, f64) {
        let p = self.p;
        let t_max = p.horizon;
        let s = p.yaw_scale;
        let q: Vec<Waypoint> = x.iter().map(|w| self.scale(w)).collect();
        let mut cost = 0.0;
        let mut viol = 0.0f64;
        let mut clearance = f64::INFINITY;
        let free = &self.free;
        let mut emit = |row: &Row, r: f64, w: f64, jtj: bool, normal: &mut Option<&mut Normal>| {
            cost += 0.5 * w * r * r;
            if let Some(nm) = normal.as_deref_mut() {
                for a in 0..row.n {
                    let (ta, da, va) = row.e[a];
                    let Some(fa) = free[ta] else { continue };
                    nm.grad[fa * DIM + da] += w * r * va;
                }
                if jtj {
                    self.add_jtj(nm, row, w);
                }
            }
        };
        self.smooth_rows(&q, |row, r, w| emit(row, r, w, !smooth_loaded, &mut normal));
        // Workspace bounds.
        if let Some((lo, hi)) = p.bounds {
            let (lo, hi) = (self.scale(&lo), self.scale(&hi));
            for t in 0..=t_max {
                if free[t].is_none() {
                    continue;
                }
                for d in 0..DIM {
                    let v = q[t][d];
                    let (r, g) = if v < lo[d] {
                        (lo[d] - v, -1.0)
                    } else if v > hi[d] {
                        (v - hi[d], 1.0)
                    } else {
                        continue;
                    };
                    viol = viol.max(r);
                    let mut row = Row::default();
                    row.push(t, d, g);
                    emit(&row, r, hinge_w, true, &mut normal);
                }
            }
        }
        // Speed limits.
        if let Some((vmax, ymax)) = p.max_step {
            for t in 0..t_max {
                if free[t].is_none() && free[t + 1].is_none() {
                    continue;
                }
                let dp = [
                    q[t + 1][0] - q[t][0],
                    q[t + 1][1] - q[t][1],
                    q[t + 1][2] - q[t][2],
                ];
                let n = libm::sqrt(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2]);
                if n > vmax {
                    let r = n - vmax;
                    viol = viol.max(r);
                    let mut row = Row::default();
                    for (d, v) in dp.iter().enumerate() {
                        row.push(t + 1, d, v / n);
                        row.push(t, d, -v / n);
                    }
                    emit(&row, r, hinge_w, true, &mut normal);
                }
                let dy = q[t + 1][3] - q[t][3];
                let ys = ymax * s;
                if dy.abs() > ys {
                    let r = dy.abs() - ys;
                    viol = viol.max(r);
                    let g = dy.signum();
                    let mut row = Row::default();
                    row.push(t + 1, 3, g);
                    row.push(t, 3, -g);
                    emit(&row, r, hinge_w, true, &mut normal);
                }
            }
        }
        // Clearance of each gripper sphere from the table and the active obstacles.
        let m = self.margin_eff;
        for t in 0..=t_max {
            let fixed = free[t].is_none();
            let yaw = Yaw::of(x[t][3]);
            for sp in &p.spheres {
                let (c, dyaw) = sphere_world(&x[t], yaw, sp);
                if let Some(tz) = p.table_z {
                    let h = c[2] - sp.radius - tz;
                    clearance = clearance.min(h);
                    if !fixed && h < m {
                        let r = m - h;
                        viol = viol.max(r - MARGIN_SLACK);
                        let mut row = Row::default();
                        row.push(t, 2, -1.0);
                        emit(&row, r, hinge_w, true, &mut normal);
                    }
                }
                for (o, &o_yaw) in p.obstacles.iter().zip(&self.obstacle_yaws) {
                    if t < o.active.0 || t >= o.active.1 {
                        continue;
                    }
                    let (sd, n) = box_sdf_at(o, o_yaw, c);
                    let h = sd - sp.radius;
                    clearance = clearance.min(h);
                    if !fixed && h < m {
                        let r = m - h;
                        viol = viol.max(r - MARGIN_SLACK);
                        let mut row = Row::default();
                        for (d, nd) in n.iter().enumerate() {
                            row.push(t, d, -nd);
                        }
                        let dh_dyaw = n[0] * dyaw[0] + n[1] * dyaw[1] + n[2] * dyaw[2];
                        row.push(t, 3, -dh_dyaw / s);
                        emit(&row, r, hinge_w, true, &mut normal);
                    }
                }
            }
        }
        (cost, viol.max(0.0), clearance)
    }
}

/// Smallest clearance of the gripper at waypoint `x`, step `t`, from the table and the
/// obstacles active at `t`, with the name of the nearest one.
pub fn clearance_at(p: &Problem, x: &Waypoint, t: usize) -> (f64, String) {
    let mut best = (f64::INFINITY, String::new());
    let yaw = Yaw::of(x[3]);
    for sp in &p.spheres {
        let (c, _) = sphere_world(x, yaw, sp);
        if let Some(tz) = p.table_z {
            let h = c[2] - sp.radius - tz;
            if h < best.0 {
                best = (h, "the table".into());
            }
        }
        for o in &p.obstacles {
            if t < o.active.0 || t >= o.active.1 {
                continue;
            }
            let h = box_sdf(o, c).0 - sp.radius;
            if h < best.0 {
                best = (h, o.name.clone());
            }
        }
    }
    best
}

/// Checks that fixed waypoints are inside the workspace and clear of obstacles.
fn check_fixed(p: &Problem) -> Result<(), PlanError> {
    for (t, x, which) in &p.fixed {
        if let Some((lo, hi)) = p.bounds
            && (0..DIM).any(|d| x[d] < lo[d] - 1e-9 || x[d] > hi[d] + 1e-9)
        {
            return Err(PlanError::OutsideWorkspace {
                which: which.clone(),
                step: *t,
                pose: *x,
            });
        }
        let (h, obstacle) = clearance_at(p, x, *t);
        if h < p.margin {
            return Err(PlanError::InCollision {
                which: which.clone(),
                step: *t,
                obstacle,
                clearance: h,
                margin: p.margin,
            });
        }
    }
    Ok(())
}

/// Linear interpolation between consecutive fixed waypoints (held after the last).
fn initial_guess(p: &Problem) -> Vec<Waypoint> {
    let mut fixed: Vec<(usize, Waypoint)> = p.fixed.iter().map(|(t, x, _)| (*t, *x)).collect();
    fixed.sort_by_key(|f| f.0);
    let mut x = vec![[0.0; DIM]; p.horizon + 1];
    for (t, xt) in x.iter_mut().enumerate() {
        let after = fixed.iter().position(|f| f.0 >= t);
        *xt = match after {
            None => fixed.last().map_or([0.0; DIM], |f| f.1),
            Some(0) => fixed[0].1,
            Some(k) => {
                let (t0, a) = fixed[k - 1];
                let (t1, b) = fixed[k];
                let s = (t - t0) as f64 / (t1 - t0) as f64;
                std::array::from_fn(|d| a[d] + (b[d] - a[d]) * s)
            }
        };
    }
    x
}

/// Solves the problem.
pub fn solve(p: &Problem) -> Result<Solution, PlanError> {
    if p.horizon < 2 {
        return Err(PlanError::Malformed("horizon must be at least 2".into()));
    }
    let mut free = vec![Some(0usize); p.horizon + 1];
    for (t, _, which) in &p.fixed {
        if *t > p.horizon {
            return Err(PlanError::Malformed(format!(
                "{which} at step {t} beyond the horizon {}",
                p.horizon
            )));
        }
        free[*t] = None;
    }
    if free[0].is_some() {
        return Err(PlanError::Malformed(
            "the start (step 0) must be fixed".into(),
        ));
    }
    let mut k = 0;
    for f in free.iter_mut() {
        if f.is_some() {
            *f = Some(k);
            k += 1;
        }
    }
    check_fixed(p)?;
    let mut x = initial_guess(p);
    if k == 0 {
        let solver = Solver::new(p, free, p.margin);
        let (_, viol, clearance) = solver.eval(&x, 1.0, None);
        return Ok(Solution {
            waypoints: x,
            iterations: 0,
            max_violation: viol,
            min_clearance: clearance,
        });
    }
    let n = k * DIM;
    let solver = Solver::new(p, free, p.margin + MARGIN_SLACK);
    let mut normal = Normal::new(n);
    let mut smooth = Normal::new(n);
    solver.smooth_jtj(&x, &mut smooth);
    let mut chol = BandCholesky::default();
    let mut step = vec![0.0; n];
    let mut iterations = 0u32;
    let mut hinge_w = 1e3;
    let mut viol = f64::INFINITY;
    for _round in 0..p.rounds {
        for _ in 0..p.gn_iterations {
            normal.load(&smooth);
            let (cost, _, _) = solver.eval_with(&x, hinge_w, Some(&mut normal), true);
            iterations += 1;
            // A tiny Levenberg damping keeps the system definite where only hinges act.
            for i in 0..normal.n {
                normal.add(i, i, 1e-10);
            }
            if chol.factor(n, BAND, |r, k| normal.get(r, k)).is_err() {
                return Err(PlanError::Malformed(
                    "normal equations not positive definite".into(),
                ));
            }
            step.iter_mut().zip(&normal.grad).for_each(|(s, g)| *s = -g);
            chol.solve_in_place(&mut step);
            let step_max = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            // Backtracking line search on the penalised cost.
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..8 {
                let trial = apply(&x, &solver, &step, alpha);
                let (c_trial, _, _) = solver.eval(&trial, hinge_w, None);
                if c_trial <= cost {
                    x = trial;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted || step_max * alpha < 1e-10 {
                break;
            }
        }
        viol = solver.eval(&x, hinge_w, None).1;
        if viol <= FEASIBLE_TOL {
            break;
        }
        hinge_w *= 10.0;
    }
    if viol > 1e-4 {
        return Err(PlanError::Infeasible {
            violation: viol,
            iterations,
        });
    }
    let (_, max_violation, min_clearance) = Solver {
        margin_eff: p.margin,
        ..solver
    }
    .eval(&x, 1.0, None);
    Ok(Solution {
        waypoints: x,
        iterations,
        max_violation,
        min_clearance,
    })
}

fn apply(x: &[Waypoint], s: &Solver<'_>, step: &[f64], alpha: f64) -> Vec<Waypoint> {
    let mut out = x.to_vec();
    for (t, w) in out.iter_mut().enumerate() {
        if let Some(f) = s.free[t] {
            for d in 0..DIM {
                let v = alpha * step[f * DIM + d];
                w[d] += if d == 3 { v / s.p.yaw_scale } else { v };
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bare(horizon: usize, fixed: Vec<(usize, Waypoint, String)>) -> Problem {
        Problem {
            horizon,
            fixed,
            w_acc: 1.0,
            w_vel: 0.0,
            w_jerk: 0.0,
            yaw_scale: 0.05,
            bounds: None,
            max_step: None,
            table_z: None,
            spheres: Vec::new(),
            obstacles: Vec::new(),
            margin: 0.0,
            rounds: 3,
            gn_iterations: 5,
        }
    }

    /// A gripper sphere of radius 1 cm at `center` and a 12 × 40 × 10 cm wall at the origin,
    /// turned by `yaw`, active for steps `0..steps`.
    fn sphere_and_wall(center: [f64; 3], yaw: f64, steps: usize) -> (Vec<Sphere>, Vec<Obstacle>) {
        let sphere = Sphere {
            center,
            radius: 0.01,
        };
        let wall = Obstacle {
            name: "wall".into(),
            center: [0.0, 0.0, 0.05],
            half: [0.06, 0.2, 0.05],
            yaw,
            active: (0, steps),
        };
        (vec![sphere], vec![wall])
    }

    #[test]
    fn endpoint_positions_only_give_a_straight_line() {
        let a = [0.1, -0.2, 0.3, 0.4];
        let b = [-0.1, 0.2, 0.1, -0.4];
        let p = bare(50, vec![(0, a, "start".into()), (50, b, "goal".into())]);
        let s = solve(&p).expect("solves");
        for (t, w) in s.waypoints.iter().enumerate() {
            let u = t as f64 / 50.0;
            for d in 0..DIM {
                assert!((w[d] - (a[d] + (b[d] - a[d]) * u)).abs() < 1e-9);
            }
        }
    }

    /// With rest at both ends (x_0 = x_1, x_{T-1} = x_T) the discrete minimum of Σ‖Δ²x‖² is the
    /// cubic through those four conditions: the fourth difference vanishes at every free step.
    #[test]
    fn rest_to_rest_matches_the_analytic_minimum_acceleration_cubic() {
        let t_end = 60usize;
        let a = [0.0, 0.1, 0.2, 0.0];
        let b = [0.2, -0.1, 0.05, 0.7];
        let p = bare(
            t_end,
            vec![
                (0, a, "start".into()),
                (1, a, "start rest".into()),
                (t_end - 1, b, "goal rest".into()),
                (t_end, b, "goal".into()),
            ],
        );
        let s = solve(&p).expect("solves");
        // The cubic c(t) with c(0)=c(1)=0 and c(T−1)=c(T)=1: c(t) = t(t−1)(α t + β).
        let tf = t_end as f64;
        let m = nalgebra::Matrix2::new(
            (tf - 1.0) * (tf - 2.0) * (tf - 1.0),
            (tf - 1.0) * (tf - 2.0),
            tf * (tf - 1.0) * tf,
            tf * (tf - 1.0),
        );
        let ab = m
            .lu()
            .solve(&nalgebra::Vector2::new(1.0, 1.0))
            .expect("regular");
        let cubic = |t: f64| t * (t - 1.0) * (ab[0] * t + ab[1]);
        for (t, w) in s.waypoints.iter().enumerate() {
            let c = cubic(t as f64);
            for d in 0..DIM {
                let want = a[d] + (b[d] - a[d]) * c;
                assert!(
                    (w[d] - want).abs() < 1e-6,
                    "t {t} d {d}: {} vs {want}",
                    w[d]
                );
            }
        }
    }

    #[test]
    fn box_between_start_and_goal_is_cleared_by_the_margin() {
        let mut p = bare(
            60,
            vec![
                (0, [-0.2, 0.0, 0.08, 0.0], "start".into()),
                (60, [0.2, 0.0, 0.08, 0.0], "goal".into()),
            ],
        );
        p.w_vel = 0.01;
        p.margin = 0.01;
        p.table_z = Some(0.0);
        (p.spheres, p.obstacles) = sphere_and_wall([0.0, 0.0, 0.0], 0.0, 61);
        p.rounds = 6;
        p.gn_iterations = 20;
        let s = solve(&p).expect("a path over the wall exists");
        assert!(
            s.min_clearance >= p.margin - 1e-9,
            "clearance {} < margin {}",
            s.min_clearance,
            p.margin
        );
        // It really went over: the midpoint is above the wall top plus radius and margin.
        assert!(s.waypoints[30][2] >= 0.10 + 0.01 + 0.01 - 1e-9);
    }

    /// The smoothness part of JᵀJ summed once per plan, then the hinges on top, gives the bits
    /// of summing everything into a cleared normal at every iteration (what `solve` did), at
    /// waypoints where hinges of the table, an obstacle and the speed limit are active.
    #[test]
    fn preloaded_smoothness_gives_the_bits_of_a_cleared_normal() {
        let (a, b) = ([-0.2, 0.0, 0.02, 0.0], [0.2, 0.05, 0.08, 0.6]);
        let mut p = bare(40, vec![(0, a, "start".into()), (40, b, "goal".into())]);
        (p.w_vel, p.w_jerk, p.margin) = (0.01, 0.1, 0.01);
        p.table_z = Some(0.0);
        p.max_step = Some((0.005, 0.01));
        p.bounds = Some(([-0.3, -0.3, 0.0, -1.0], [0.3, 0.3, 0.3, 1.0]));
        (p.spheres, p.obstacles) = sphere_and_wall([0.01, 0.0, -0.005], 0.3, 41);
        let mut free = vec![None; 41];
        for (k, f) in free.iter_mut().enumerate().take(40).skip(1) {
            *f = Some(k - 1);
        }
        let n = 39 * DIM;
        let solver = Solver::new(&p, free, p.margin);
        // Waypoints through the wall and the table, faster than the limit in places.
        let x: Vec<Waypoint> = (0..=40)
            .map(|t| {
                let u = t as f64 / 40.0;
                let w = [
                    a[0] + 0.4 * u,
                    0.05 * u * u,
                    0.04 * (6.0 * u).sin(),
                    0.6 * u,
                ];
                if t % 7 == 3 {
                    [w[0] + 0.02, w[1], w[2], w[3] + 0.05]
                } else {
                    w
                }
            })
            .collect();
        let mut cleared = Normal::new(n);
        let want = solver.eval(&x, 1e3, Some(&mut cleared));
        let mut smooth = Normal::new(n);
        solver.smooth_jtj(&x, &mut smooth);
        let mut loaded = Normal::new(n);
        loaded.values.iter_mut().for_each(|v| *v = 7.0);
        loaded.grad.iter_mut().for_each(|v| *v = 7.0);
        loaded.load(&smooth);
        let got = solver.eval_with(&x, 1e3, Some(&mut loaded), true);
        assert!(want.1 > 0.0, "no hinge is active: {want:?}");
        assert_eq!(got.0.to_bits(), want.0.to_bits());
        assert_eq!((got.1, got.2), (want.1, want.2));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&loaded.values), bits(&cleared.values));
        assert_eq!(bits(&loaded.grad), bits(&cleared.grad));
        assert_ne!(
            bits(&smooth.values),
            bits(&cleared.values),
            "the hinges add nothing"
        );
    }

    #[test]
    fn goal_inside_an_obstacle_is_a_typed_error() {
        let mut p = bare(
            20,
            vec![
                (0, [-0.2, 0.0, 0.1, 0.0], "start".into()),
                (20, [0.0, 0.0, 0.05, 0.0], "goal".into()),
            ],
        );
        p.obstacles = vec![Obstacle {
            name: "box".into(),
            center: [0.0, 0.0, 0.05],
            half: [0.03, 0.03, 0.03],
            yaw: 0.3,
            active: (0, 21),
        }];
        p.spheres = vec![Sphere {
            center: [0.0; 3],
            radius: 0.005,
        }];
        match solve(&p) {
            Err(PlanError::InCollision { which, step, .. }) => {
                assert_eq!((which.as_str(), step), ("goal", 20));
            }
            other => panic!("expected InCollision, got {other:?}"),
        }
    }

    #[test]
    fn goal_outside_the_workspace_is_a_typed_error() {
        let mut p = bare(
            20,
            vec![
                (0, [0.0, 0.0, 0.1, 0.0], "start".into()),
                (20, [0.5, 0.0, 0.1, 0.0], "goal".into()),
            ],
        );
        p.bounds = Some(([-0.25, -0.25, 0.02, -1.6], [0.25, 0.25, 0.4, 1.6]));
        assert!(matches!(
            solve(&p),
            Err(PlanError::OutsideWorkspace { step: 20, .. })
        ));
    }

    #[test]
    fn speed_limit_too_tight_for_the_distance_is_infeasible() {
        let mut p = bare(
            10,
            vec![
                (0, [0.0, 0.0, 0.1, 0.0], "start".into()),
                (10, [0.2, 0.0, 0.1, 0.0], "goal".into()),
            ],
        );
        p.max_step = Some((0.01, 0.1));
        assert!(matches!(solve(&p), Err(PlanError::Infeasible { .. })));
        p.max_step = Some((0.025, 0.1));
        let s = solve(&p).expect("feasible at 2.5 cm a step");
        for w in s.waypoints.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            assert!(d <= 0.025 + 1e-4, "{d}");
        }
    }

    #[test]
    fn box_sdf_signs_and_gradients() {
        let o = Obstacle {
            name: "b".into(),
            center: [0.0; 3],
            half: [0.1, 0.2, 0.3],
            yaw: 0.0,
            active: (0, 1),
        };
        let (d, g) = box_sdf(&o, [0.15, 0.0, 0.0]);
        assert!((d - 0.05).abs() < 1e-12 && (g[0] - 1.0).abs() < 1e-12);
        let (d, g) = box_sdf(&o, [0.0, 0.0, -0.25]);
        assert!((d + 0.05).abs() < 1e-12 && (g[2] + 1.0).abs() < 1e-12);
    }
}
