//! The physical-range checks of a parsed scene.

use super::Scene;

impl Scene {
    pub(super) fn validate(&self) -> Result<(), (String, String)> {
        let err = |f: &str, m: &str| Err((f.to_string(), m.to_string()));
        let b = &self.board;
        if b.channels == 0 || b.channels > crate::board::MAX_CHANNELS {
            return err(
                "board.channels",
                "must be 1..=255 (channel 255 is reserved for \"all channels\")",
            );
        }
        if b.adc_channels > b.channels {
            return err("board.adc_channels", "must not exceed board.channels");
        }
        if !(b.pwm_hz.is_finite() && b.pwm_hz > 0.0) {
            return err("board.pwm_hz", "must be a positive frequency");
        }
        let env = &self.environment;
        if !(env.ambient_c.is_finite() && env.ambient_c > -100.0 && env.ambient_c < 200.0) {
            return err("environment.ambient_c", "must be within -100..200 °C");
        }
        if let Some(t) = env.initial_temperature_c
            && !(t.is_finite() && t > -100.0 && t < 300.0)
        {
            return err(
                "environment.initial_temperature_c",
                "must be within -100..300 °C",
            );
        }
        if let Some(s) = &self.supply {
            if !(s.current_a.is_finite() && (0.0..=10.0).contains(&s.current_a)) {
                return err("supply.current_a", "must be within 0..=10 A");
            }
            if let Some(v) = s.compliance_v
                && !(v.is_finite() && v > 0.0)
            {
                return err("supply.compliance_v", "must be positive");
            }
        }
        if let Some(w) = &self.wire {
            let positive = [
                ("wire.diameter_m", w.diameter_m),
                ("wire.coil_mean_diameter_m", w.coil_mean_diameter_m),
                ("wire.length_m", w.length_m),
                ("wire.resistance_per_m", w.resistance_per_m),
                (
                    "wire.resistivity_martensite_uohm_cm",
                    w.resistivity_martensite_uohm_cm,
                ),
                (
                    "wire.resistivity_austenite_uohm_cm",
                    w.resistivity_austenite_uohm_cm,
                ),
                ("wire.density_kg_m3", w.density_kg_m3),
                ("wire.specific_heat_j_kgk", w.specific_heat_j_kgk),
                ("wire.convection_w_m2k", w.convection_w_m2k),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(w.exposed_fraction.is_finite()
                && w.exposed_fraction > 0.0
                && w.exposed_fraction <= 1.0)
            {
                return err("wire.exposed_fraction", "must be within (0, 1]");
            }
            if let Some(c) = w.clausius_clapeyron_mpa_k
                && !(c.is_finite() && c > 0.0)
            {
                return err("wire.clausius_clapeyron_mpa_k", "must be positive");
            }
            if !(w.latent_heat_j_kg.is_finite() && w.latent_heat_j_kg >= 0.0) {
                return err("wire.latent_heat_j_kg", "must be ≥ 0");
            }
            if w.coil_mean_diameter_m <= w.diameter_m {
                return err("wire.coil_mean_diameter_m", "must exceed the wire diameter");
            }
            let temps = [w.as_c, w.af_c, w.ms_c, w.mf_c];
            if temps.iter().any(|t| !t.is_finite()) {
                return err("wire.as_c", "transformation temperatures must be finite");
            }
            if w.af_c <= w.as_c {
                return err("wire.af_c", "must exceed wire.as_c");
            }
            if w.ms_c <= w.mf_c {
                return err("wire.ms_c", "must exceed wire.mf_c");
            }
        }
        if let Some(p) = &self.phase {
            if !(p.rate_per_s.is_finite() && p.rate_per_s > 0.0) {
                return err("phase.rate_per_s", "must be positive");
            }
            if !(p.dead_band_k.is_finite() && p.dead_band_k >= 0.0) {
                return err("phase.dead_band_k", "must be ≥ 0");
            }
        }
        if let Some(c) = &self.coil {
            let positive = [
                ("coil.wraps", c.wraps),
                (
                    "coil.shear_modulus_austenite_pa",
                    c.shear_modulus_austenite_pa,
                ),
                (
                    "coil.shear_modulus_martensite_pa",
                    c.shear_modulus_martensite_pa,
                ),
                ("coil.austenite_free_fraction", c.austenite_free_fraction),
                ("coil.slack_smoothing_m", c.slack_smoothing_m),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(c.transformation_shear_strain.is_finite()
                && (0.0..0.2).contains(&c.transformation_shear_strain))
            {
                return err("coil.transformation_shear_strain", "must be within 0..0.2");
            }
        }
        if let Some(m) = &self.mesh {
            let positive = [
                ("mesh.rest_radius_m", m.rest_radius_m),
                ("mesh.rest_length_m", m.rest_length_m),
                ("mesh.braid_turns", m.braid_turns),
                ("mesh.radial_stiffness_n_m", m.radial_stiffness_n_m),
                ("mesh.jam_scale_m", m.jam_scale_m),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(m.crossings.is_finite() && m.crossings >= 3.0) {
                return err("mesh.crossings", "must be ≥ 3");
            }
        }
        if let Some(t) = &self.tendons
            && let Some(l) = t.total_length_m
            && !(l.is_finite() && l > 0.0)
        {
            {
                return err("tendons.total_length_m", "must be positive");
            }
        }
        if let Some(g) = &self.ground {
            let positive = [
                ("ground.body_weight_n", g.body_weight_n),
                ("ground.contact_stiffness_n_m", g.contact_stiffness_n_m),
                ("ground.bending_stiffness_n_m2", g.bending_stiffness_n_m2),
                (
                    "ground.foundation_stiffness_n_m",
                    g.foundation_stiffness_n_m,
                ),
                ("ground.friction_coefficient", g.friction_coefficient),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(g.tether_drag_n.is_finite() && g.tether_drag_n >= 0.0) {
                return err("ground.tether_drag_n", "must be ≥ 0");
            }
        }
        if let Some(h) = &self.hall {
            if let Some(c) = h.constant_counts
                && c > 1023
            {
                return err("hall.constant_counts", "must be a 10-bit value (0..=1023)");
            }
            let positive = [
                ("hall.supply_v", h.supply_v),
                ("hall.adc_reference_v", h.adc_reference_v),
                ("hall.sensitivity_v_per_t", h.sensitivity_v_per_t),
                ("hall.field_at_rest_t", h.field_at_rest_t),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(h.mount_offset_m.is_finite() && h.mount_offset_m >= 0.0) {
                return err("hall.mount_offset_m", "must be ≥ 0");
            }
            if !(h.noise_counts_rms.is_finite() && h.noise_counts_rms >= 0.0) {
                return err("hall.noise_counts_rms", "must be ≥ 0");
            }
            if h.constant_counts.is_none() && !self.has_mechanics() {
                return err(
                    "hall",
                    "a physical hall sensor needs the mechanics (or set constant_counts)",
                );
            }
        }
        if let Some(mt) = &self.mesh_thermal {
            if !(mt.contact_conductance_w_k.is_finite() && mt.contact_conductance_w_k >= 0.0) {
                return err("mesh_thermal.contact_conductance_w_k", "must be ≥ 0");
            }
            for (f, v) in [
                ("mesh_thermal.heat_capacity_j_k", mt.heat_capacity_j_k),
                (
                    "mesh_thermal.conductance_to_air_w_k",
                    mt.conductance_to_air_w_k,
                ),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
        }
        let n = &self.numerics;
        if !(n.max_step_s.is_finite() && n.max_step_s > 0.0 && n.max_step_s <= 1.0) {
            return err("numerics.max_step_s", "must be within (0, 1] s");
        }
        if let Some(k) = n.max_temperature_step_k
            && !(k.is_finite() && k > 0.0)
        {
            return err("numerics.max_temperature_step_k", "must be positive");
        }
        if !(n.rtol.is_finite() && n.rtol > 0.0 && n.rtol < 1.0) {
            return err("numerics.rtol", "must be within (0, 1)");
        }
        if !(n.atol.temperature_k.is_finite() && n.atol.temperature_k > 0.0) {
            return err("numerics.atol.temperature_k", "must be positive");
        }
        if !(n.atol.fraction.is_finite() && n.atol.fraction > 0.0) {
            return err("numerics.atol.fraction", "must be positive");
        }
        if !(n.fraction_tolerance.is_finite()
            && n.fraction_tolerance > 0.0
            && n.fraction_tolerance <= 1.0)
        {
            return err("numerics.fraction_tolerance", "must be within (0, 1]");
        }
        if !(n.newton_tolerance.is_finite() && n.newton_tolerance > 0.0) {
            return err("numerics.newton_tolerance", "must be positive");
        }
        if n.newton_max_iterations == 0 {
            return err("numerics.newton_max_iterations", "must be ≥ 1");
        }
        if let Some(c) = &self.calibration {
            if !(c.duty.is_finite() && c.duty > 0.0 && c.duty <= 1.0) {
                return err("calibration.duty", "must be within (0, 1]");
            }
            if !(c.t_max_s.is_finite() && c.t_max_s > 0.0) {
                return err("calibration.t_max_s", "must be positive");
            }
        }
        if (self.coil.is_some() || self.mesh.is_some()) && !self.has_mechanics() {
            return err(
                if self.coil.is_some() { "coil" } else { "mesh" },
                "mechanics need [supply], [wire], [phase], [coil] and [mesh]",
            );
        }
        if (self.tendons.is_some() || self.ground.is_some()) && !self.has_mechanics() {
            return err(
                if self.tendons.is_some() {
                    "tendons"
                } else {
                    "ground"
                },
                "needs the segment mechanics ([coil] and [mesh])",
            );
        }
        if self.supply.is_some() != self.wire.is_some() {
            return err(
                if self.supply.is_some() {
                    "supply"
                } else {
                    "wire"
                },
                "[supply] and [wire] go together (the thermal model needs both)",
            );
        }
        if let Some(w) = &self.wire
            && !(w.max_temperature_c.is_finite() && w.max_temperature_c > -100.0)
        {
            return err(
                "wire.max_temperature_c",
                "must be a temperature above -100 °C",
            );
        }
        if let Some(mt) = &self.mesh_thermal
            && !mt.glass_transition_c.is_finite()
        {
            return err("mesh_thermal.glass_transition_c", "must be finite");
        }
        let prov = &self.board.provisioning;
        for (f, v) in [
            ("board.provisioning.rated_ambient_c", prov.rated_ambient_c),
            ("board.provisioning.current_a", prov.current_a),
            ("board.provisioning.convection_w_m2k", prov.convection_w_m2k),
            ("board.provisioning.wire_limit_c", prov.wire_limit_c),
            ("board.provisioning.mesh_limit_c", prov.mesh_limit_c),
        ] {
            if let Some(v) = v
                && !v.is_finite()
            {
                return err(f, "must be finite");
            }
        }
        if prov.convection_w_m2k.is_some_and(|h| h <= 0.0) {
            return err("board.provisioning.convection_w_m2k", "must be positive");
        }
        // 5. Safety: hardware that no provisioning can protect is refused here.
        crate::provision::check(self)?;
        Ok(())
    }
}
