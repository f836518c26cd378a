//! The emulated camera: marker positions along the body at a fixed frame rate, with
//! pixel-sized noise from the seed — the track a camera gives a real bench (the paper filmed
//! its robot at 15 fps with markers between the segments).
//!
//! The board sees only its hall sensors (radius); lengths and body position come from outside
//! the board. The emulator produces the same kind of track from its ground truth, through this
//! crate's Rust API, never through the board protocol: [`crate::Sim::attach_camera`] makes the
//! board take a [`CameraFrame`] at every frame instant of virtual time (the board stops there,
//! as at any other event), and [`crate::Sim::take_camera_frames`] hands them out.
//!
//! **Markers** sit at the segment boundaries: marker 0 at the head end of segment 0, marker
//! `k` (1 ≤ k ≤ n) at the tail end of segment `k − 1`; positions are along the body's axis
//! (x forward, m), as the ground model reports them ([`markers`]).
//!
//! **Noise**: each coordinate gets Gaussian noise of `noise_px` pixels and is then rounded to
//! the pixel grid (`pixel_m`), like a marker tracker with sub-pixel noise on a sensor. The
//! noise comes from its own ChaCha8 stream of the board's seed ([`CAMERA_STREAM`]), so the hall
//! sensors' noise is the same with or without a camera.
//!
//! **Track file** ([`TrackWriter`]): the CSV format `meshworm-bench import-track` reads
//! (documented in `docs/recording.md`):
//!
//! ```text
//! # meshworm marker track v1
//! # clock: board
//! # source: meshworm-sim emulated camera
//! # fps: 15
//! # pixel_mm: 0.125
//! # noise_px: 0.5
//! # sigma_mm: 0.0722
//! t_s,m0_mm,m1_mm
//! 0.000000,0.0000,-40.0000
//! ```
//!
//! ```
//! use meshworm_sim::camera::{CameraSpec, markers};
//! use meshworm_sim::{scene::Scene, Sim};
//! let mut sim = Sim::new(&Scene::builtin("paper")?, 3)?;
//! sim.attach_camera(CameraSpec::default());
//! sim.advance(std::time::Duration::from_millis(190))?;
//! let frames = sim.take_camera_frames();
//! assert_eq!(frames.len(), 3); // t = 0, 66.7 and 133.3 ms
//! assert_eq!(frames[0].markers_m.len(), 6); // 5 segments → 6 markers
//! let truth = markers(&sim.truth());
//! assert!((frames[2].markers_m[5] - truth[5]).abs() < 1e-3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::io::Write;
use std::time::Duration;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::physics::Truth;

/// The ChaCha8 stream of the board's seed that the camera's noise is drawn from.
pub const CAMERA_STREAM: u64 = 0xCA;

/// Most frames the board keeps for [`crate::Sim::take_camera_frames`]; older ones are dropped
/// (and counted: [`crate::Sim::camera_frames_dropped`]) if nobody takes them.
pub const MAX_QUEUED_FRAMES: usize = 16_384;

/// How the camera films.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraSpec {
    /// Frames per second (the paper's camera: 15).
    pub fps: f64,
    /// Size of one pixel on the body's plane (m).
    pub pixel_m: f64,
    /// Gaussian noise of each marker coordinate, in pixels (before rounding to the grid).
    pub noise_px: f64,
}

impl Default for CameraSpec {
    /// 15 fps, 0.125 mm pixels (a 1920-pixel frame over 240 mm), 0.5 px noise.
    fn default() -> Self {
        CameraSpec {
            fps: 15.0,
            pixel_m: 0.125e-3,
            noise_px: 0.5,
        }
    }
}

impl CameraSpec {
    /// Whether the numbers make a camera (finite, fps and pixel > 0, noise ≥ 0).
    pub fn is_valid(&self) -> bool {
        self.fps.is_finite()
            && self.fps > 0.0
            && self.pixel_m.is_finite()
            && self.pixel_m > 0.0
            && self.noise_px.is_finite()
            && self.noise_px >= 0.0
    }

    /// Standard deviation of one marker coordinate (m): the noise and the pixel grid's
    /// rounding (uniform over one pixel: 1/√12 px) together.
    pub fn sigma_m(&self) -> f64 {
        self.pixel_m * (self.noise_px * self.noise_px + 1.0 / 12.0).sqrt()
    }

    /// Virtual time of frame `index` (frame 0 at power-on).
    pub fn frame_time(&self, index: u64) -> Duration {
        Duration::from_nanos((index as f64 * 1e9 / self.fps).round() as u64)
    }
}

/// One camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    /// Frame number since power-on.
    pub index: u64,
    /// When it was taken (virtual time since power-on = the board's clock).
    pub time: Duration,
    /// Marker positions along the body (m), noisy, on the pixel grid.
    pub markers_m: Vec<f64>,
}

