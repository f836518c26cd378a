//! The emulated peripherals: MOSFET gates (PWM), the hall-sensor ADC, and what the board
//! observes of them (gate history and statistics, recordings, the camera, ground truth).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use meshworm_firmware::{HallAdc, Millis};
use meshworm_protocol::{Counters, ResetCause};

use super::{Core, PWM_TOP, Sim, lock};
use crate::camera::{Camera, CameraFrame, CameraSpec, MAX_QUEUED_FRAMES};
use crate::clock::firmware_millis;
use crate::physics::{Truth, World};

/// An emulated MOSFET gate driven by a PWM output: the board reads its duty after each firmware
/// call.
///
/// ```
/// use embedded_hal::pwm::SetDutyCycle;
/// use meshworm_sim::board::{Gate, PWM_TOP};
/// let mut gate = Gate::default();
/// gate.set_duty_cycle_fraction(1, 2).unwrap();
/// assert_eq!(gate.duty(), PWM_TOP / 2);
/// assert_eq!(gate.fraction(), 0.5);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Gate {
    duty: u16,
}

impl Gate {
    /// The duty now, in counts of [`PWM_TOP`].
    pub fn duty(&self) -> u16 {
        self.duty
    }

    /// The duty now as a fraction in [0, 1].
    pub fn fraction(&self) -> f64 {
        f64::from(self.duty.min(PWM_TOP)) / f64::from(PWM_TOP)
    }
}

impl embedded_hal::pwm::ErrorType for Gate {
    type Error = core::convert::Infallible;
}

impl embedded_hal::pwm::SetDutyCycle for Gate {
    fn max_duty_cycle(&self) -> u16 {
        PWM_TOP
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        self.duty = duty.min(PWM_TOP);
        Ok(())
    }
}

/// Why an emulated ADC read failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AdcError {
    /// The channel is not wired on this board.
    #[error("ADC channel {channel} is not wired (board has {channels})")]
    NoSuchChannel {
        /// Channel asked for.
        channel: u8,
        /// Channels wired.
        channels: usize,
    },
}

/// The emulated 10-bit hall-sensor ADC: each read samples the world at that instant.
#[derive(Debug, Clone)]
pub struct Adc {
    pub(super) world: Arc<Mutex<World>>,
    pub(super) channels: usize,
}

impl HallAdc for Adc {
    type Error = AdcError;

    fn read(&mut self, channel: u8) -> Result<u16, Self::Error> {
        if usize::from(channel) >= self.channels {
            return Err(AdcError::NoSuchChannel {
                channel,
                channels: self.channels,
            });
        }
        Ok(lock(&self.world).hall_counts(usize::from(channel)))
    }
}

/// One gate switching edge, for the gate history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateEdge {
    /// When (virtual time since power-on).
    pub time: Duration,
    /// Which channel.
    pub channel: usize,
    /// The duty from then on, in [0, 1].
    pub duty: f64,
}

/// Statistics of the gate history, for interlock tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GateStats {
    /// Longest single on-time observed per channel (a channel still on counts up to now).
    pub max_on: Vec<Duration>,
    /// Most channels on at the same time.
    pub max_channels_on: usize,
    /// On-edges per channel.
    pub pulses: Vec<u32>,
    /// ∫ duty dt per channel: full-duty-equivalent on-time (mean power ∝ duty under PWM).
    pub full_duty_equivalent: Vec<Duration>,
}

/// One recorder sample.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The ground truth at the sample instant.
    pub truth: Truth,
    /// The gate duties at the sample instant.
    pub duties: Vec<f64>,
}

/// Ground truth sampled at a fixed virtual-time interval, plus peaks seen at the samples.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Sampling interval.
    pub interval: Duration,
    /// The samples, in time order (the first at the instant recording started).
    pub samples: Vec<Sample>,
    /// Hottest coil temperature seen at any sample (°C).
    pub peak_coil_temperature_c: f64,
    /// Hottest mesh contact temperature seen at any sample (°C).
    pub peak_mesh_temperature_c: f64,
}

impl Sim {
    /// Ground truth now: per-segment temperature, phase, radius, length, position; energy drawn.
    pub fn truth(&self) -> Truth {
        lock(&self.world).truth()
    }

    /// Electrical energy drawn from the supply since power-on (J), from the ground truth.
    pub fn energy_j(&self) -> f64 {
        lock(&self.world).truth().energy_j
    }

    /// Runs `f` on the physics world (for ground-truth queries beyond [`Sim::truth`]). Do not
    /// advance the world from here: the board owns its time.
    pub fn with_world<R>(&self, f: impl FnOnce(&World) -> R) -> R {
        f(&lock(&self.world))
    }

    /// The firmware's counters (the same ones `GetCounters` reports), read through the sim API.
    pub fn firmware_counters(&self) -> Counters {
        self.core.counters()
    }

    /// The firmware's own bounds on `channel`'s wire and mesh temperatures now (°C at its rated
    /// ambient; see `meshworm_firmware::thermal`), read through the sim API, for comparing the
    /// board's estimate with the ground truth.
    pub fn firmware_thermal_bounds_c(&self, channel: u8) -> Option<(f64, f64)> {
        self.core
            .thermal_bounds_c(channel, Millis(firmware_millis(self.now.tick_floor())))
    }

    /// The emulated MOSFET gate duties now, one per wired channel, each in [0, 1].
    pub fn gate_duties(&self) -> Vec<f64> {
        self.duties.clone()
    }

