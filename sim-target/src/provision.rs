//! Board provisioning from a scene: the emulated board's thermal protection is built for the
//! scene's hardware, as a real board is built for its coils.
//!
//! The firmware (`meshworm_firmware::thermal`) bounds each coil's wire and mesh temperatures
//! from a [`Provisioning`]: drive current, coil resistance in both phases, the wire's heat
//! capacity, its lowest conductance to the air, its latent heat, the austenite finish
//! temperature, the wire and mesh limits and the highest ambient the board is rated for. The
//! emulator derives every figure from the scene (`[supply]`, `[wire]`, `[mesh_thermal]`,
//! `[environment]`), or from `[board.provisioning]` where the scene provisions for worse
//! hardware than it has (a margin). Figures are rounded in the safe direction (current,
//! resistance and the rated ambient up; conductance, latent heat and limits down).
//!
//! A scene whose hardware no provisioning can protect — an ambient above the wire's damage
//! limit or the mesh's glass transition, an austenite finish above the wire limit, a board
//! provisioned for better hardware than the scene has, or rated below the scene's ambient — is
//! refused at load ([`check`]) with one line naming the field.
//!
//! ```
//! use meshworm_sim::{provision, scene::Scene};
//! let paper = Scene::builtin("paper")?;
//! let p = provision::provisioning(&paper).expect("valid").expect("has a coil");
//! assert_eq!(p.drive_current_ma, 400);
//! assert_eq!(p.wire_limit_dc, 1500);
//! let hot = Scene::from_toml("base = \"paper\"\n[environment]\nambient_c = 105.0\n", "hot.toml");
//! assert!(hot.unwrap_err().to_string().contains("environment.ambient_c"));
//! # Ok::<(), meshworm_sim::scene::SceneError>(())
//! ```

use meshworm_firmware::thermal::{ProvisioningError, ThermalModel};
use meshworm_protocol::Provisioning;

use crate::scene::Scene;

/// A field of the scene and what is wrong with it.
pub type FieldError = (String, String);

fn field(f: &str, message: String) -> FieldError {
    (f.to_string(), message)
}

/// `v` in `unit`s rounded up (`up`) or down, as a `u32`; `None` if it does not fit.
fn to_u32(v: f64, unit: f64, up: bool) -> Option<u32> {
    let x = v / unit;
    let x = if up { x.ceil() } else { x.floor() };
    (x.is_finite() && (0.0..=f64::from(u32::MAX)).contains(&x)).then_some(x as u32)
}

/// `v` °C in tenths rounded up or down, as an `i16`; `None` if it does not fit.
fn to_dc(v: f64, up: bool) -> Option<i16> {
    let x = v * 10.0;
    let x = if up { x.ceil() } else { x.floor() };
    (x.is_finite() && (f64::from(i16::MIN)..=f64::from(i16::MAX)).contains(&x)).then_some(x as i16)
}

