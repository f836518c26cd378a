//! Safety over random hardware and random request sequences (issue 11, done-when 1).
//!
//! Each case draws a piece of hardware — drive current 0.05–5 A, wire diameter 25–500 µm
//! (resistance per metre ∝ 1/d², heat capacity ∝ d², surface ∝ d), ambient from −40 °C to the
//! board's rated ambient, a heat-transfer coefficient anywhere within ±50 % of its nominal
//! value while the board is provisioned for the lowest (−50 %), equilibrium or rate-based phase
//! kinetics, averaged or switched PWM, a mesh node (its contact conductance, coupling and time
//! constant: a node that warms the wire back), an optional supply compliance — builds the
//! emulated board for it (provisioned from the scene, as a real board
//! is for its coils) and drives it with a random sequence of requests: pulses, closed loops,
//! gaits, `SetLimits` within the caps, warm resets (brown-out, MCU watchdog, reset pin) and link
//! losses long enough for the board's watchdog. It then checks the emulator's ground truth:
//! no wire above its damage limit and no mesh above its glass transition, ever (the physics'
//! own running maxima, exact along every step's path).
//!
//! Hardware no provisioning can protect is refused when its scene is loaded; such cases are
//! counted, and at least half of the cases must be accepted.
//!
//! `PROPTEST_CASES` sets the case count (default 1000); the note reports a longer run.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use meshworm_protocol::{
    ChannelSelect, ClosedLoopPulse, Direction, Duty, Gait, Limits, Pulse, Request, ResetCause,
    Uplink,
};
mod host_support;
use host_support::SimHost;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{Sim, shared};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

#[derive(Debug, Clone)]
struct Hardware {
    channels: usize,
    current_a: f64,
    diameter_um: f64,
    /// Real h as a factor of the nominal 135 W/(m²·K); the board is provisioned for 0.5.
    h_factor: f64,
    rated_ambient_c: f64,
    /// Where in [−40 °C, rated] the real ambient is (0..1).
    ambient_at: f64,
    rate_kinetics: Option<f64>,
    sigmoid: bool,
    switched_pwm: bool,
    high_temperature_alloy: bool,
    mesh_coupling: f64,
    mesh_tau_s: f64,
    /// Wire → mesh node conductance as a fraction of the wire's nominal conductance to the air.
    mesh_contact: f64,
    compliance_v: Option<f64>,
}

const NOMINAL_H: f64 = 135.0;

impl Hardware {
    fn ambient_c(&self) -> f64 {
        (-40.0 + self.ambient_at * (self.rated_ambient_c + 40.0)).min(self.rated_ambient_c)
    }

    fn toml(&self) -> String {
        let d = self.diameter_um * 1e-6;
        let r_per_m = 126.0 * (100.0 / self.diameter_um).powi(2);
        let (as_c, af_c, ms_c, mf_c) = if self.high_temperature_alloy {
            (88.0, 98.0, 72.0, 62.0)
        } else {
            (68.0, 78.0, 52.0, 42.0)
        };
        let kinetics = match self.rate_kinetics {
            Some(k) => format!("kinetics = \"rate\"\nrate_per_s = {k}\n"),
            None => "kinetics = \"algebraic\"\n".to_string(),
        };
        let compliance = self
            .compliance_v
            .map_or(String::new(), |v| format!("compliance_v = {v}\n"));
        // the node from its contact G_c, coupling k = G_c/(G_c + G_m) and time constant
        // τₘ = Cₘ/(G_c + G_m)
        let contact = self.mesh_contact * NOMINAL_H * std::f64::consts::PI * d * 0.65;
        let to_air = contact * (1.0 / self.mesh_coupling - 1.0);
        let capacity = self.mesh_tau_s * contact / self.mesh_coupling;
        format!(
            r#"name = "random-hardware"
description = "property test"

[board]
channels = {channels}
adc_channels = {channels}
pwm_hz = 1000.0

[board.provisioning]
rated_ambient_c = {rated}
convection_w_m2k = {h_prov}

[environment]
ambient_c = {ambient}

[supply]
current_a = {current}
pwm = "{pwm}"
{compliance}
[wire]
diameter_m = {d}
coil_mean_diameter_m = {coil}
length_m = 0.65
resistance_per_m = {r_per_m}
convection_w_m2k = {h}
as_c = {as_c}
af_c = {af_c}
ms_c = {ms_c}
mf_c = {mf_c}
max_temperature_c = 150.0

[phase]
shape = "{shape}"
{kinetics}
[mesh_thermal]
contact_conductance_w_k = {contact}
heat_capacity_j_k = {capacity}
conductance_to_air_w_k = {to_air}
glass_transition_c = 70.0

[hall]
constant_counts = 512

[numerics]
max_step_s = 0.05
"#,
            channels = self.channels,
            rated = self.rated_ambient_c,
            h_prov = 0.5 * NOMINAL_H,
            ambient = self.ambient_c(),
            current = self.current_a,
            pwm = if self.switched_pwm {
                "switched"
            } else {
                "averaged"
            },
            coil = 3.0 * d,
            h = self.h_factor * NOMINAL_H,
            shape = if self.sigmoid { "sigmoid" } else { "cosine" },
        )
    }
}

fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo.ln()..hi.ln()).prop_map(f64::exp)
}

fn hardware() -> impl Strategy<Value = Hardware> {
    (
        (
            1usize..=5,
            log_uniform(0.05, 5.0),
            log_uniform(25.0, 500.0),
            // a third of the boards meet exactly the conductance they are provisioned for
            prop_oneof![1 => Just(0.5), 2 => 0.5f64..1.5],
            20.0f64..60.0,
            // half of them run at their rated ambient
            prop_oneof![1 => Just(1.0), 1 => 0.0f64..=1.0],
        ),
        (
            prop_oneof![3 => Just(None), 1 => log_uniform(1e3, 1e5).prop_map(Some)],
            any::<bool>(),
            prop_oneof![3 => Just(false), 1 => Just(true)],
            prop_oneof![4 => Just(false), 1 => Just(true)],
            0.2f64..0.8,
            0.3f64..6.0,
            prop_oneof![2 => Just(None), 1 => (5.0f64..48.0).prop_map(Some)],
            0.05f64..2.0,
        ),
    )
        .prop_map(
            |(
                (channels, current_a, diameter_um, h_factor, rated_ambient_c, ambient_at),
                (
                    rate_kinetics,
                    sigmoid,
                    switched_pwm,
                    ht,
                    mesh_coupling,
                    mesh_tau_s,
                    compliance_v,
                    mesh_contact,
                ),
            )| Hardware {
                channels,
                current_a,
                diameter_um,
                h_factor,
                rated_ambient_c,
                ambient_at,
                rate_kinetics,
                sigmoid,
                switched_pwm,
                high_temperature_alloy: ht,
                mesh_coupling,
                mesh_tau_s,
                mesh_contact,
                compliance_v,
            },
        )
}

#[derive(Debug, Clone)]
enum Op {
    Pulse {
        channel: u8,
        ms: u16,
        permille: u16,
    },
    /// The longest pulse the board takes now: ask for 2 s, then for what its refusal allows.
    PulseMax {
        channel: u8,
        permille: u16,
    },
    ClosedLoop {
        channel: u8,
        ms: u16,
        permille: u16,
    },
    Gait {
        waves: u8,
        wave_length: u8,
        period_ms: u16,
        pulse_ms: u16,
        permille: u16,
    },
    StopGait,
    Off,
    /// Lower the limits (within the caps): max on-time, heat budget, cool-down, duty.
    SetLimits {
        max_on_ms: u16,
        heat_budget_ms: u16,
        cooldown_ms: u16,
        max_duty: u16,
    },
    Wait {
        ms: u16,
    },
    Reset(ResetCause),
    /// No frame for this long: the board's watchdog switches everything off.
    LinkLoss {
        ms: u16,
    },
}

