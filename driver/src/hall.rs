//! The hall-sensor law, from ADC counts to a segment's deflection — the one conversion the
//! driver, the bench and apps use.
//!
//! Each segment carries a magnet facing a linear ratiometric hall IC (A1302-like) across the
//! segment. The IC's output idles at half its supply and rises with the field, which falls
//! off with the cube of the magnet separation; the board's 10-bit ADC samples it as
//! `counts = ⌊V · 2^bits / V_ref⌋` (the ATmega88PA's conversion; the emulator's
//! `meshworm_sim::physics::hall` quantizes the same way). The paper's law (Fig. 18) inverts
//! it: with `V` the field part of the output (volts above the quiescent `V_cc/2`),
//! `V^(−1/3)` is proportional to the separation and `δ = V^(−1/3) − δ0` is the deflection,
//! `δ0` its value at rest. [`HallLaw::deflection`] orients it so a contraction (the magnet
//! coming closer, `V` rising) is positive: `δ0 − V^(−1/3)`.
//!
//! A reading is taken at the middle of its quantization step (`counts + ½`), the unbiased
//! estimate of the voltage the ADC floored.
//!
//! ```
//! use meshworm_driver::hall::HallLaw;
//! // 10-bit ADC and sensor both on 5 V; at rest the sensor reads 600 counts
//! let law = HallLaw::new(10, 5.0, 5.0, 600.0);
//! assert!((law.volts(511.5) - 2.5).abs() < 1e-12); // the quiescent level is V_cc/2
//! assert_eq!(law.deflection(600.0), 0.0);
//! assert!(law.deflection(700.0) > 0.0); // contracted: the magnet came closer
//! assert!(law.deflection(400.0).is_nan()); // no field signal below the quiescent level
//! ```

/// Supply (and ADC reference) of a ratiometric sensor on the board's 5 V rail: what a board
/// that does not say otherwise is taken to run at.
pub const BOARD_SUPPLY_V: f64 = 5.0;

/// The hall law of one sensor: its ADC's conversion, its quiescent output and its reading at
/// rest (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HallLaw {
    /// ADC resolution, bits (`BoardInfo::adc_bits`: 10 on the board).
    pub adc_bits: u8,
    /// ADC reference voltage, volts.
    pub reference_v: f64,
    /// Sensor supply, volts (the output idles at half of it).
    pub supply_v: f64,
    /// `δ0`: `V^(−1/3)` at rest.
    pub delta0: f64,
}

impl HallLaw {
    /// The law for an `adc_bits`-bit ADC with reference `reference_v` reading a sensor on
    /// `supply_v`, taking `rest_counts` as the reading at rest.
    #[must_use]
    pub fn new(adc_bits: u8, reference_v: f64, supply_v: f64, rest_counts: f64) -> HallLaw {
        let mut law = HallLaw {
            adc_bits: adc_bits.clamp(1, 16),
            reference_v,
            supply_v,
            delta0: 0.0,
        };
        law.delta0 = law.inverse_cube_root(rest_counts);
        law
    }

    /// The law of a ratiometric sensor sharing the board's 5 V rail with the ADC reference
    /// ([`BOARD_SUPPLY_V`]).
    #[must_use]
    pub fn ratiometric(adc_bits: u8, rest_counts: f64) -> HallLaw {
        HallLaw::new(adc_bits, BOARD_SUPPLY_V, BOARD_SUPPLY_V, rest_counts)
    }

    /// Counts per volt at the ADC input.
    #[must_use]
    pub fn counts_per_volt(&self) -> f64 {
        f64::from(1u32 << self.adc_bits.clamp(1, 16)) / self.reference_v
    }

    /// The sensor's output voltage for a reading (the middle of its quantization step).
    #[must_use]
    pub fn volts(&self, counts: f64) -> f64 {
        (counts + 0.5) / self.counts_per_volt()
    }

    /// The field part of the output for a reading: volts above the quiescent `V_cc/2`.
    #[must_use]
    pub fn field_volts(&self, counts: f64) -> f64 {
        self.volts(counts) - 0.5 * self.supply_v
    }

    /// `V^(−1/3)` of a reading, `V` its field part in volts; NaN at or below the quiescent
    /// level (no field signal).
    #[must_use]
    pub fn inverse_cube_root(&self, counts: f64) -> f64 {
        let v = self.field_volts(counts);
        if v > 0.0 {
            v.powf(-1.0 / 3.0)
        } else {
            f64::NAN
        }
    }

    /// The deflection of a reading, `δ0 − V^(−1/3)` (units of V^(−1/3), positive =
    /// contracted).
    #[must_use]
    pub fn deflection(&self, counts: f64) -> f64 {
        self.delta0 - self.inverse_cube_root(counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_cube_law_recovers_separation() {
        // field ∝ 1/s³ ⇒ V^(−1/3) ∝ s: from s0 = 2 to s = 1 the deflection is 1 unit of s
        let law = HallLaw::new(10, 1.0, 1.0, 511.5 + 1024.0 / 8.0); // V = 1/8 V ⇒ s0 = 2
        assert!((law.deflection(511.5 + 1024.0) - 1.0).abs() < 1e-12); // V = 1 V ⇒ s = 1
    }
}
