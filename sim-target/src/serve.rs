//! The PTY server: the emulated board behind a pseudo-terminal, paced to the wall clock.
//!
//! [`PtyServer::open`] creates a pseudo-terminal pair; a host opens the slave path (e.g.
//! `/dev/pts/3`) with `serialport` exactly as it opens a real board. [`PtyServer::run`] then
//! runs the board with virtual time following the wall clock × `speed` — the only place the
//! wall clock is read in this crate, and only to pace — and shuttles bytes between the PTY
//! master and the board's UART. Between looks at the PTY it waits for host bytes at most 1 ms,
//! and never past the next instant the board has something for the host (a paced byte
//! arriving, or a host frame complete and answered at once), so the host sees paced bytes at
//! their arrival instants and an unpaced reply as soon as the PTY carries it.
//!
//! The server keeps its own handle on the slave side open for its whole life, so reads on the
//! master never fail with `EIO` while no host is attached, and a host can close the port and
//! open it again. While no host is attached, board bytes wait in the PTY's buffer (the kernel's
//! limit, a few KiB); once that is full further board bytes are dropped, as a UART with nobody
//! listening drops them. A host that opens the port may therefore see stale bytes first; the
//! frame decoder resynchronises on the next frame delimiter (or the host clears its input
//! buffer after opening).
//!
//! ```no_run
//! use std::sync::atomic::AtomicBool;
//! use meshworm_sim::{scene::Scene, serve::{PtyServer, ServeOptions}};
//! let mut server = PtyServer::open(&Scene::builtin("paper")?, &ServeOptions::default())?;
//! println!("pty: {}", server.path());
//! let stop = AtomicBool::new(false);
//! let summary = server.run(&stop)?;
//! eprintln!("served {:?} of virtual time", summary.virtual_time);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use crate::board::{Sim, SimError};
use crate::camera::{CameraFrame, CameraSpec};
use crate::link::{SharedSim, lock_sim, shared};
use crate::scene::Scene;

/// Why a scene named on the command line could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadSceneError {
    /// Neither a built-in scene name nor an existing file.
    #[error("unknown scene `{name}`: not a built-in scene ({builtin}) nor a scene file")]
    Unknown {
        /// What was asked for.
        name: String,
        /// The built-in names, comma-separated.
        builtin: String,
    },
    /// The scene file is invalid.
    #[error("{0}")]
    Scene(#[from] crate::scene::SceneError),
}

/// A built-in scene by name, else a scene TOML file by path.
///
/// ```
/// let scene = meshworm_sim::serve::load_scene("paper")?;
/// assert_eq!(scene.name, "paper");
/// assert!(meshworm_sim::serve::load_scene("no-such-scene").is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// Unknown name, or an invalid scene file (the error names the file, line and field).
pub fn load_scene(name_or_path: &str) -> Result<Scene, LoadSceneError> {
    if Scene::builtin_names().contains(&name_or_path) {
        return Ok(Scene::builtin(name_or_path)?);
    }
    let path = std::path::Path::new(name_or_path);
    if path.is_file() {
        return Ok(Scene::from_path(path)?);
    }
    Err(LoadSceneError::Unknown {
        name: name_or_path.to_owned(),
        builtin: Scene::builtin_names().join(", "),
    })
}

/// How long one master read waits for host bytes before the server advances the board again.
const POLL: Duration = Duration::from_millis(1);

/// Most virtual time the server advances between two looks at the PTY, so host bytes keep
/// flowing even when the board cannot keep up with the requested speed.
const MAX_STEP: Duration = Duration::from_millis(20);

/// Options of the PTY server.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeOptions {
    /// Noise seed.
    pub seed: u64,
    /// Virtual seconds per wall second (1 = real time); must be finite and > 0.
    pub speed: f64,
    /// Overrides the scene's UART baud (`None` keeps the scene's).
    pub baud: Option<u32>,
    /// Stop after this much virtual time (`None` = run until stopped).
    pub duration: Option<Duration>,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            speed: 1.0,
            baud: None,
            duration: None,
        }
    }
}

