//! Stepping of the coil model (`super`): exact linear pieces outside the transformation band,
//! thermal sub-steps inside it, PWM edges, and the bookkeeping (energies, peaks, damage).
//!
//! * **Outside the band** (the phase fraction cannot move over the piece) the two-node linear
//!   flow is solved exactly ([`super::flow`]) for any step length, with the wire's and the
//!   node's peaks and limit crossings inside the step in closed form.
//! * **Inside the band** the wire takes sub-steps of at most `max_temperature_step_k` (and a
//!   twentieth of the node's time constant) with the node temperature frozen in the wire's
//!   equation (first-order splitting); the node then takes the heat the wire gave it, exactly,
//!   so the energy books close whatever the step.

use super::flow::Flow;
use super::{CoilState, Exceedance, NonFinite, WireModel};
use crate::numerics::{Counters, Method, phi12, phi12_2x2};
use crate::scene::{HysteronShape, PhaseKinetics};

/// Where the wire and the node peaked inside a step and first passed their limits.
#[derive(Debug, Clone, Copy)]
struct StepPeaks {
    /// Highest wire temperature in the step and when (°C, s from the step start).
    wire: (f64, f64),
    /// First passage of the wire limit (s from the step start), if it happened in the step.
    wire_cross: Option<f64>,
    /// Highest node temperature in the step and when.
    mesh: (f64, f64),
    /// First passage of the glass transition, if it happened in the step.
    mesh_cross: Option<f64>,
}

impl WireModel {
    /// The exact flow from the state now at `duty` (ξ frozen).
    fn flow_now(&self, s: &CoilState, duty: f64) -> Flow {
        let (p, _) = self.power(duty, self.resistance(s.xi));
        self.conductances().flow(
            s.temperature_c - self.ambient_c,
            s.mesh_temperature_c - self.ambient_c,
            p,
        )
    }

    /// Whether the fraction is frozen on its branch, and the band in which it could change
    /// (`None` where no exact quiet test applies: rate kinetics, logistic shape).
    fn band(&self, s: &CoilState) -> Option<(bool, f64, f64)> {
        match self.kinetics {
            None => Some((true, f64::INFINITY, f64::NEG_INFINITY)),
            Some(PhaseKinetics::Rate) => None,
            Some(PhaseKinetics::Algebraic) => {
                if self.hysteron.shape != HysteronShape::Cosine {
                    return None;
                }
                let b = &s.branch;
                let frozen = match b.direction {
                    super::Direction::Heating => s.xi <= 0.0,
                    super::Direction::Cooling => s.xi >= 1.0,
                } || b.past_band();
                let (lo, hi) = self.hysteron.active_band(b.direction, s.xi);
                Some((frozen, lo, hi))
            }
        }
    }

    /// The exact flow over `h` if ξ cannot change over it (thermal-only; or algebraic cosine
    /// branch whose active band the exact trajectory does not touch).
    fn quiet_flow(&self, s: &CoilState, h: f64, duty: f64) -> Option<Flow> {
        let (frozen, lo, hi) = self.band(s)?;
        let flow = self.flow_now(s, duty);
        if frozen {
            return Some(flow);
        }
        let (a, c) = flow.wire.range_on(h);
        let (a, c) = (a + self.ambient_c, c + self.ambient_c);
        (c <= lo || a >= hi).then_some(flow)
    }

    /// True if ξ cannot change over `h` at `duty`: the exact linear step then covers it.
    pub fn is_quiet(&self, s: &CoilState, h: f64, duty: f64) -> bool {
        self.quiet_flow(s, h, duty).is_some()
    }

    /// Time until the exact trajectory (ξ frozen) reaches the active band's edge, if it starts
    /// outside the band and reaches it within `h`.
    pub fn time_to_band(&self, s: &CoilState, h: f64, duty: f64) -> Option<f64> {
        let (frozen, lo, hi) = self.band(s)?;
        if frozen || self.kinetics.is_none() {
            return None;
        }
        let t0 = s.temperature_c;
        let edge = if t0 <= lo {
            lo
        } else if t0 >= hi {
            hi
        } else {
            return None;
        };
        self.flow_now(s, duty)
            .wire
            .first_crossing(edge - self.ambient_c, h)
    }

