//! One MOSFET channel's state and heat model: the switching edges, the heat account and the
//! thermal bounds in closed form between edges.

use meshworm_protocol::TripReason;

use crate::config::Config;
use crate::heat::{HeatLaw, heat_after, ms_until_budget};
use crate::thermal::{ThermalLimit, ThermalModel, ThermalState};
use crate::time::Millis;

/// The heat account's parameters (from [`Config`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct HeatModel {
    pub(super) tau_ms: u16,
    pub(super) law: HeatLaw,
}

impl HeatModel {
    pub(super) const fn of(config: &Config) -> HeatModel {
        HeatModel {
            tau_ms: config.heat_time_constant_ms,
            law: config.heat_law,
        }
    }

    /// The account `k` ms after `h0` with the gate applying `duty_permille` throughout.
    pub(super) const fn after(self, h0: u32, duty_permille: u16, k: u32) -> u32 {
        heat_after(h0, self.law.rate_permille(duty_permille), k, self.tau_ms)
    }

    /// The heating rate ∈ [0, 1] of a drive level (the thermal model's `r`).
    pub(super) fn rate(self, duty_permille: u16) -> f64 {
        f64::from(self.law.rate_permille(duty_permille)) / 1000.0
    }

    /// How long the gate may apply `duty_permille` from `h0` (up to `k_max`) before the
    /// account would pass `budget` (see [`ms_until_budget`]).
    pub(super) const fn ms_until(
        self,
        h0: u32,
        duty_permille: u16,
        budget: u32,
        k_max: u32,
    ) -> Option<u32> {
        ms_until_budget(
            h0,
            self.law.rate_permille(duty_permille),
            budget,
            k_max,
            self.tau_ms,
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Owner {
    Off,
    Pulse,
    Gait,
    ClosedLoop,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum EndReason {
    /// The requested duration.
    Normal,
    /// The heat account would pass its budget.
    Heat,
    /// The wire's thermal bound would pass its limit.
    Wire,
    /// The mesh's thermal bound would pass its limit.
    Mesh,
}

impl EndReason {
    pub(super) const fn trip(self) -> Option<TripReason> {
        match self {
            EndReason::Normal => None,
            EndReason::Heat => Some(TripReason::HeatBudget),
            EndReason::Wire => Some(TripReason::WireTemperature),
            EndReason::Mesh => Some(TripReason::MeshTemperature),
        }
    }

    pub(super) const fn of(limit: ThermalLimit) -> EndReason {
        match limit {
            ThermalLimit::Wire => EndReason::Wire,
            ThermalLimit::Mesh => EndReason::Mesh,
        }
    }
}

/// One MOSFET channel's state: 20 bytes.
#[derive(Debug, Clone, Copy)]
pub(super) struct Channel {
    /// Thermal bounds at `edge` (see [`thermal`](crate::thermal)).
    pub(super) thermal: ThermalState,
    /// Heat account (Q16 full-duty ms) at `edge`.
    pub(super) heat: u32,
    /// Time of the last switching edge (on-time start when on, off-time start when off).
    pub(super) edge: Millis,
    /// While on: scheduled on-time from `edge`.
    pub(super) on_ms: u16,
    /// Bits 0‥9: drive level in permille now applied (0 = off); bits 10‥11: owner;
    /// bits 12‥13: why the scheduled end cuts the pulse ([`EndReason`]).
    pub(super) bits: u16,
}

pub(super) const DUTY_MASK: u16 = 0x03FF;
pub(super) const OWNER_SHIFT: u16 = 10;
pub(super) const END_SHIFT: u16 = 12;
pub(super) const END_MASK: u16 = 0b11 << END_SHIFT;
/// Bit 14: an off channel with no cool-down pending (never on since boot, or settled).
pub(super) const RESTED_BIT: u16 = 1 << 14;

impl Channel {
    /// An off channel whose cool-down is long over, with thermal bounds `thermal` now.
    pub(super) const fn off(now: Millis, thermal: ThermalState) -> Channel {
        Channel {
            thermal,
            heat: 0,
            edge: now,
            on_ms: 0,
            bits: RESTED_BIT,
        }
    }

    /// An off channel that may still be hot: its account at `heat`, its thermal bounds at
    /// `thermal`, its off-time starting now.
    pub(super) const fn warm(now: Millis, heat: u32, thermal: ThermalState) -> Channel {
        Channel {
            thermal,
            heat,
            edge: now,
            on_ms: 0,
            bits: 0,
        }
    }

    pub(super) const fn duty(&self) -> u16 {
        self.bits & DUTY_MASK
    }

    pub(super) const fn is_on(&self) -> bool {
        self.duty() != 0
    }

    /// Off with no cool-down pending.
    pub(super) const fn rested(&self) -> bool {
        self.bits & RESTED_BIT != 0
    }

    pub(super) const fn owner(&self) -> Owner {
        match (self.bits >> OWNER_SHIFT) & 0b11 {
            1 => Owner::Pulse,
            2 => Owner::Gait,
            3 => Owner::ClosedLoop,
            _ => Owner::Off,
        }
    }

    pub(super) const fn end_reason(&self) -> EndReason {
        match (self.bits & END_MASK) >> END_SHIFT {
            1 => EndReason::Heat,
            2 => EndReason::Wire,
            3 => EndReason::Mesh,
            _ => EndReason::Normal,
        }
    }

    /// Scheduled switch-off while on.
    pub(super) const fn end(&self) -> Millis {
        self.edge.wrapping_add(self.on_ms as u32)
    }

    /// The heat account at `now` (closed form from the last edge).
    pub(super) const fn heat_at(&self, now: Millis, model: HeatModel) -> u32 {
        model.after(self.heat, self.duty(), now.since(self.edge))
    }

    /// The thermal bounds at `now` (closed form from the last edge); a board without a valid
    /// thermal model keeps them where they are (it never switches on).
    pub(super) fn thermal_at(
        &self,
        now: Millis,
        model: HeatModel,
        thermal: Option<&ThermalModel>,
    ) -> ThermalState {
        match thermal {
            Some(t) => t.evolve(self.thermal, model.rate(self.duty()), now.since(self.edge)),
            None => self.thermal,
        }
    }

    /// Switching edge to off at `now`.
    pub(super) fn set_off(
        &mut self,
        now: Millis,
        model: HeatModel,
        thermal: Option<&ThermalModel>,
    ) {
        self.thermal = self.thermal_at(now, model, thermal);
        self.heat = self.heat_at(now, model);
        self.edge = now;
        self.on_ms = 0;
        self.bits = 0;
    }

    /// Switching edge to on at `now`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn set_on(
        &mut self,
        now: Millis,
        model: HeatModel,
        thermal: Option<&ThermalModel>,
        permille: u16,
        on_ms: u32,
        end: EndReason,
        owner: Owner,
    ) {
        self.thermal = self.thermal_at(now, model, thermal);
        self.heat = self.heat_at(now, model);
        self.edge = now;
        self.set_end(on_ms, end);
        let owner = match owner {
            Owner::Off => 0,
            Owner::Pulse => 1,
            Owner::Gait => 2,
            Owner::ClosedLoop => 3,
        };
        self.bits =
            (self.bits & END_MASK) | (owner << OWNER_SHIFT) | (permille.min(1000) & DUTY_MASK);
    }

    /// Reschedules the end of the running pulse, `on_ms` after its start.
    pub(super) fn set_end(&mut self, on_ms: u32, end: EndReason) {
        self.on_ms = u16::try_from(on_ms).unwrap_or(u16::MAX);
        let code = match end {
            EndReason::Normal => 0,
            EndReason::Heat => 1,
            EndReason::Wire => 2,
            EndReason::Mesh => 3,
        };
        self.bits = (self.bits & !END_MASK) | (code << END_SHIFT);
    }
}