/// Why the PTY server could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The speed is not a finite positive number.
    #[error("speed must be a finite number > 0, got {0}")]
    BadSpeed(f64),
    /// The baud override is zero.
    #[error("baud must be > 0")]
    BadBaud,
    /// The pseudo-terminal could not be created or configured.
    #[error("cannot create a pseudo-terminal: {0}")]
    Pty(#[from] serialport::Error),
    /// The pseudo-terminal has no slave path.
    #[error("the pseudo-terminal has no slave path")]
    NoPath,
    /// Reading or writing the PTY master failed.
    #[error("pty i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The board could not be built or advanced.
    #[error("board: {0}")]
    Sim(#[from] SimError),
    /// The camera's numbers do not make a camera (see [`CameraSpec::is_valid`]).
    #[error("camera: fps and pixel size must be > 0 and the noise ≥ 0, got {0:?}")]
    BadCamera(CameraSpec),
    /// The camera track could not be written.
    #[error("camera track: {0}")]
    Camera(std::io::Error),
}

/// Where the served board's camera frames go (e.g. a [`crate::camera::TrackWriter`]).
pub type CameraSink = Box<dyn FnMut(&CameraFrame) -> std::io::Result<()> + Send>;

/// What a server run did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ServeSummary {
    /// Virtual time served.
    pub virtual_time: Duration,
    /// Host → board bytes.
    pub bytes_in: u64,
    /// Board → host bytes written to the PTY.
    pub bytes_out: u64,
    /// Board → host bytes dropped because the PTY buffer was full (no host reading).
    pub bytes_dropped: u64,
    /// Largest lag of virtual time behind the paced target (the board could not keep up with
    /// `speed`: its real-time factor on this scene is lower).
    pub max_lag: Duration,
    /// Every coil whose wire or mesh passed its limit while served (empty: none).
    pub damage: Vec<crate::physics::Damage>,
}

/// The emulated board served on a pseudo-terminal.
pub struct PtyServer {
    master: TTYPort,
    // Kept open so the master never sees EIO while no host is attached.
    _slave: TTYPort,
    path: String,
    sim: SharedSim,
    options: ServeOptions,
    camera: Option<CameraSink>,
}

impl std::fmt::Debug for PtyServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PtyServer")
            .field("path", &self.path)
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

impl PtyServer {
    /// Builds the board for `scene` and creates the pseudo-terminal.
    ///
    /// # Errors
    /// Bad options, a scene the board cannot run, or no pseudo-terminal available.
    pub fn open(scene: &Scene, options: &ServeOptions) -> Result<PtyServer, ServeError> {
        if !(options.speed.is_finite() && options.speed > 0.0) {
            return Err(ServeError::BadSpeed(options.speed));
        }
        let mut scene = scene.clone();
        if let Some(baud) = options.baud {
            if baud == 0 {
                return Err(ServeError::BadBaud);
            }
            scene.board.baud = Some(baud);
        }
        let sim = shared(Sim::new(&scene, options.seed)?);
        let (mut master, slave) = TTYPort::pair()?;
        master.set_timeout(POLL)?;
        let path = slave.name().ok_or(ServeError::NoPath)?;
        Ok(PtyServer {
            master,
            _slave: slave,
            path,
            sim,
            options: options.clone(),
            camera: None,
        })
    }

    /// Films the served board with an emulated camera ([`crate::camera`]); every frame goes to
    /// `sink` while serving (ground truth through the emulator's API, never over the PTY).
    ///
    /// # Errors
    /// [`ServeError::BadCamera`] for a spec that is not a camera.
    pub fn attach_camera(&mut self, spec: CameraSpec, sink: CameraSink) -> Result<(), ServeError> {
        if !spec.is_valid() {
            return Err(ServeError::BadCamera(spec));
        }
        lock_sim(&self.sim).attach_camera(spec);
        self.camera = Some(sink);
        Ok(())
    }