    /// Advances one coil over `[t0, t1]` with gate duty `duty`, PWM switched at `pwm_hz` if
    /// `switched`, with at most `max_dt_k` kelvin per sub-step.
    #[allow(clippy::too_many_arguments)]
    pub fn advance(
        &self,
        s: &mut CoilState,
        t0: f64,
        t1: f64,
        duty: f64,
        switched: Option<f64>,
        method: Method,
        max_dt_k: Option<f64>,
        counters: &mut Counters,
    ) -> Result<(), NonFinite> {
        s.duty = duty;
        match switched {
            Some(pwm_hz) if duty > 0.0 && duty < 1.0 => {
                let period = 1.0 / pwm_hz;
                let mut a = t0;
                while a < t1 {
                    let k = (a / period + 1e-9).floor();
                    let start = k * period;
                    let off_edge = start + duty * period;
                    let next = start + period;
                    let (b, d) = if a < off_edge - 1e-15 {
                        (off_edge.min(t1), 1.0)
                    } else {
                        (next.min(t1), 0.0)
                    };
                    if b <= a {
                        break;
                    }
                    self.advance_piece(s, a, b, d, method, max_dt_k, counters)?;
                    a = b;
                }
                s.duty = duty;
                Ok(())
            }
            _ => self.advance_piece(s, t0, t1, duty, method, max_dt_k, counters),
        }
    }

    /// Longest thermal sub-step the frozen-node splitting allows (s).
    fn node_step_cap(&self) -> f64 {
        self.mesh
            .filter(|m| m.contact_w_k > 0.0)
            .map_or(f64::INFINITY, |m| 0.05 * m.time_constant_s())
    }

    #[allow(clippy::too_many_arguments)]
    fn advance_piece(
        &self,
        s: &mut CoilState,
        t0: f64,
        t1: f64,
        duty: f64,
        method: Method,
        max_dt_k: Option<f64>,
        counters: &mut Counters,
    ) -> Result<(), NonFinite> {
        let span = t1 - t0;
        if span <= 0.0 {
            return Ok(());
        }
        // Event: branch decision at the switching instant.
        self.update_branch(s, duty);
        let mut t = t0;
        let mut guard = 0u32;
        let node_cap = self.node_step_cap();
        while t < t1 && guard < 4_000_000 {
            guard += 1;
            let rem = t1 - t;
            if method == Method::Exponential {
                // Outside the active band the linear solution is exact for any step: jump to
                // the end of the piece, or exactly onto the band edge.
                if let Some(flow) = self.quiet_flow(s, rem, duty) {
                    self.exact_step(s, t, rem, duty, &flow, counters);
                    break;
                }
                if let Some(te) = self.time_to_band(s, rem, duty)
                    && te > 1e-12
                    && te < rem
                {
                    let flow = self.flow_now(s, duty);
                    self.exact_step(s, t, te, duty, &flow, counters);
                    self.update_branch(s, duty);
                    t += te;
                    continue;
                }
            }
            let r = self.rate_now(s, duty);
            counters.derivative_evaluations += 1;
            let mut h = match max_dt_k {
                Some(k) if r != 0.0 => (k / r.abs()).min(rem),
                _ => rem,
            };
            h = h.min(node_cap);
            if rem - h < 1e-9 * rem.max(1e-6) {
                h = rem;
            }
            let (before, mesh_before) = (s.temperature_c, s.mesh_temperature_c);
            let exchanged = match (method, self.kinetics) {
                (Method::Exponential, Some(PhaseKinetics::Rate)) => {
                    self.step_exp_rate(s, h, duty, counters)
                }
                (Method::Exponential, _) => self.step_exp_algebraic(s, h, duty, counters),
                (Method::Rk4, Some(PhaseKinetics::Rate)) => {
                    self.step_rk4_rate(s, h, duty, counters)
                }
                (Method::Rk4, _) => self.step_rk4_algebraic(s, h, duty, counters),
            };
            self.step_node(s, h, exchanged);
            if !(s.temperature_c.is_finite()
                && s.xi.is_finite()
                && s.energy_in_j.is_finite()
                && s.mesh_temperature_c.is_finite())
            {
                return Err(NonFinite { time_s: t + h });
            }
            self.update_branch(s, duty);
            let peaks = self.linear_peaks(before, s.temperature_c, mesh_before, s, h);
            self.book(s, t, peaks, counters);
            t = if h == rem { t1 } else { t + h };
        }
        Ok(())
    }