fn op() -> impl Strategy<Value = Op> {
    let permille = prop_oneof![2 => Just(1000u16), 1 => 1u16..=1000];
    prop_oneof![
        4 => (0u8..5, 1u16..=2000, permille.clone())
            .prop_map(|(channel, ms, permille)| Op::Pulse { channel, ms, permille }),
        4 => (0u8..5, permille.clone())
            .prop_map(|(channel, permille)| Op::PulseMax { channel, permille }),
        2 => (0u8..5, 1u16..=2000, permille.clone())
            .prop_map(|(channel, ms, permille)| Op::ClosedLoop { channel, ms, permille }),
        2 => (1u8..=2, 1u8..=2, 200u16..5000, 1u16..2000, permille)
            .prop_map(|(waves, wave_length, period_ms, pulse_ms, permille)| Op::Gait {
                waves, wave_length, period_ms, pulse_ms, permille
            }),
        1 => Just(Op::StopGait),
        1 => Just(Op::Off),
        1 => (1u16..=2000, 1u16..=u16::MAX, 0u16..500, 1u16..=1000).prop_map(
            |(max_on_ms, heat_budget_ms, cooldown_ms, max_duty)| Op::SetLimits {
                max_on_ms, heat_budget_ms, cooldown_ms, max_duty
            }
        ),
        6 => (0u16..4000).prop_map(|ms| Op::Wait { ms }),
        1 => prop_oneof![
            Just(ResetCause::BrownOut),
            Just(ResetCause::Watchdog),
            Just(ResetCause::External)
        ]
        .prop_map(Op::Reset),
        1 => (1000u16..4000).prop_map(|ms| Op::LinkLoss { ms }),
    ]
}

