//! Hall sensor and ADC.
//!
//! A magnet and a linear ratiometric hall IC (A1302-like: quiescent output `V_cc/2`,
//! ≈ 13 V/T at 5 V) face each other across the segment. Their separation is
//! `s = 2·r − offset` (sensor and magnet thickness); the on-axis dipole field falls off as
//! `B = B_rest·(s_rest/s)³`. The output `V = V_cc/2 + S·B` is sampled by the 10-bit ADC
//! (`counts = ⌊V·1024/V_ref⌋`, clamped to 0..=1023) after adding seeded Gaussian noise
//! (ChaCha8 from the world's seed). The driver inverts it with `δ = V^(−1/3) − δ₀`, where `V`
//! is the field part `S·B`.

use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use crate::scene::HallSpec;

/// One ADC with its hall sensors.
#[derive(Debug, Clone)]
pub struct Hall {
    supply_v: f64,
    reference_v: f64,
    sensitivity: f64,
    field_rest: f64,
    offset: f64,
    rest_separation: f64,
    noise: f64,
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Hall {
    /// Builds the sensor for a segment of rest radius `rest_radius_m`.
    pub fn new(spec: &HallSpec, rest_radius_m: f64, rng: ChaCha8Rng) -> Hall {
        Hall {
            supply_v: spec.supply_v,
            reference_v: spec.adc_reference_v,
            sensitivity: spec.sensitivity_v_per_t,
            field_rest: spec.field_at_rest_t,
            offset: spec.mount_offset_m,
            rest_separation: 2.0 * rest_radius_m - spec.mount_offset_m,
            noise: spec.noise_counts_rms,
            rng,
            spare: None,
        }
    }

    /// Noise-free sensor output voltage at segment radius `r`.
    pub fn voltage(&self, r: f64) -> f64 {
        let s = (2.0 * r - self.offset).max(1e-6);
        let b = self.field_rest * (self.rest_separation / s).powi(3);
        (0.5 * self.supply_v + self.sensitivity * b).clamp(0.0, self.supply_v)
    }

    /// Field part `S·B` of the output (V) — what `δ = V^(−1/3) − δ₀` inverts.
    pub fn field_voltage(&self, r: f64) -> f64 {
        self.voltage(r) - 0.5 * self.supply_v
    }

    /// One noisy 10-bit sample at radius `r`.
    pub fn sample(&mut self, r: f64) -> u16 {
        let ideal = self.voltage(r) * 1024.0 / self.reference_v;
        let noisy = ideal + self.noise * self.gaussian();
        noisy.floor().clamp(0.0, 1023.0) as u16
    }

    /// Standard normal deviate (Box–Muller on ChaCha8).
    fn gaussian(&mut self) -> f64 {
        if self.noise == 0.0 {
            return 0.0;
        }
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = ((self.rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        let u2 = ((self.rng.next_u64() >> 11) as f64) / (1u64 << 53) as f64;
        let rad = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(rad * s);
        rad * c
    }
}