    /// The exact step of `h` along `flow` (ξ frozen): state, energies, peaks.
    fn exact_step(
        &self,
        s: &mut CoilState,
        start: f64,
        h: f64,
        duty: f64,
        flow: &Flow,
        counters: &mut Counters,
    ) {
        let (p, _) = self.power(duty, self.resistance(s.xi));
        let k = self.conductances();
        let ta = self.ambient_c;
        s.energy_in_j += p * h;
        s.energy_convected_j += k.wire_air * flow.wire.integral(h);
        if k.has_node() {
            s.energy_convected_j += k.mesh_air * flow.mesh.integral(h);
            s.mesh_temperature_c = ta + flow.mesh.at(h);
        }
        s.temperature_c = ta + flow.wire.at(h);
        let (wire_peak, wire_at) = flow.wire.max_on(h);
        let (mesh_peak, mesh_at) = if k.has_node() {
            flow.mesh.max_on(h)
        } else {
            (s.mesh_temperature_c - ta, 0.0)
        };
        let wire_cross = up_crossing(&flow.wire, self.max_temperature_c - ta, h);
        let mesh_cross = match (self.glass_transition_c, k.has_node()) {
            (Some(tg), true) => up_crossing(&flow.mesh, tg - ta, h),
            _ => None,
        };
        let peaks = StepPeaks {
            wire: (ta + wire_peak, wire_at),
            wire_cross,
            mesh: (ta + mesh_peak, mesh_at),
            mesh_cross,
        };
        self.book(s, start, peaks, counters);
    }

    /// Peaks over a sub-step: the wire taken as straight between its ends, the node monotone
    /// (a first-order response to a constant inflow).
    fn linear_peaks(
        &self,
        before: f64,
        after: f64,
        mesh_before: f64,
        s: &CoilState,
        h: f64,
    ) -> StepPeaks {
        let cross = |v0: f64, v1: f64, limit: f64| -> Option<f64> {
            (v0 < limit && v1 >= limit).then(|| h * (limit - v0) / (v1 - v0))
        };
        let mesh_after = s.mesh_temperature_c;
        StepPeaks {
            wire: if after > before {
                (after, h)
            } else {
                (before, 0.0)
            },
            wire_cross: cross(before, after, self.max_temperature_c),
            mesh: if mesh_after > mesh_before {
                (mesh_after, h)
            } else {
                (mesh_before, 0.0)
            },
            mesh_cross: self
                .glass_transition_c
                .and_then(|tg| cross(mesh_before, mesh_after, tg)),
        }
    }

    /// Book-keeping after a step from `start` (s): peaks and passed limits.
    fn book(&self, s: &mut CoilState, start: f64, peaks: StepPeaks, counters: &mut Counters) {
        counters.steps += 1;
        let (wire_peak, wire_at) = peaks.wire;
        s.peak_temperature_c = s.peak_temperature_c.max(wire_peak);
        if wire_peak > self.max_temperature_c || s.wire_damage.is_some_and(|d| wire_peak > d.peak_c)
        {
            let first = peaks.wire_cross.unwrap_or(0.0);
            record(
                &mut s.wire_damage,
                self.max_temperature_c,
                start + first,
                wire_peak,
                start + wire_at,
            );
        }
        let (mesh_peak, mesh_at) = peaks.mesh;
        s.peak_mesh_temperature_c = s.peak_mesh_temperature_c.max(mesh_peak);
        if let Some(tg) = self.glass_transition_c
            && (mesh_peak > tg || s.mesh_damage.is_some_and(|d| mesh_peak > d.peak_c))
        {
            let first = peaks.mesh_cross.unwrap_or(0.0);
            record(
                &mut s.mesh_damage,
                tg,
                start + first,
                mesh_peak,
                start + mesh_at,
            );
        }
    }