    /// Films the served board with `spec` and writes its track (the `meshworm-track` CSV
    /// of [`crate::camera::TrackWriter`], headed by `source`) to `out`, flushed frame by frame
    /// so a killed server leaves every frame it filmed.
    ///
    /// # Errors
    /// [`ServeError::BadCamera`] for a camera spec that cannot film.
    pub fn attach_camera_track<W: Write + Send + 'static>(
        &mut self,
        spec: CameraSpec,
        out: W,
        source: impl Into<String>,
    ) -> Result<(), ServeError> {
        let mut track = crate::camera::TrackWriter::new(out, spec, source);
        self.attach_camera(
            spec,
            Box::new(move |frame| {
                track.write(frame)?;
                track.flush()
            }),
        )
    }

    fn film(&mut self) -> Result<(), ServeError> {
        if let Some(sink) = self.camera.as_mut() {
            let frames = lock_sim(&self.sim).take_camera_frames();
            for frame in &frames {
                sink(frame).map_err(ServeError::Camera)?;
            }
        }
        Ok(())
    }

    /// The slave path a host opens (e.g. `/dev/pts/3`).
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The board, for ground truth while (or after) serving.
    pub fn sim(&self) -> &SharedSim {
        &self.sim
    }

    /// Runs until `stop` is set or the optional virtual duration has elapsed.
    ///
    /// # Errors
    /// The PTY failed (other than timeouts and no host attached) or the physics failed.
    pub fn run(&mut self, stop: &AtomicBool) -> Result<ServeSummary, ServeError> {
        let mut summary = ServeSummary::default();
        let mut buf = [0u8; 1024];
        let mut host = [0u8; 1024];
        let wall_start = Instant::now();
        let virtual_start = lock_sim(&self.sim).now();
        let end = self
            .options
            .duration
            .map(|d| virtual_start.saturating_add(d));
        while !stop.load(Ordering::Relaxed) {
            // host → board (written once the board has caught up with the wall clock, so the
            // bytes arrive at the virtual instant they were read)
            let mut incoming = 0;
            match self.master.read(&mut host) {
                Ok(n) if n > 0 => {
                    summary.bytes_in += n as u64;
                    incoming = n;
                }
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {
                }
                Err(e) if e.raw_os_error() == Some(5) || e.kind() == ErrorKind::WouldBlock => {
                    // EIO: no slave open (cannot happen while we hold ours); wait and retry.
                    std::thread::sleep(POLL);
                }
                Err(e) => return Err(ServeError::Io(e)),
            }
            // advance the board to the paced virtual time
            let elapsed = wall_start.elapsed().as_secs_f64() * self.options.speed;
            let mut target =
                virtual_start.saturating_add(Duration::from_secs_f64(elapsed.min(1e12)));
            if let Some(end) = end {
                target = target.min(end);
            }
            let mut sim = lock_sim(&self.sim);
            let now = sim.now();
            let lag = target.saturating_sub(now);
            summary.max_lag = summary.max_lag.max(lag.saturating_sub(MAX_STEP));
            if !lag.is_zero() {
                sim.advance(lag.min(MAX_STEP))?;
            }
            if incoming > 0 {
                sim.write_uart(&host[..incoming]);
                // a complete frame is handled (and an unpaced reply sent) at this instant
                sim.advance(Duration::from_nanos(1))?;
            }
            // behind the pace: look at the PTY without waiting next time
            let behind = lag > MAX_STEP;
            // board → host
            let n = sim.read_uart(&mut buf);
            let reached_end = end.is_some_and(|e| sim.now() >= e);
            let now_after = sim.now();
            let next_link_event = sim.next_link_event();
            summary.virtual_time = now_after.saturating_sub(virtual_start);
            drop(sim);
            if n > 0 {
                let written = self.write_master(&buf[..n])?;
                summary.bytes_out += written as u64;
                summary.bytes_dropped += (n - written) as u64;
            }
            self.film()?;
            if reached_end {
                break;
            }
            // wait for host bytes no longer than until the board next has something for the
            // host (a byte arriving, or a frame it will answer), so paced bytes leave on time
            let wait = if behind {
                Duration::ZERO
            } else {
                next_link_event.map_or(POLL, |t| {
                    let ahead = t.saturating_sub(now_after).as_secs_f64() / self.options.speed;
                    Duration::from_secs_f64(ahead.min(POLL.as_secs_f64()))
                })
            };
            self.master.set_timeout(wait)?;
        }
        self.film()?;
        summary.damage = lock_sim(&self.sim).truth().damage;
        Ok(summary)
    }

    /// Writes to the master; on a full buffer (nobody reading) the rest is dropped.
    fn write_master(&mut self, mut bytes: &[u8]) -> Result<usize, ServeError> {
        let mut written = 0;
        while !bytes.is_empty() {
            match self.master.write(bytes) {
                Ok(0) => break,
                Ok(n) => {
                    written += n;
                    bytes = &bytes[n..];
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e)
                    if e.kind() == ErrorKind::TimedOut
                        || e.kind() == ErrorKind::WouldBlock
                        || e.raw_os_error() == Some(5) =>
                {
                    break;
                }
                Err(e) => return Err(ServeError::Io(e)),
            }
        }
        Ok(written)
    }
}
