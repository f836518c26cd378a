//! The peer: the same coil ODE solved by diffsol (BDF, ESDIRK34, TR-BDF2), as a work-precision
//! comparison for the default method.
//!
//! **Same right-hand side.** Each coil's state is `[T, Tₘ, (ξ,) E]`: the wire and mesh node
//! temperatures (and the martensite fraction with rate kinetics) with the model's own `f` and
//! Jacobian ([`meshworm_sim::physics::thermal::AlgebraicOde`], [`RateOde`]) and the
//! electrical energy (its quadrature) — everything the default integrates, so the errors are
//! measured on the same variables. The Jacobian-vector product diffsol asks for is the exact
//! one (the model's analytic Jacobian, the energy's gradient).
//!
//! **Same drive, the usual way for a multistep or Runge–Kutta code.** The time span is split at
//! each switching instant of the coil (a restart: BDF at order 1); the hysteresis branch is
//! decided there with the model's own rule ([`WireModel::update_branch`]). The band edges of
//! the hysteron are left to the peer's error control (the default locates them as events).
//! The gait drive has no reversal between switches (checked: the default's run reports none),
//! so the two solve the same problem.
//!
//! **Output points**: every internal step diffsol takes, and each switch.

use std::cell::RefCell;
use std::time::Instant;

use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason, Vector};
use meshworm_sim::numerics::accuracy::{Drive, Trajectory};
use meshworm_sim::numerics::ode::SmallOde;
use meshworm_sim::physics::World;
use meshworm_sim::physics::coil::Knot;
use meshworm_sim::physics::thermal::{Branch, RateOde, WireModel};
use meshworm_sim::scene::Scene;
use serde::Serialize;

/// A diffsol method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PeerMethod {
    /// Variable-order BDF.
    Bdf,
    /// ESDIRK34 (L-stable, stiffly accurate SDIRK).
    Esdirk34,
    /// TR-BDF2.
    TrBdf2,
}

impl PeerMethod {
    /// Every peer method.
    pub const ALL: [PeerMethod; 3] = [PeerMethod::Bdf, PeerMethod::Esdirk34, PeerMethod::TrBdf2];

    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            PeerMethod::Bdf => "diffsol-bdf",
            PeerMethod::Esdirk34 => "diffsol-esdirk34",
            PeerMethod::TrBdf2 => "diffsol-tr-bdf2",
        }
    }
}

/// One peer run.
#[derive(Debug, Clone)]
pub struct PeerRun {
    /// Output points.
    pub trajectory: Trajectory,
    /// Wall time (s; problem set-up once per coil excluded, restarts included).
    pub wall_s: f64,
    /// Internal steps.
    pub steps: u64,
    /// Right-hand-side evaluations (as counted by our closures).
    pub evaluations: u64,
    /// Jacobian-vector products.
    pub jacobian_products: u64,
}

/// The coil's ODE as diffsol sees it, for the current branch and duty.
struct Coil<'a> {
    wire: &'a WireModel,
    rate: bool,
}

impl Coil<'_> {
    /// Model states and the energy.
    fn len(&self) -> usize {
        if self.rate { 4 } else { 3 }
    }

    /// `(f, J of the model states, P, ∂P/∂y)`, padded to three states.
    #[allow(clippy::type_complexity)]
    fn wire_parts(
        &self,
        branch: &Branch,
        duty: f64,
        x: &[f64],
    ) -> ([f64; 3], [[f64; 3]; 3], f64, [f64; 3]) {
        if self.rate {
            let ode: RateOde<'_> = self.wire.rate_ode(branch, duty);
            let y = [x[0], x[1], x[2]];
            let (f, j) = ode.rhs_jacobian(&y);
            let (q, g) = ode.quadrature(&y);
            (f, j, q[0], g[0])
        } else {
            let ode = self.wire.algebraic_ode(branch, duty);
            let y = [x[0], x[1]];
            let (f, j) = ode.rhs_jacobian(&y);
            let (q, g) = ode.quadrature(&y);
            (
                [f[0], f[1], 0.0],
                [[j[0][0], j[0][1], 0.0], [j[1][0], j[1][1], 0.0], [0.0; 3]],
                q[0],
                [g[0][0], g[0][1], 0.0],
            )
        }
    }
}