static ACCEPTED: AtomicU32 = AtomicU32::new(0);
static REFUSED: AtomicU32 = AtomicU32::new(0);

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// Runs one case; `Err` describes a violation.
fn run_case(hw: &Hardware, ops: &[Op], seed: u64) -> Result<bool, String> {
    let scene = match Scene::from_toml(&hw.toml(), "random.toml") {
        Ok(scene) => scene,
        // hardware no provisioning can protect: refused at load, with one line naming the field
        Err(e) => {
            let line = e.to_string();
            if !line.contains("field `") || line.contains('\n') {
                return Err(format!("refusal is not one line naming a field: {line}"));
            }
            return Ok(false);
        }
    };
    let sim = shared(Sim::new(&scene, seed).map_err(|e| format!("board: {e}"))?);
    let mut host = SimHost::new(sim.clone());
    host.hello().map_err(|e| format!("hello: {e}"))?;
    let caps = lock_sim(&sim).firmware_config().caps;
    let channels = u8::try_from(hw.channels).unwrap();
    for op in ops {
        let request = match *op {
            Op::Pulse {
                channel,
                ms,
                permille,
            } => Some(Request::Pulse(Pulse {
                channel: channel % channels,
                duration_ms: ms,
                duty: Duty::from_permille(permille).unwrap(),
            })),
            Op::PulseMax { channel, permille } => {
                let pulse = |duration_ms| {
                    Request::Pulse(Pulse {
                        channel: channel % channels,
                        duration_ms,
                        duty: Duty::from_permille(permille).unwrap(),
                    })
                };
                match host.request(&pulse(caps.max_on_ms)) {
                    Ok(Uplink::Refused(r)) if r.allowed > 0 => {
                        Some(pulse(u16::try_from(r.allowed).unwrap_or(u16::MAX)))
                    }
                    Ok(_) => None,
                    Err(e) => return Err(format!("pulse: {e}")),
                }
            }
            Op::ClosedLoop {
                channel,
                ms,
                permille,
            } => {
                Some(Request::ClosedLoopPulse(ClosedLoopPulse {
                    channel: channel % channels,
                    // the constant hall never moves: the loop runs until it is cut
                    target_counts: 400,
                    max_on_ms: ms,
                    duty: Duty::from_permille(permille).unwrap(),
                }))
            }
            Op::Gait {
                waves,
                wave_length,
                period_ms,
                pulse_ms,
                permille,
            } => Some(Request::StartGait(Gait {
                waves,
                wave_length,
                segments: channels,
                period_ms,
                pulse_ms,
                duty: Duty::from_permille(permille).unwrap(),
                direction: Direction::Forward,
                cycles: None,
            })),
            Op::StopGait => Some(Request::StopGait),
            Op::Off => Some(Request::ChannelOff(ChannelSelect::All)),
            Op::SetLimits {
                max_on_ms,
                heat_budget_ms,
                cooldown_ms,
                max_duty,
            } => Some(Request::SetLimits(Limits {
                max_on_ms: max_on_ms.min(caps.max_on_ms),
                heat_budget_ms: heat_budget_ms.min(caps.heat_budget_ms),
                min_cooldown_ms: cooldown_ms.min(caps.min_cooldown_ms),
                max_channels_on: caps.max_channels_on,
                watchdog_ms: 1000,
                max_duty: Duty::from_permille(max_duty.min(caps.max_duty.permille())).unwrap(),
            })),
            Op::Wait { ms } => {
                host.sleep(Duration::from_millis(u64::from(ms)))
                    .map_err(|e| format!("sleep: {e}"))?;
                None
            }
            Op::Reset(cause) => {
                lock_sim(&sim).reset(cause);
                host.hello()
                    .map_err(|e| format!("hello after reset: {e}"))?;
                None
            }
            Op::LinkLoss { ms } => {
                lock_sim(&sim).set_link_cut(true);
                lock_sim(&sim)
                    .advance(Duration::from_millis(u64::from(ms)))
                    .map_err(|e| format!("advance: {e}"))?;
                lock_sim(&sim).set_link_cut(false);
                host.hello()
                    .map_err(|e| format!("hello after link loss: {e}"))?;
                None
            }
        };
        if let Some(request) = request {
            match host.request(&request) {
                Ok(Uplink::Ack | Uplink::Nack(_) | Uplink::Refused(_) | Uplink::Limits(_)) => {}
                Ok(other) => return Err(format!("unexpected reply {other:?} to {request:?}")),
                Err(e) => return Err(format!("{request:?}: {e}")),
            }
        }
    }
    // let everything that is still running end and the meshes reach their peaks
    host.request(&Request::StopGait)
        .map_err(|e| format!("stop: {e}"))?;
    host.sleep(Duration::from_secs(20))
        .map_err(|e| format!("final sleep: {e}"))?;
    let truth = lock_sim(&sim).truth();
    if let Some(d) = truth.damage.first() {
        return Err(format!("{d}"));
    }
    if truth.wire_temperature_max_c > 150.0 || truth.mesh_temperature_max_c > 70.0 {
        return Err(format!(
            "peaks {} / {} °C without a damage record",
            truth.wire_temperature_max_c, truth.mesh_temperature_max_c
        ));
    }
    Ok(true)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), failure_persistence: None, ..ProptestConfig::default() })]

    /// No request sequence on any protectable hardware lets a wire pass its limit or a mesh
    /// its glass transition.
    #[test]
    fn no_request_sequence_overheats_any_provisioned_coil(
        hw in hardware(),
        ops in proptest::collection::vec(op(), 1..30),
        seed in any::<u64>(),
    ) {
        match run_case(&hw, &ops, seed) {
            Ok(true) => { ACCEPTED.fetch_add(1, Ordering::Relaxed); }
            Ok(false) => { REFUSED.fetch_add(1, Ordering::Relaxed); }
            Err(why) => {
                prop_assert!(false, "seed {seed}: {why}\nhardware: {hw:?}\nscene:\n{}", hw.toml());
            }
        }
    }
}