    /// The node after a sub-step in which the wire gave it `exchanged` joules: a constant
    /// inflow `exchanged/h` against its loss to the air, solved exactly.
    fn step_node(&self, s: &mut CoilState, h: f64, exchanged: f64) {
        let Some(m) = self.mesh.filter(|m| m.heat_capacity_j_k > 0.0) else {
            return;
        };
        let ta = self.ambient_c;
        let y0 = s.mesh_temperature_c - ta;
        let q = exchanged / h;
        let (y1, integral) = if m.conductance_w_k > 0.0 {
            let beta = m.conductance_w_k / m.heat_capacity_j_k;
            let y_inf = q / m.conductance_w_k;
            let decay = -(-beta * h).exp_m1(); // 1 − e^{−βh}
            (
                y_inf + (y0 - y_inf) * (1.0 - decay),
                y_inf * h + (y0 - y_inf) * decay / beta,
            )
        } else {
            let slope = q / m.heat_capacity_j_k;
            (y0 + slope * h, y0 * h + 0.5 * slope * h * h)
        };
        s.mesh_temperature_c = ta + y1;
        s.energy_convected_j += m.conductance_w_k * integral;
    }

    /// dT/dt now (for the sub-step count).
    fn rate_now(&self, s: &CoilState, duty: f64) -> f64 {
        match self.kinetics {
            Some(PhaseKinetics::Rate) => {
                self.rhs_rate(&s.branch, s.temperature_c, s.xi, s.mesh_temperature_c, duty)
                    .0[0]
            }
            _ => {
                self.rhs_algebraic(
                    &s.branch,
                    s.temperature_c,
                    s.mesh_temperature_c,
                    duty,
                    false,
                )
                .0
            }
        }
    }

    /// Heat the wire gave the node over a sub-step, `G_c·∫(T − Tₘ₀)`, from `∫(T − T₀)`.
    fn exchanged(&self, t0: f64, tm0: f64, h: f64, int_dev: f64) -> f64 {
        self.mesh
            .map_or(0.0, |m| m.contact_w_k * (h * (t0 - tm0) + int_dev))
    }

    /// Exponential Rosenbrock–Euler sub-step of the algebraic model; returns the heat given to
    /// the node.
    fn step_exp_algebraic(&self, s: &mut CoilState, h: f64, duty: f64, c: &mut Counters) -> f64 {
        let (t0, tm0) = (s.temperature_c, s.mesh_temperature_c);
        let (f, j, p, p_t) = self.rhs_algebraic(&s.branch, t0, tm0, duty, true);
        c.derivative_evaluations += 1;
        c.jacobian_evaluations += 1;
        // The growth part of the Jacobian is capped at h·J ≤ 1/2: exact on the linear thermal
        // part (J < 0) and second order as h → 0, without the exponential overshoot a long
        // step would take where the latent capacity collapses at the end of the band.
        let (p1, p2) = phi12((h * j).min(0.5));
        let dt = h * p1 * f;
        let int_dev = h * h * p2 * f; // ∫₀ʰ (T(s) − T₀) ds
        s.energy_in_j += h * p + p_t * int_dev;
        s.energy_convected_j += self.conductance_w_k * (h * (t0 - self.ambient_c) + int_dev);
        s.temperature_c = t0 + dt;
        if self.kinetics.is_some() {
            s.xi = s.branch.xi(&self.hysteron, s.temperature_c).v;
        }
        self.exchanged(t0, tm0, h, int_dev)
    }