    /// The gate duties now, without allocating.
    pub fn gate_duties_slice(&self) -> &[f64] {
        &self.duties
    }

    /// Statistics of every gate edge since power-on (longest on-time per channel, most channels
    /// on at once, pulses, full-duty-equivalent on-time); a channel still on counts up to now.
    pub fn gate_stats(&self) -> GateStats {
        let mut stats = self.stats.clone();
        for (ch, since) in self.on_since.iter().enumerate() {
            if let Some(start) = since {
                let on = Duration::from_nanos(self.now.ns().saturating_sub(*start));
                if on > stats.max_on[ch] {
                    stats.max_on[ch] = on;
                }
            }
        }
        stats
    }

    /// Starts keeping every gate edge from now on (see [`Sim::gate_history`]).
    pub fn record_gate_history(&mut self) {
        if self.history.is_none() {
            self.history = Some(Vec::new());
        }
    }

    /// The gate edges recorded since [`Sim::record_gate_history`] (empty if not enabled).
    pub fn gate_history(&self) -> &[GateEdge] {
        self.history.as_deref().unwrap_or(&[])
    }

    /// Starts sampling the truth every `interval` of virtual time (the first sample now),
    /// replacing any earlier recording. A zero interval stops recording.
    pub fn start_recording(&mut self, interval: Duration) {
        if interval.is_zero() {
            self.recording = None;
            self.next_sample = None;
            return;
        }
        self.recording = Some(Recording {
            interval,
            samples: Vec::new(),
            peak_coil_temperature_c: f64::NEG_INFINITY,
            peak_mesh_temperature_c: f64::NEG_INFINITY,
        });
        self.next_sample = Some(self.now);
        self.take_sample();
    }

    /// The recording so far, if recording.
    pub fn recording(&self) -> Option<&Recording> {
        self.recording.as_ref()
    }

    /// Stops recording and hands the recording over.
    pub fn take_recording(&mut self) -> Option<Recording> {
        self.next_sample = None;
        self.recording.take()
    }

    pub(super) fn take_sample(&mut self) {
        let truth = self.truth();
        let duties = self.duties.clone();
        if let Some(rec) = self.recording.as_mut() {
            for seg in &truth.segments {
                rec.peak_coil_temperature_c = rec.peak_coil_temperature_c.max(seg.temperature_c);
            }
            rec.peak_mesh_temperature_c = rec
                .peak_mesh_temperature_c
                .max(truth.mesh_temperature_max_c);
            rec.samples.push(Sample { truth, duties });
            self.next_sample = Some(self.now.saturating_add(rec.interval));
        }
    }

    /// Films the body with an emulated camera from now on (see [`crate::camera`]): a frame at
    /// every frame instant of virtual time, queued for [`Sim::take_camera_frames`]. Replaces
    /// any camera attached before. The camera's noise has its own stream of the board's seed.
    pub fn attach_camera(&mut self, spec: CameraSpec) {
        self.camera = Some(Camera::new(spec, self.seed, self.now()));
        self.take_camera_frame();
    }

    /// The camera attached, if any.
    pub fn camera(&self) -> Option<&CameraSpec> {
        self.camera.as_ref().map(Camera::spec)
    }

    /// Takes the camera frames queued so far, oldest first.
    pub fn take_camera_frames(&mut self) -> Vec<CameraFrame> {
        self.camera_frames.drain(..).collect()
    }

    /// Camera frames dropped because more than [`MAX_QUEUED_FRAMES`] waited to be taken.
    pub fn camera_frames_dropped(&self) -> u64 {
        self.camera_dropped
    }

    pub(super) fn take_camera_frame(&mut self) {
        let due = self
            .camera
            .as_ref()
            .is_some_and(|c| c.next_time() <= self.now());
        if !due {
            return;
        }
        let truth = self.truth();
        if let Some(camera) = self.camera.as_mut() {
            while camera.next_time() <= self.now.as_duration() {
                if self.camera_frames.len() >= MAX_QUEUED_FRAMES {
                    self.camera_frames.pop_front();
                    self.camera_dropped += 1;
                }
                self.camera_frames.push_back(camera.capture(&truth));
            }
        }
    }

    /// Emulated reset (brown-out, watchdog, reset pin): the firmware restarts from scratch — all
    /// gates off at this instant, `Booted{cause}` queued — while the physics keeps going.
    pub fn reset(&mut self, cause: ResetCause) {
        let adc = Adc {
            world: Arc::clone(&self.world),
            channels: self.scene.board.adc_channels,
        };
        let tick = self.now.tick_floor();
        // The scene was validated when the board was built, so this cannot fail; keep the old
        // firmware if it somehow does.
        if let Ok(core) = Core::new(
            &self.scene,
            self.config,
            adc,
            Millis(firmware_millis(tick)),
            cause,
        ) {
            self.core = core;
            self.resets += 1;
            self.read_gates(self.now.ns());
            // The restarted firmware first runs at the next whole tick (or this one, if it is
            // a whole tick), where its Booted event goes out.
            self.last_tick = if self.now.is_tick() {
                tick.saturating_sub(1)
            } else {
                tick
            };
            self.tx_backlog = true;
        }
    }

    /// How many times the board was reset through [`Sim::reset`].
    pub fn resets(&self) -> u32 {
        self.resets
    }
}