/// Runs `method` at tolerance `rtol` (absolute tolerances scaled with it from the scene's
/// per-unit ones, as for the default) on every coil of `scene` under `drive`.
///
/// # Errors
/// diffsol failed (the message names the coil and the time), or `cancel` returned true.
pub fn run_peer(
    scene: &Scene,
    drive: &Drive,
    method: PeerMethod,
    rtol: f64,
    cancel: &dyn Fn() -> bool,
) -> anyhow::Result<PeerRun> {
    let world = World::new(scene, 0)?;
    let wire = world
        .wire()
        .ok_or_else(|| anyhow::anyhow!("scene `{}` has no thermal model", scene.name))?;
    let rate = wire.dimension() == 3;
    let coil_ode = Coil { wire, rate };
    let n = coil_ode.len();
    let base = scene.numerics.rtol;
    let at_k = scene.numerics.atol.temperature_k * rtol / base;
    let at_x = scene.numerics.atol.fraction * rtol / base;
    let atol: Vec<f64> = if rate {
        vec![at_k, at_k, at_x, 1e-9]
    } else {
        vec![at_k, at_k, 1e-9]
    };
    let mut trajectory = Trajectory::default();
    let mut wall = 0.0;
    let (mut steps, evaluations, jacobian_products) =
        (0u64, RefCell::new(0u64), RefCell::new(0u64));
    for i in 0..drive.coils {
        let coil = world
            .coil(i)
            .ok_or_else(|| anyhow::anyhow!("no coil {i}"))?;
        let ctx = RefCell::new((coil.branch, drive.initial.get(i).copied().unwrap_or(0.0)));
        let start_state = RefCell::new({
            let mut v = vec![coil.temperature_c, coil.mesh_temperature_c];
            if rate {
                v.push(coil.xi);
            }
            v.push(0.0);
            v
        });
        let c = &coil_ode;
        let rhs = |x: &[f64], _p: &[f64], _t: f64, y: &mut [f64]| {
            *evaluations.borrow_mut() += 1;
            let (b, d) = *ctx.borrow();
            let (f, _, p, _) = c.wire_parts(&b, d, x);
            y[..n - 1].copy_from_slice(&f[..n - 1]);
            y[n - 1] = p;
        };
        let jac = |x: &[f64], _p: &[f64], _t: f64, v: &[f64], y: &mut [f64]| {
            *jacobian_products.borrow_mut() += 1;
            let (b, d) = *ctx.borrow();
            let (_, j, _, g) = c.wire_parts(&b, d, x);
            let m = n - 1;
            for (yi, row) in y.iter_mut().zip(&j).take(m) {
                *yi = row.iter().zip(v).take(m).map(|(a, b)| a * b).sum();
            }
            y[m] = g.iter().zip(v).take(m).map(|(a, b)| a * b).sum();
        };
        let init = |_p: &[f64], _t: f64, y: &mut [f64]| {
            y.copy_from_slice(&start_state.borrow());
        };
        let mut problem = OdeBuilder::<NalgebraMat<f64>>::new()
            .rtol(rtol)
            .atol(atol.clone())
            .h0(1e-6)
            .rhs_implicit(rhs, jac)
            .init(init, n)
            .build()
            .map_err(|e| anyhow::anyhow!("diffsol problem: {e}"))?;
        let mut knots: Vec<Knot> = Vec::new();
        let push = |knots: &mut Vec<Knot>, t: f64, y: &[f64]| {
            let xi = if rate {
                y[2]
            } else {
                wire.fraction_and_rate(&ctx.borrow().0, &[y[0], y[1], 0.0], &[0.0; 3])
                    .0
            };
            knots.push(Knot {
                t,
                xi,
                rate: 0.0,
                temperature_c: y[0],
                temperature_rate: 0.0,
                mesh_c: y[1],
                mesh_rate: 0.0,
                energy_j: y[n - 1],
                dense: None,
            });
        };
        push(&mut knots, 0.0, &start_state.borrow());
        let mut edges: Vec<(f64, f64)> = drive
            .switches
            .iter()
            .filter(|s| s.coil == i)
            .map(|s| (s.t, s.duty))
            .collect();
        edges.push((drive.duration_s, f64::NAN));
        let mut t0 = 0.0;
        let started = Instant::now();
        for (t1, next_duty) in edges {
            if cancel() {
                anyhow::bail!("interrupted");
            }
            if t1 > t0 {
                problem.t0 = t0;
                let y_end = solve_interval(&problem, method, t1, &mut |t, y| {
                    steps += 1;
                    push(&mut knots, t, y);
                })
                .map_err(|e| {
                    anyhow::anyhow!(
                        "{} on coil {i} from t = {t0} s to {t1} s: {e}",
                        method.name()
                    )
                })?;
                start_state.borrow_mut().copy_from_slice(&y_end);
            }
            // the switch: the model's branch decision at the new duty
            if next_duty.is_finite() {
                let y = start_state.borrow().clone();
                let mut s = coil.clone();
                s.temperature_c = y[0];
                s.mesh_temperature_c = y[1];
                s.xi = if rate {
                    y[2]
                } else {
                    wire.fraction_and_rate(&ctx.borrow().0, &[y[0], y[1], 0.0], &[0.0; 3])
                        .0
                };
                s.branch = ctx.borrow().0;
                wire.update_branch(&mut s, next_duty);
                *ctx.borrow_mut() = (s.branch, next_duty);
            }
            t0 = t1;
        }
        wall += started.elapsed().as_secs_f64();
        trajectory.coils.push(knots);
    }
    Ok(PeerRun {
        trajectory,
        wall_s: wall,
        steps,
        evaluations: *evaluations.borrow(),
        jacobian_products: *jacobian_products.borrow(),
    })
}

