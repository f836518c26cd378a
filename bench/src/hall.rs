//! The paper's hall-sensor law (Fig. 18): the sensor's field signal falls off with the cube of
//! the magnet separation, so `V^(−1/3)` is proportional to the separation and
//! `δ = V^(−1/3) − δ0` is the segment's deflection in arbitrary units, `δ0` being the value at
//! rest. The bench orients it so a contraction (the magnet coming closer, V rising) is a
//! positive deflection: `δ = δ0 − V^(−1/3)`.
//!
//! `V` is the field part of the reading: ADC counts above the sensor's quiescent output
//! (a ratiometric linear hall IC idles at half the supply, 512 counts on a 10-bit ADC whose
//! counts are `V·1024/V_ref`).

/// The hall law with its quiescent offset and the reading at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HallLaw {
    /// ADC counts with no field (the sensor's quiescent output).
    pub quiescent_counts: f64,
    /// ADC counts per reference voltage (1024 for 10 bits).
    pub full_scale_counts: f64,
    /// δ0: `V^(−1/3)` at rest.
    pub delta0: f64,
}

impl HallLaw {
    /// The law for a `bits`-bit ADC with a half-supply quiescent output, taking `rest_counts`
    /// as the reading at rest.
    pub fn new(bits: u8, rest_counts: f64) -> HallLaw {
        let full = f64::from(1u32 << bits.clamp(1, 16));
        let mut law = HallLaw {
            quiescent_counts: full / 2.0,
            full_scale_counts: full,
            delta0: 0.0,
        };
        law.delta0 = law.inverse_cube_root(rest_counts);
        law
    }

    /// `V^(−1/3)` of a reading, with V the field signal as a fraction of full scale (readings at
    /// or below the quiescent level have no field signal and map to NaN).
    pub fn inverse_cube_root(&self, counts: f64) -> f64 {
        let v = (counts - self.quiescent_counts) / self.full_scale_counts;
        if v > 0.0 {
            v.powf(-1.0 / 3.0)
        } else {
            f64::NAN
        }
    }

    /// The deflection of a reading (arbitrary units, positive = contracted).
    pub fn deflection(&self, counts: f64) -> f64 {
        self.delta0 - self.inverse_cube_root(counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_is_zero_and_contraction_is_positive() {
        let law = HallLaw::new(10, 600.0);
        assert!(law.deflection(600.0).abs() < 1e-12);
        assert!(law.deflection(700.0) > 0.0);
        assert!(law.deflection(550.0) < 0.0);
        assert!(law.deflection(400.0).is_nan());
    }

    #[test]
    fn inverse_cube_law_recovers_separation() {
        // counts − q ∝ 1/s³ ⇒ δ ∝ s0 − s.
        let law = HallLaw::new(10, 512.0 + 1024.0 / 8.0); // s0 = 2 (V = 1/8)
        let at_s1 = 512.0 + 1024.0; // V = 1 ⇒ s = 1
        assert!((law.deflection(at_s1) - 1.0).abs() < 1e-12);
    }
}