/// The provisioning of `scene`'s board: `Ok(None)` for a scene with no coil (`[supply]` and
/// `[wire]`), whose board keeps the firmware's default (the paper's coil).
///
/// # Errors
/// The field that cannot be provisioned, and why.
pub fn provisioning(scene: &Scene) -> Result<Option<Provisioning>, FieldError> {
    let (Some(wire), Some(supply)) = (&scene.wire, &scene.supply) else {
        return Ok(None);
    };
    let prov = &scene.board.provisioning;
    let ambient = scene.environment.ambient_c;
    let rated = prov.rated_ambient_c.unwrap_or(ambient);
    let current = prov.current_a.unwrap_or(supply.current_a);
    let h = prov.convection_w_m2k.unwrap_or(wire.convection_w_m2k);
    let wire_limit = prov.wire_limit_c.unwrap_or(wire.max_temperature_c);
    let mesh = scene.mesh_thermal.as_ref();
    let mesh_limit = prov
        .mesh_limit_c
        .or(mesh.map(|m| m.glass_transition_c))
        .unwrap_or(f64::from(i16::MAX) / 10.0);

    // provisioned for better hardware than the scene has: the board would let it overheat
    if current < supply.current_a {
        return Err(field(
            "board.provisioning.current_a",
            format!(
                "{current} A is below the supply's {} A (supply.current_a): the board would under-count the heat",
                supply.current_a
            ),
        ));
    }
    if h > wire.convection_w_m2k {
        return Err(field(
            "board.provisioning.convection_w_m2k",
            format!(
                "{h} W/(m²·K) is above the wire's {} (wire.convection_w_m2k): the board would count on cooling the coil does not have",
                wire.convection_w_m2k
            ),
        ));
    }
    if wire_limit > wire.max_temperature_c {
        return Err(field(
            "board.provisioning.wire_limit_c",
            format!(
                "{wire_limit} °C is above the wire's damage limit {} °C (wire.max_temperature_c)",
                wire.max_temperature_c
            ),
        ));
    }
    if let (Some(m), Some(limit)) = (mesh, prov.mesh_limit_c)
        && limit > m.glass_transition_c
    {
        return Err(field(
            "board.provisioning.mesh_limit_c",
            format!(
                "{limit} °C is above the mesh's glass transition {} °C (mesh_thermal.glass_transition_c)",
                m.glass_transition_c
            ),
        ));
    }
    // hardware no provisioning can protect
    if ambient >= wire.max_temperature_c {
        return Err(field(
            "environment.ambient_c",
            format!(
                "{ambient} °C is at or above the wire's damage limit {} °C (wire.max_temperature_c): no drive can keep the coil below it",
                wire.max_temperature_c
            ),
        ));
    }
    if let Some(m) = mesh
        && ambient >= m.glass_transition_c
    {
        return Err(field(
            "environment.ambient_c",
            format!(
                "{ambient} °C is at or above the mesh's glass transition {} °C (mesh_thermal.glass_transition_c): the mesh softens with every channel off",
                m.glass_transition_c
            ),
        ));
    }
    if ambient > rated {
        return Err(field(
            "environment.ambient_c",
            format!(
                "{ambient} °C is above the {rated} °C the board is rated for (board.provisioning.rated_ambient_c)"
            ),
        ));
    }
    if let Some(t0) = scene.environment.initial_temperature_c
        && t0 > wire_limit
    {
        return Err(field(
            "environment.initial_temperature_c",
            format!("{t0} °C is above the wire limit {wire_limit} °C"),
        ));
    }

    let mass = crate::physics::thermal::wire_mass_kg(wire);
    let (r_m, r_a) = crate::physics::thermal::coil_resistances(wire);
    let transforms = scene.phase.is_some();
    let too_big = |f: &str| field(f, "too large to provision (a u32 overflow)".to_string());
    let p = Provisioning {
        drive_current_ma: u16::try_from(to_u32(current, 1e-3, true).unwrap_or(u32::MAX))
            .map_err(|_| too_big("supply.current_a"))?,
        resistance_martensite_mohm: to_u32(r_m, 1e-3, true)
            .ok_or_else(|| too_big("wire.resistance_per_m"))?,
        resistance_austenite_mohm: to_u32(r_a, 1e-3, true)
            .ok_or_else(|| too_big("wire.resistivity_austenite_uohm_cm"))?,
        heat_capacity_uj_per_k: to_u32(mass * wire.specific_heat_j_kgk, 1e-6, false)
            .ok_or_else(|| too_big("wire.diameter_m"))?,
        conductance_uw_per_k: to_u32(
            crate::physics::thermal::wire_air_conductance(wire, h),
            1e-6,
            false,
        )
        .ok_or_else(|| too_big("wire.convection_w_m2k"))?,
        latent_heat_uj: if transforms {
            to_u32(mass * wire.latent_heat_j_kg, 1e-6, false)
                .ok_or_else(|| too_big("wire.latent_heat_j_kg"))?
        } else {
            0
        },
        // without a phase model the wire never holds martensite: no A_f argument is needed
        // the loaded coil's A_f: the stress shift raises it (see `physics::stress_shift_k`)
        austenite_finish_dc: if transforms {
            to_dc(wire.af_c + crate::physics::stress_shift_k(scene), true)
                .ok_or_else(|| too_big("wire.af_c"))?
        } else {
            i16::MIN
        },
        wire_limit_dc: to_dc(wire_limit, false).ok_or_else(|| too_big("wire.max_temperature_c"))?,
        rated_ambient_dc: to_dc(rated, true)
            .ok_or_else(|| too_big("board.provisioning.rated_ambient_c"))?,
        mesh_coupling_permille: match mesh {
            Some(m) => u16::try_from(to_u32(m.coupling_fraction(), 1e-3, true).unwrap_or(1000))
                .unwrap_or(1000)
                .min(1000),
            None => 0,
        },
        mesh_time_constant_ms: match mesh {
            Some(m) => to_u32(m.time_constant_s() * 1000.0, 1.0, false)
                .ok_or_else(|| too_big("mesh_thermal.time_constant_s"))?
                .max(1),
            None => 0,
        },
        mesh_limit_dc: to_dc(mesh_limit, false).unwrap_or(i16::MAX),
        pwm_hz: u16::try_from(scene.board.pwm_hz.ceil() as u64).unwrap_or(u16::MAX),
        mesh_contact_uw_per_k: match mesh {
            Some(m) => to_u32(m.contact_conductance_w_k, 1e-6, false)
                .ok_or_else(|| too_big("mesh_thermal.contact_conductance_w_k"))?,
            None => 0,
        },
    };
    ThermalModel::new(&p).map_err(|e| explain(e, scene, rated, wire_limit))?;
    Ok(Some(p))
}

