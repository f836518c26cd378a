//! The exact solution of the coil's linear heat flow with the phase fraction frozen: the
//! wire and the mesh node under a constant drive, in closed form.
//!
//! With `x = T − Tₐ`, `y = Tₘ − Tₐ` and the power `P` constant over a piece,
//!
//! ```text
//! C·x′  = P − G_a·x − G_c·(x − y)
//! Cₘ·y′ = G_c·(x − y) − G_m·y
//! ```
//!
//! is linear with constant coefficients: `z(t) = z* + e^{At}·(z₀ − z*)`. Its matrix is
//! Metzler (off-diagonals `G_c/C`, `G_c/Cₘ` ≥ 0) and stable, so both eigenvalues are real and
//! negative and each component is `c₀ + c₁·e^{λ₁t} + c₂·e^{λ₂t}`: at most one interior
//! extremum, at most two crossings of any level. Without a mesh node (`G_c = 0`, or no node)
//! the two decouple into single exponentials. This is the oracle the thermal steps use
//! outside the transformation band, for any step length.

/// A sum `c₀ + c₁·e^{λ₁t} + c₂·e^{λ₂t}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exponentials {
    /// Limit as t → ∞.
    pub c0: f64,
    /// Coefficients.
    pub c: [f64; 2],
    /// Rates (≤ 0).
    pub lambda: [f64; 2],
}

/// `(e^{λt} − 1)/λ`, = t for λ = 0, accurate near 0.
fn int_exp(lambda: f64, t: f64) -> f64 {
    let z = lambda * t;
    if z.abs() < 1e-8 {
        t * (1.0 + 0.5 * z)
    } else {
        z.exp_m1() / lambda
    }
}

impl Exponentials {
    /// Value at `t`.
    pub fn at(&self, t: f64) -> f64 {
        self.c0 + self.c[0] * (self.lambda[0] * t).exp() + self.c[1] * (self.lambda[1] * t).exp()
    }

    /// Derivative at `t`.
    pub fn slope(&self, t: f64) -> f64 {
        self.c[0] * self.lambda[0] * (self.lambda[0] * t).exp()
            + self.c[1] * self.lambda[1] * (self.lambda[1] * t).exp()
    }

    /// `∫₀ᵗ (value − c₀)` … plus `c₀·t`: the integral over `[0, t]`.
    pub fn integral(&self, t: f64) -> f64 {
        self.c0 * t
            + self.c[0] * int_exp(self.lambda[0], t)
            + self.c[1] * int_exp(self.lambda[1], t)
    }

    /// The interior critical point in `(0, h)`, if any (at most one).
    pub fn critical_point(&self, h: f64) -> Option<f64> {
        let (a, b) = (self.c[0] * self.lambda[0], self.c[1] * self.lambda[1]);
        let d = self.lambda[0] - self.lambda[1];
        if a == 0.0 || b == 0.0 || d == 0.0 {
            return None;
        }
        // a·e^{λ₁t} + b·e^{λ₂t} = 0  ⇔  e^{(λ₁−λ₂)t} = −b/a
        let ratio = -b / a;
        if ratio.is_nan() || ratio <= 0.0 {
            return None;
        }
        let t = ratio.ln() / d;
        (t.is_finite() && t > 0.0 && t < h).then_some(t)
    }

    /// Largest value over `[0, h]` and where it is.
    pub fn max_on(&self, h: f64) -> (f64, f64) {
        let (v0, vh) = (self.at(0.0), self.at(h));
        let mut best = if vh > v0 { (vh, h) } else { (v0, 0.0) };
        if let Some(t) = self.critical_point(h) {
            let v = self.at(t);
            if v > best.0 {
                best = (v, t);
            }
        }
        best
    }

    /// Smallest and largest value over `[0, h]`.
    pub fn range_on(&self, h: f64) -> (f64, f64) {
        let (v0, vh) = (self.at(0.0), self.at(h));
        let (mut lo, mut hi) = (v0.min(vh), v0.max(vh));
        if let Some(t) = self.critical_point(h) {
            let v = self.at(t);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        (lo, hi)
    }

    /// The first time in `(0, h]` the value reaches `level` from the side it starts on
    /// (`None` if it does not), located by bisection on the monotone pieces.
    pub fn first_crossing(&self, level: f64, h: f64) -> Option<f64> {
        let v0 = self.at(0.0);
        if v0 == level {
            return Some(0.0);
        }
        let above = v0 > level;
        let crossed = |v: f64| if above { v <= level } else { v >= level };
        let mut ends = [0.0, h, h];
        let mut n = 2;
        if let Some(t) = self.critical_point(h) {
            ends = [0.0, t, h];
            n = 3;
        }
        for w in ends[..n].windows(2) {
            let (mut a, mut b) = (w[0], w[1]);
            if !crossed(self.at(b)) {
                continue;
            }
            for _ in 0..80 {
                let m = 0.5 * (a + b);
                if crossed(self.at(m)) {
                    b = m;
                } else {
                    a = m;
                }
                if b - a <= 1e-13 * h.max(1e-9) {
                    break;
                }
            }
            return Some(b);
        }
        None
    }
}

/// The two-node flow from one state under one drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flow {
    /// Wire excess temperature `x(t)` (K).
    pub wire: Exponentials,
    /// Mesh-node excess temperature `y(t)` (K); constant 0 without a node.
    pub mesh: Exponentials,
}