    fn step_exp_rate(&self, s: &mut CoilState, h: f64, duty: f64, c: &mut Counters) -> f64 {
        let tm0 = s.mesh_temperature_c;
        let (f, j, p, p_xi) = self.rhs_rate(&s.branch, s.temperature_c, s.xi, tm0, duty);
        c.derivative_evaluations += 1;
        c.jacobian_evaluations += 1;
        let hj = [[h * j[0][0], h * j[0][1]], [h * j[1][0], h * j[1][1]]];
        let (v1, v2) = phi12_2x2(hj, f);
        let t0 = s.temperature_c;
        let int_t = h * h * v2[0];
        let int_xi = h * h * v2[1];
        s.energy_in_j += h * p + p_xi * int_xi;
        s.energy_convected_j += self.conductance_w_k * (h * (t0 - self.ambient_c) + int_t);
        s.temperature_c = t0 + h * v1[0];
        s.xi = (s.xi + h * v1[1]).clamp(0.0, 1.0);
        self.exchanged(t0, tm0, h, int_t)
    }

    fn step_rk4_algebraic(&self, s: &mut CoilState, h: f64, duty: f64, c: &mut Counters) -> f64 {
        let g = self.conductance_w_k;
        let ta = self.ambient_c;
        let tm0 = s.mesh_temperature_c;
        let eval = |t: f64| {
            let (f, _, p, _) = self.rhs_algebraic(&s.branch, t, tm0, duty, false);
            (f, p, g * (t - ta), t)
        };
        let t0 = s.temperature_c;
        let k1 = eval(t0);
        let k2 = eval(t0 + 0.5 * h * k1.0);
        let k3 = eval(t0 + 0.5 * h * k2.0);
        let k4 = eval(t0 + h * k3.0);
        c.derivative_evaluations += 4;
        s.temperature_c = t0 + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        s.energy_in_j += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        s.energy_convected_j += h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
        let int_t = h / 6.0 * (k1.3 + 2.0 * k2.3 + 2.0 * k3.3 + k4.3);
        if self.kinetics.is_some() {
            s.xi = s.branch.xi(&self.hysteron, s.temperature_c).v;
        }
        self.exchanged(t0, tm0, h, int_t - h * t0)
    }

    fn step_rk4_rate(&self, s: &mut CoilState, h: f64, duty: f64, c: &mut Counters) -> f64 {
        let g = self.conductance_w_k;
        let ta = self.ambient_c;
        let tm0 = s.mesh_temperature_c;
        let eval = |t: f64, xi: f64| {
            let (f, _, p, _) = self.rhs_rate(&s.branch, t, xi, tm0, duty);
            (f[0], f[1], p, g * (t - ta), t)
        };
        let (t0, x0) = (s.temperature_c, s.xi);
        let k1 = eval(t0, x0);
        let k2 = eval(t0 + 0.5 * h * k1.0, x0 + 0.5 * h * k1.1);
        let k3 = eval(t0 + 0.5 * h * k2.0, x0 + 0.5 * h * k2.1);
        let k4 = eval(t0 + h * k3.0, x0 + h * k3.1);
        c.derivative_evaluations += 4;
        s.temperature_c = t0 + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        s.xi = x0 + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        if s.xi.is_finite() {
            s.xi = s.xi.clamp(0.0, 1.0);
        }
        s.energy_in_j += h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
        s.energy_convected_j += h / 6.0 * (k1.3 + 2.0 * k2.3 + 2.0 * k3.3 + k4.3);
        let int_t = h / 6.0 * (k1.4 + 2.0 * k2.4 + 2.0 * k3.4 + k4.4);
        self.exchanged(t0, tm0, h, int_t - h * t0)
    }
}

/// The first time in `[0, h]` a value reaches `level` from below (0 if it starts at or above).
fn up_crossing(e: &super::flow::Exponentials, level: f64, h: f64) -> Option<f64> {
    if e.at(0.0) >= level {
        Some(0.0)
    } else {
        e.first_crossing(level, h)
    }
}

/// Records a passed limit: the first passage is kept, the peak raised.
fn record(slot: &mut Option<Exceedance>, limit_c: f64, first: f64, value: f64, at: f64) {
    match slot {
        Some(d) => {
            if value > d.peak_c {
                d.peak_c = value;
                d.peak_time_s = at;
            }
        }
        None => {
            *slot = Some(Exceedance {
                limit_c,
                first_time_s: first,
                peak_c: value,
                peak_time_s: at,
            });
        }
    }
}