/// Solves one interval from `problem.t0` to `t1` with a fresh solver (a restart), calling
/// `each` at every internal step; returns the state at `t1`.
fn solve_interval<Eqn>(
    problem: &diffsol::OdeSolverProblem<Eqn>,
    method: PeerMethod,
    t1: f64,
    each: &mut dyn FnMut(f64, &[f64]),
) -> Result<Vec<f64>, diffsol::DiffsolError>
where
    Eqn: diffsol::OdeEquationsImplicit<
            T = f64,
            V = diffsol::NalgebraVec<f64>,
            M = NalgebraMat<f64>,
            C = diffsol::NalgebraContext,
        >,
{
    fn drive<'a, Eqn, S>(
        mut s: S,
        t1: f64,
        each: &mut dyn FnMut(f64, &[f64]),
    ) -> Result<Vec<f64>, diffsol::DiffsolError>
    where
        Eqn: diffsol::OdeEquations<T = f64, V = diffsol::NalgebraVec<f64>> + 'a,
        S: OdeSolverMethod<'a, Eqn>,
    {
        s.set_stop_time(t1)?;
        loop {
            let reason = s.step()?;
            let st = s.state();
            let y: Vec<f64> = (0..st.y.len()).map(|k| st.y[k]).collect();
            each(st.t, &y);
            if let OdeSolverStopReason::TstopReached = reason {
                return Ok(y);
            }
        }
    }
    match method {
        PeerMethod::Bdf => drive(problem.bdf::<NalgebraLU<f64>>()?, t1, each),
        PeerMethod::Esdirk34 => drive(problem.esdirk34::<NalgebraLU<f64>>()?, t1, each),
        PeerMethod::TrBdf2 => drive(problem.tr_bdf2::<NalgebraLU<f64>>()?, t1, each),
    }
}