/// The coefficients of the heat flow of one coil.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conductances {
    /// Wire heat capacity `C` (J/K).
    pub wire_capacity: f64,
    /// Wire to air `G_a` (W/K).
    pub wire_air: f64,
    /// Wire to mesh node `G_c` (W/K); 0 without a node.
    pub contact: f64,
    /// Mesh node heat capacity `Cₘ` (J/K); 0 without a node.
    pub mesh_capacity: f64,
    /// Mesh node to air `G_m` (W/K).
    pub mesh_air: f64,
}

impl Conductances {
    /// Whether the mesh node is a state.
    pub fn has_node(&self) -> bool {
        self.mesh_capacity > 0.0
    }

    /// The flow from `(x0, y0)` under power `p` (W) into the wire.
    pub fn flow(&self, x0: f64, y0: f64, p: f64) -> Flow {
        let c = self.wire_capacity;
        if !self.has_node() || self.contact == 0.0 {
            // decoupled: the wire alone, the node relaxing on its own
            let a = -(self.wire_air + self.contact) / c;
            let xs = p / (self.wire_air + self.contact);
            let (d, ys) = if self.has_node() {
                (-self.mesh_air / self.mesh_capacity, 0.0)
            } else {
                (0.0, y0)
            };
            return Flow {
                wire: Exponentials {
                    c0: xs,
                    c: [x0 - xs, 0.0],
                    lambda: [a, 0.0],
                },
                mesh: Exponentials {
                    c0: ys,
                    c: [0.0, y0 - ys],
                    lambda: [0.0, d],
                },
            };
        }
        let cm = self.mesh_capacity;
        let a = -(self.wire_air + self.contact) / c;
        let b = self.contact / c;
        let cc = self.contact / cm;
        let d = -(self.contact + self.mesh_air) / cm;
        let det = a * d - b * cc;
        // equilibrium: A·z* = −(P/C, 0)
        let xs = -d * p / (c * det);
        let ys = cc * p / (c * det);
        let half_tr = 0.5 * (a + d);
        let root = (0.25 * (a - d) * (a - d) + b * cc).sqrt();
        let (l1, l2) = (half_tr + root, half_tr - root);
        let (dx, dy) = (x0 - xs, y0 - ys);
        // e^{At}·δ = [e^{λ₁t}(A − λ₂)δ − e^{λ₂t}(A − λ₁)δ]/(λ₁ − λ₂)
        let den = l1 - l2;
        let m2 = [(a - l2) * dx + b * dy, cc * dx + (d - l2) * dy];
        let m1 = [(a - l1) * dx + b * dy, cc * dx + (d - l1) * dy];
        Flow {
            wire: Exponentials {
                c0: xs,
                c: [m2[0] / den, -m1[0] / den],
                lambda: [l1, l2],
            },
            mesh: Exponentials {
                c0: ys,
                c: [m2[1] / den, -m1[1] / den],
                lambda: [l1, l2],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coil() -> Conductances {
        Conductances {
            wire_capacity: 0.0276,
            wire_air: 0.016,
            contact: 0.0066,
            mesh_capacity: 0.010,
            mesh_air: 0.0058,
        }
    }

    /// The closed form against a fine RK4 integration of the two-node equations.
    #[test]
    fn closed_form_matches_a_numerical_integration() {
        let k = coil();
        for &(x0, y0, p) in &[(0.0, 0.0, 13.0), (90.0, 20.0, 0.0), (10.0, 40.0, 2.0)] {
            let f = k.flow(x0, y0, p);
            let rhs = |x: f64, y: f64| {
                (
                    (p - k.wire_air * x - k.contact * (x - y)) / k.wire_capacity,
                    (k.contact * (x - y) - k.mesh_air * y) / k.mesh_capacity,
                )
            };
            let (mut x, mut y, h) = (x0, y0, 1e-5);
            let (mut ix, mut iy) = (0.0, 0.0);
            for _ in 0..300_000 {
                let k1 = rhs(x, y);
                let k2 = rhs(x + 0.5 * h * k1.0, y + 0.5 * h * k1.1);
                let k3 = rhs(x + 0.5 * h * k2.0, y + 0.5 * h * k2.1);
                let k4 = rhs(x + h * k3.0, y + h * k3.1);
                let (nx, ny) = (
                    x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
                    y + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
                );
                ix += 0.5 * h * (x + nx);
                iy += 0.5 * h * (y + ny);
                (x, y) = (nx, ny);
            }
            assert!(
                (f.wire.at(3.0) - x).abs() < 1e-8,
                "{} vs {x}",
                f.wire.at(3.0)
            );
            assert!(
                (f.mesh.at(3.0) - y).abs() < 1e-8,
                "{} vs {y}",
                f.mesh.at(3.0)
            );
            assert!((f.wire.integral(3.0) - ix).abs() < 1e-6);
            assert!((f.mesh.integral(3.0) - iy).abs() < 1e-6);
        }
    }

    #[test]
    fn peaks_and_crossings() {
        let k = coil();
        // a hot wire over a cold mesh, switched off: the mesh peaks inside
        let f = k.flow(100.0, 0.0, 0.0);
        let (peak, at) = f.mesh.max_on(10.0);
        assert!(at > 0.0 && at < 10.0 && peak > 10.0);
        let t = f.wire.first_crossing(50.0, 10.0).unwrap();
        assert!((f.wire.at(t) - 50.0).abs() < 1e-9);
        assert!(f.wire.first_crossing(150.0, 10.0).is_none());
    }
}