fn explain(e: ProvisioningError, scene: &Scene, rated: f64, wire_limit: f64) -> FieldError {
    match e {
        ProvisioningError::TooFast => field(
            "wire.diameter_m",
            "the wire's thermal time constant is below the board's 1 ms tick: it cannot be bounded"
                .into(),
        ),
        ProvisioningError::NoThermalMass => field(
            "wire.diameter_m",
            "the wire has no heat capacity or no conductance to the air".into(),
        ),
        ProvisioningError::WireLimitBelowAmbient => field(
            "board.provisioning.rated_ambient_c",
            format!("the rated ambient {rated} °C is not below the wire limit {wire_limit} °C"),
        ),
        ProvisioningError::MeshLimitBelowAmbient => field(
            "board.provisioning.rated_ambient_c",
            format!("the rated ambient {rated} °C is not below the mesh limit"),
        ),
        ProvisioningError::FinishAboveLimit => field("wire.af_c", {
            let af = scene.wire.as_ref().map_or(f64::NAN, |w| w.af_c);
            let shift = crate::physics::stress_shift_k(scene);
            format!(
                "the austenite finish under the coil's load, {af} °C + {shift:.0} K \
                     (Clausius–Clapeyron shift) = {:.0} °C, is above the wire limit \
                     {wire_limit} °C: the coil cannot finish contracting below it",
                af + shift
            )
        }),
        _ => field("board.provisioning", e.to_string()),
    }
}

/// Checks that `scene`'s hardware can be protected (called when a scene is loaded).
///
/// # Errors
/// The field that makes it unprotectable, and why.
pub fn check(scene: &Scene) -> Result<(), FieldError> {
    provisioning(scene).map(|_| ())
}

/// A provisioning that protects nothing a coil can reach in practice (a 3276.7 °C wire limit,
/// no mesh model): for tests that show what the damage report says when a board's thermal
/// protection is missing.
pub fn unprotected(p: Provisioning) -> Provisioning {
    Provisioning {
        wire_limit_dc: i16::MAX,
        mesh_coupling_permille: 0,
        mesh_contact_uw_per_k: 0,
        mesh_limit_dc: i16::MAX,
        ..p
    }
}