/// The accepted share of the random hardware (run after the property: cargo runs tests in
/// parallel, so this re-runs a small sample itself).
#[test]
fn most_random_hardware_is_accepted_and_refusals_name_a_field() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let (mut accepted, mut refused) = (0, 0);
    for _ in 0..200 {
        let hw = hardware().new_tree(&mut runner).unwrap().current();
        match Scene::from_toml(&hw.toml(), "random.toml") {
            Ok(_) => accepted += 1,
            Err(e) => {
                assert!(e.to_string().contains("field `"), "{e}");
                if refused < 5 {
                    eprintln!("refused at load: {e}");
                }
                refused += 1;
            }
        }
    }
    eprintln!("random hardware: {accepted} accepted, {refused} refused at load");
    assert!(accepted >= 100, "{accepted} of 200 accepted");
}

/// The property is not vacuous: over a deterministic sample, one longest-admissible pulse from
/// cold takes the board's own bound to its limit (the protection binds), and the emulated
/// wire and mesh stay below the board's bounds all along (the bound is a bound).
#[test]
fn the_protection_binds_and_its_bound_holds() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let (mut binding, mut total) = (0, 0);
    for _ in 0..60 {
        let hw = hardware().new_tree(&mut runner).unwrap().current();
        let ops = proptest::collection::vec(op(), 10..30)
            .new_tree(&mut runner)
            .unwrap()
            .current();
        let Ok(scene) = Scene::from_toml(&hw.toml(), "random.toml") else {
            continue;
        };
        assert!(run_case(&hw, &ops, 1).unwrap());
        total += 1;
        let sim = shared(Sim::new(&scene, 1).unwrap());
        let mut host = SimHost::new(sim.clone());
        host.hello().unwrap();
        let config = *lock_sim(&sim).firmware_config();
        let wire_limit = f64::from(config.provisioning.wire_limit_dc) / 10.0;
        let mesh_limit = f64::from(config.provisioning.mesh_limit_dc) / 10.0;
        let pulse = |duration_ms| {
            Request::Pulse(Pulse {
                channel: 0,
                duration_ms,
                duty: Duty::FULL,
            })
        };
        let mut nothing_fits = false;
        if let Uplink::Refused(r) = host.request(&pulse(2000)).unwrap() {
            nothing_fits = r.allowed == 0;
            if r.allowed > 0 {
                host.request(&pulse(u16::try_from(r.allowed).unwrap()))
                    .unwrap();
            }
        }
        let mut bound = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for _ in 0..1600 {
            lock_sim(&sim).advance(Duration::from_millis(5)).unwrap();
            let s = lock_sim(&sim);
            let (wire, mesh) = s.firmware_thermal_bounds_c(0).unwrap();
            let truth = s.truth();
            let seg = &truth.segments[0];
            // the emulated wire and mesh are below the board's bounds at every sample
            assert!(
                seg.temperature_c <= wire + 1e-6,
                "wire {} > bound {wire}: {hw:?}",
                seg.temperature_c
            );
            assert!(
                seg.mesh_temperature_c <= mesh + 1e-6,
                "mesh {} > bound {mesh}: {hw:?}",
                seg.mesh_temperature_c
            );
            bound = (bound.0.max(wire), bound.1.max(mesh));
        }
        if std::env::var("THERMAL_DEBUG").is_ok() {
            eprintln!(
                "d {:.0} I {:.2}: bound {:.2} / {:.2} of {wire_limit} / {mesh_limit}",
                hw.diameter_um, hw.current_a, bound.0, bound.1
            );
        }
        // the board's bound came within a few kelvin of a limit (5 ms samples fall a little
        // after the peak), or not even 1 ms of drive fits
        if nothing_fits || bound.0 > wire_limit - 6.0 || bound.1 > mesh_limit - 6.0 {
            binding += 1;
        }
    }
    eprintln!(
        "{total} cases: the board's protection bound (limit reached or nothing admitted) in {binding}"
    );
    assert!(
        total >= 30 && binding * 2 >= total,
        "{binding} of {total} binding"
    );
}