/// Noise-free marker positions (m) from a ground-truth snapshot: the head end of segment 0,
/// then the tail end of every segment (`n + 1` markers for `n` segments; none without
/// mechanics).
///
/// ```
/// let sim = meshworm_sim::Sim::new(&meshworm_sim::scene::Scene::builtin("paper")?, 1)?;
/// let m = meshworm_sim::camera::markers(&sim.truth());
/// assert_eq!(m.len(), 6);
/// assert!(m.windows(2).all(|w| w[0] > w[1])); // head first, x forward
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn markers(truth: &Truth) -> Vec<f64> {
    let Some(first) = truth.segments.first() else {
        return Vec::new();
    };
    if truth.segments.iter().all(|s| s.length_m == 0.0) {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(truth.segments.len() + 1);
    out.push(first.position_m + 0.5 * first.length_m);
    out.extend(
        truth
            .segments
            .iter()
            .map(|s| s.position_m - 0.5 * s.length_m),
    );
    out
}

/// The camera of one board: its schedule and noise stream.
#[derive(Debug, Clone)]
pub struct Camera {
    spec: CameraSpec,
    rng: ChaCha8Rng,
    spare: Option<f64>,
    next_index: u64,
}

impl Camera {
    /// A camera filming from virtual time `from` on (its first frame is the first frame
    /// instant at or after `from`), with noise from `seed`'s [`CAMERA_STREAM`].
    pub fn new(spec: CameraSpec, seed: u64, from: Duration) -> Camera {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(CAMERA_STREAM);
        let mut next_index = (from.as_secs_f64() * spec.fps).floor().max(0.0) as u64;
        while spec.frame_time(next_index) < from {
            next_index += 1;
        }
        Camera {
            spec,
            rng,
            spare: None,
            next_index,
        }
    }

    /// The spec.
    pub fn spec(&self) -> &CameraSpec {
        &self.spec
    }

    /// When the next frame is due.
    pub fn next_time(&self) -> Duration {
        self.spec.frame_time(self.next_index)
    }

    /// Takes the due frame from `truth` and schedules the next.
    pub fn capture(&mut self, truth: &Truth) -> CameraFrame {
        let index = self.next_index;
        self.next_index += 1;
        let px = self.spec.pixel_m;
        let markers_m = markers(truth)
            .into_iter()
            .map(|x| {
                let noisy = x / px + self.spec.noise_px * self.gaussian();
                noisy.round() * px
            })
            .collect();
        CameraFrame {
            index,
            time: self.spec.frame_time(index),
            markers_m,
        }
    }

    /// Standard normal deviate (Box–Muller).
    fn gaussian(&mut self) -> f64 {
        if self.spec.noise_px == 0.0 {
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

/// Writes a marker track CSV (the format above), one frame per line, as frames come.
#[derive(Debug)]
pub struct TrackWriter<W: Write> {
    out: W,
    header_done: bool,
    spec: CameraSpec,
    source: String,
}

impl<W: Write> TrackWriter<W> {
    /// A writer for frames of `spec`; `source` names what filmed (a comment line).
    pub fn new(out: W, spec: CameraSpec, source: impl Into<String>) -> TrackWriter<W> {
        TrackWriter {
            out,
            header_done: false,
            spec,
            source: source.into(),
        }
    }

    /// Writes one frame (the header before the first).
    ///
    /// # Errors
    /// The writer's I/O error.
    pub fn write(&mut self, frame: &CameraFrame) -> std::io::Result<()> {
        if !self.header_done {
            writeln!(self.out, "# meshworm marker track v1")?;
            writeln!(self.out, "# clock: board")?;
            writeln!(self.out, "# source: {}", self.source.replace('\n', " "))?;
            writeln!(self.out, "# fps: {}", self.spec.fps)?;
            writeln!(self.out, "# pixel_mm: {}", self.spec.pixel_m * 1000.0)?;
            writeln!(self.out, "# noise_px: {}", self.spec.noise_px)?;
            writeln!(self.out, "# sigma_mm: {}", self.spec.sigma_m() * 1000.0)?;
            let names: Vec<String> = (0..frame.markers_m.len())
                .map(|k| format!("m{k}_mm"))
                .collect();
            writeln!(self.out, "t_s,{}", names.join(","))?;
            self.header_done = true;
        }
        write!(self.out, "{:.6}", frame.time.as_secs_f64())?;
        for x in &frame.markers_m {
            write!(self.out, ",{:.4}", x * 1000.0)?;
        }
        writeln!(self.out)
    }

    /// Flushes the output.
    ///
    /// # Errors
    /// The writer's I/O error.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::scene::Scene;

    #[test]
    fn frames_are_on_the_grid_and_close_to_the_truth() {
        let sim = crate::Sim::new(&Scene::builtin("paper").unwrap(), 9).unwrap();
        let truth = sim.truth();
        let spec = CameraSpec::default();
        let mut cam = Camera::new(spec, 9, Duration::from_millis(1));
        assert_eq!(cam.next_time(), spec.frame_time(1));
        let exact = markers(&truth);
        let mut sq = 0.0;
        let mut n = 0.0;
        for _ in 0..200 {
            let f = cam.capture(&truth);
            for (x, t) in f.markers_m.iter().zip(&exact) {
                let px = x / spec.pixel_m;
                assert!((px - px.round()).abs() < 1e-6);
                sq += (x - t).powi(2);
                n += 1.0;
            }
        }
        let rms = (sq / n).sqrt();
        assert!(
            (rms / spec.sigma_m() - 1.0).abs() < 0.15,
            "rms {rms} vs sigma {}",
            spec.sigma_m()
        );
        // the same seed gives the same frames
        let mut again = Camera::new(spec, 9, Duration::from_millis(1));
        let mut cam = Camera::new(spec, 9, Duration::from_millis(1));
        assert_eq!(again.capture(&truth), cam.capture(&truth));
    }

    #[test]
    fn the_track_file_has_a_header_and_one_line_per_frame() {
        let mut buf = Vec::new();
        let mut w = TrackWriter::new(&mut buf, CameraSpec::default(), "test");
        let frame = CameraFrame {
            index: 0,
            time: Duration::ZERO,
            markers_m: vec![0.0, -0.04],
        };
        w.write(&frame).unwrap();
        w.write(&frame).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.starts_with("# meshworm marker track v1\n"));
        assert!(text.contains("\nt_s,m0_mm,m1_mm\n0.000000,0.0000,-40.0000\n"));
        assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), 3);
    }
}
