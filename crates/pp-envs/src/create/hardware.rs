//! [`Create`]: a real iRobot Create as an [`Env`], over any `Read + Write` transport (a serial
//! port, see the `serial` feature) and any [`Camera`].
//!
//! The actions are the simulator's: [`Action::Left`] and [`Action::Right`] turn in place by
//! 18 degrees, [`Action::Forward`] drives 7.5 cm, each a timed Drive command followed by a
//! stop. While driving forward the bumper is polled (Sensors, packet 7) and the robot stops as
//! soon as it is pressed; after every action it reads the bumper and its odometry (Query
//! List: packets 7, 19 and 20) and then takes a picture. A pressed bumper ends the episode
//! with reward 0; a forward move without one gives reward 1.
//!
//! Every reply is awaited against a deadline on the [`Clock`], so a robot that does not
//! answer, answers too few bytes, or answers too late gives [`CreateError::Timeout`] or
//! [`CreateError::ShortReply`], and a reply with impossible bits [`CreateError::Corrupt`],
//! never a hang or a panic. Through [`Env`] these arrive as [`EnvError::Io`] whose
//! [`std::io::Error`] wraps the [`CreateError`]; [`CreateError::of`] gets it back. Any error
//! ends the episode; `reset` discards stale input before it starts the next one.
//!
//! Tests and simulations pass a [`ManualClock`], which only moves when something sleeps on it,
//! so timed motion costs no wall-clock time (see [`loopback`](super::loopback)).
use super::camera::Camera;
use super::oi::{self, BumpsWheelDrops, Command, OiError, Radius};
use super::pipeline::Pipeline;
use super::{Action, FORWARD_DISTANCE, Recover, TURN_ANGLE};
use crate::env::{Env, Step, check_action};
use crate::error::{EnvError, Result};
use std::io::{self, ErrorKind, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Time for [`Create`]: what it is now, and waiting.
pub trait Clock {
    /// Time since some fixed start.
    fn now(&self) -> Duration;
    /// Waits for `d`.
    fn sleep(&self, d: Duration);
}

/// The real clock: [`Instant`] and [`std::thread::sleep`].
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    start: Instant,
}

impl Default for SystemClock {
    fn default() -> Self {
        Self { start: Instant::now() }
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
    fn sleep(&self, d: Duration) {
        std::thread::sleep(d);
    }
}

/// A simulated clock shared by its clones: it starts at 0 and moves only when
/// [`sleep`](Clock::sleep) or [`advance`](ManualClock::advance) is called (by anyone holding a
/// clone), so a simulation runs as fast as the computer can.
///
/// ```
/// use pp_envs::create::{Clock, ManualClock};
/// use std::time::Duration;
/// let clock = ManualClock::default();
/// let other = clock.clone();
/// other.sleep(Duration::from_millis(250));
/// assert_eq!(clock.now(), Duration::from_millis(250));
/// ```
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    nanos: Arc<AtomicU64>,
}

impl ManualClock {
    /// Moves the clock forward by `d`.
    pub fn advance(&self, d: Duration) {
        let n = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        self.nanos.fetch_add(n, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.nanos.load(Ordering::SeqCst))
    }
    fn sleep(&self, d: Duration) {
        self.advance(d);
    }
}

/// Something went wrong talking to the robot.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CreateError {
    /// No reply byte arrived before the deadline.
    #[error(
        "the robot did not reply within {waited:?} (expected {expected} bytes): is it switched on, connected at 57600 baud, and was Start sent?"
    )]
    Timeout {
        /// How long the reply was awaited.
        waited: Duration,
        /// The bytes expected.
        expected: usize,
    },
    /// Part of the reply arrived before the deadline, not all of it.
    #[error("the robot's reply was cut short: {got} of {expected} bytes arrived within {waited:?}")]
    ShortReply {
        /// How long the reply was awaited.
        waited: Duration,
        /// The bytes expected.
        expected: usize,
        /// The bytes that arrived.
        got: usize,
    },
    /// The reply arrived but cannot be right.
    #[error("the robot's reply is corrupt: {0}")]
    Corrupt(#[source] OiError),
    /// A command could not be encoded (a parameter out of the OI's range).
    #[error("invalid command: {0}")]
    Command(#[source] OiError),
    /// A wheel dropped: the robot was lifted or drove over an edge; Safe mode has stopped it.
    #[error("a wheel dropped ({0:?}): the robot was lifted or drove over an edge; put it down and reset")]
    WheelDrop(BumpsWheelDrops),
    /// The transport failed.
    #[error("serial I/O failed: {0}")]
    Io(#[from] io::Error),
}

impl CreateError {
    /// The [`CreateError`] inside an [`EnvError`] that [`Create`]'s [`Env`] methods returned.
    ///
    /// ```
    /// use pp_envs::create::CreateError;
    /// let e: pp_envs::EnvError = CreateError::Timeout { waited: Default::default(), expected: 1 }.into();
    /// assert!(matches!(CreateError::of(&e), Some(CreateError::Timeout { expected: 1, .. })));
    /// ```
    pub fn of(error: &EnvError) -> Option<&CreateError> {
        match error {
            EnvError::Io(e) => e.get_ref().and_then(|inner| inner.downcast_ref::<CreateError>()),
            _ => None,
        }
    }

    fn kind(&self) -> ErrorKind {
        match self {
            CreateError::Timeout { .. } | CreateError::ShortReply { .. } => ErrorKind::TimedOut,
            CreateError::Corrupt(_) => ErrorKind::InvalidData,
            CreateError::Command(_) => ErrorKind::InvalidInput,
            CreateError::WheelDrop(_) => ErrorKind::Other,
            CreateError::Io(e) => e.kind(),
        }
    }
}

impl From<CreateError> for EnvError {
    fn from(e: CreateError) -> Self {
        EnvError::Io(io::Error::new(e.kind(), e))
    }
}

/// How [`Create`] moves and waits: a parameter type, checked by [`Create::with_clock`].
///
/// ```
/// use pp_envs::create::CreateParams;
/// use std::time::Duration;
/// assert!(CreateParams::default().speed(300).reply_timeout(Duration::from_millis(500)).check().is_ok());
/// assert!(CreateParams::default().speed(900).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CreateParams {
    speed: i16,
    turn_speed: i16,
    wheel_base: f64,
    forward: f64,
    turn: f64,
    poll: Duration,
    reply_timeout: Duration,
    settle: Duration,
    pipeline: Pipeline,
}

impl Default for CreateParams {
    /// 200 mm/s forward, 100 mm/s turns, polls every 25 ms, replies within 200 ms, 7.5 cm
    /// and 18 degrees, the paper's pipeline.
    fn default() -> Self {
        Self {
            speed: 200,
            turn_speed: 100,
            wheel_base: 258.0,
            forward: FORWARD_DISTANCE,
            turn: TURN_ANGLE,
            poll: Duration::from_millis(25),
            reply_timeout: Duration::from_millis(200),
            settle: Duration::from_millis(100),
            pipeline: Pipeline::default(),
        }
    }
}

impl CreateParams {
    /// Sets the wheel speed of a forward move, mm/s, 1 to 500 (default 200).
    #[must_use]
    pub fn speed(mut self, speed: i16) -> Self {
        self.speed = speed;
        self
    }
    /// Sets the wheel speed of a turn in place, mm/s, 1 to 500 (default 100).
    #[must_use]
    pub fn turn_speed(mut self, turn_speed: i16) -> Self {
        self.turn_speed = turn_speed;
        self
    }
    /// Sets the distance between the wheels, mm, positive (default 258, the Create's): a turn in
    /// place at wheel speed `v` turns at `2 v / wheel_base` rad/s.
    #[must_use]
    pub fn wheel_base(mut self, wheel_base: f64) -> Self {
        self.wheel_base = wheel_base;
        self
    }
    /// Sets the distance of a forward move, m, positive (default
    /// [`FORWARD_DISTANCE`], 7.5 cm).
    #[must_use]
    pub fn forward(mut self, forward: f64) -> Self {
        self.forward = forward;
        self
    }
    /// Sets the angle of a turn, radians, positive (default [`TURN_ANGLE`],
    /// 18 degrees).
    #[must_use]
    pub fn turn(mut self, turn: f64) -> Self {
        self.turn = turn;
        self
    }
    /// Sets how often the bumper is polled while driving forward, positive (default 25 ms).
    #[must_use]
    pub fn poll(mut self, poll: Duration) -> Self {
        self.poll = poll;
        self
    }
    /// Sets how long a reply may take, positive (default 200 ms).
    #[must_use]
    pub fn reply_timeout(mut self, reply_timeout: Duration) -> Self {
        self.reply_timeout = reply_timeout;
        self
    }
    /// Sets how long to wait after Start and Safe, and after a stop before the picture (default
    /// 100 ms).
    #[must_use]
    pub fn settle(mut self, settle: Duration) -> Self {
        self.settle = settle;
        self
    }
    /// Sets the image pipeline applied to every frame (default [`Pipeline::default`], the
    /// paper's).
    #[must_use]
    pub fn pipeline(mut self, pipeline: Pipeline) -> Self {
        self.pipeline = pipeline;
        self
    }

    /// Checks every field against the range its setter states.
    pub fn check(&self) -> Result<()> {
        for (name, v) in [("speed", self.speed), ("turn_speed", self.turn_speed)] {
            if !(1..=oi::MAX_VELOCITY).contains(&v) {
                return Err(EnvError::invalid(name, v, "in 1..=500 (mm/s)"));
            }
        }
        for (name, v) in [("wheel_base", self.wheel_base), ("forward", self.forward), ("turn", self.turn)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(EnvError::invalid(name, v, "positive and finite"));
            }
        }
        if self.poll.is_zero() || self.reply_timeout.is_zero() {
            return Err(EnvError::invalid("poll / reply_timeout", (self.poll, self.reply_timeout), "positive"));
        }
        Ok(())
    }
}

/// What the robot measured over the last action (packets 19 and 20).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Odometry {
    /// Distance driven, mm.
    pub distance_mm: i16,
    /// Angle turned counter-clockwise, degrees.
    pub angle_deg: i16,
}

/// A real iRobot Create with a camera, as an [`Env`]; see the [module docs](self).
///
/// ```
/// use pp_envs::Env;
/// use pp_envs::create::{Action, Create, CreateParams, Pose, loopback::Loopback};
/// // A simulated robot that speaks the Open Interface, 12 cm in front of the east wall.
/// let sim = Loopback::new(Pose::new(1.32 - 0.165 - 0.12, 0.66, 0.0))?;
/// let mut robot = Create::with_clock(sim.port(), sim.camera(), sim.clock(), CreateParams::default())?;
/// robot.reset(None)?;
/// assert_eq!(robot.step(Action::Forward.id())?.reward, 1.0);
/// let bump = robot.step(Action::Forward.id())?;
/// assert!(bump.terminated && bump.reward == 0.0);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub struct Create<T, C, K = SystemClock> {
    port: T,
    camera: C,
    clock: K,
    params: CreateParams,
    active: bool,
    started: bool,
    odometry: Odometry,
}

impl<T: Read + Write, C: Camera> Create<T, C, SystemClock> {
    /// A robot on `port` (the Create's serial link, 57600 baud) with `camera`, on the real clock.
    pub fn new(port: T, camera: C, params: CreateParams) -> Result<Self> {
        Self::with_clock(port, camera, SystemClock::default(), params)
    }
}

impl<T: Read + Write, C: Camera, K: Clock> Create<T, C, K> {
    /// A robot on `port` with `camera` and `clock`. Errors for invalid parameters; nothing is
    /// sent before the first [`reset`](Env::reset).
    pub fn with_clock(port: T, camera: C, clock: K, params: CreateParams) -> Result<Self> {
        params.check()?;
        Ok(Self { port, camera, clock, params, active: false, started: false, odometry: Odometry::default() })
    }

    /// The parameters.
    pub fn params(&self) -> &CreateParams {
        &self.params
    }

    /// What the robot's odometry measured over the last action.
    pub fn odometry(&self) -> Odometry {
        self.odometry
    }

    /// The transport, camera and clock.
    pub fn into_parts(self) -> (T, C, K) {
        (self.port, self.camera, self.clock)
    }

    /// Sends one command.
    pub fn send(&mut self, command: &Command) -> std::result::Result<(), CreateError> {
        self.port.write_all(&command.encode())?;
        self.port.flush()?;
        Ok(())
    }

    /// Sends Start and Safe and waits for the robot to settle.
    pub fn start(&mut self) -> std::result::Result<(), CreateError> {
        self.send(&Command::Start)?;
        self.send(&Command::Safe)?;
        self.clock.sleep(self.params.settle);
        self.started = true;
        Ok(())
    }

    /// Reads exactly `n` bytes before the reply deadline.
    fn read_reply(&mut self, n: usize) -> std::result::Result<Vec<u8>, CreateError> {
        let waited = self.params.reply_timeout;
        let deadline = self.clock.now() + waited;
        let mut reply = vec![0u8; n];
        let mut got = 0;
        while got < n {
            if self.clock.now() >= deadline {
                return Err(if got == 0 {
                    CreateError::Timeout { waited, expected: n }
                } else {
                    CreateError::ShortReply { waited, expected: n, got }
                });
            }
            match self.port.read(&mut reply[got..]) {
                Ok(0) => self.clock.sleep(Duration::from_millis(1)),
                Ok(k) => got += k,
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted) => {
                    self.clock.sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(e.into()),
            }
        }
        Ok(reply)
    }

    /// Discards whatever the robot sent that nobody read (a late reply), for at most one reply
    /// timeout.
    fn drain(&mut self) -> std::result::Result<(), CreateError> {
        let deadline = self.clock.now() + self.params.reply_timeout;
        let mut buf = [0u8; 64];
        while self.clock.now() < deadline {
            match self.port.read(&mut buf) {
                Ok(0) => return Ok(()),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => return Ok(()),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }

    fn check_bumps(byte: u8) -> std::result::Result<BumpsWheelDrops, CreateError> {
        let b = BumpsWheelDrops::from_byte(byte).map_err(CreateError::Corrupt)?;
        if b.wheel_dropped() {
            return Err(CreateError::WheelDrop(b));
        }
        Ok(b)
    }

    /// Reads packet 7 (Sensors command).
    pub fn bumps(&mut self) -> std::result::Result<BumpsWheelDrops, CreateError> {
        self.send(&Command::Sensors { packet: oi::PACKET_BUMPS_WHEEL_DROPS })?;
        let reply = self.read_reply(1)?;
        Self::check_bumps(reply[0])
    }

    /// Reads packets 7, 19 and 20 (Query List): the bumper and the odometry since the last
    /// read.
    pub fn sense(&mut self) -> std::result::Result<(BumpsWheelDrops, Odometry), CreateError> {
        let packets = vec![oi::PACKET_BUMPS_WHEEL_DROPS, oi::PACKET_DISTANCE, oi::PACKET_ANGLE];
        self.send(&Command::QueryList { packets })?;
        let r = self.read_reply(5)?;
        let bumps = Self::check_bumps(r[0])?;
        let odometry = Odometry { distance_mm: oi::decode_i16([r[1], r[2]]), angle_deg: oi::decode_i16([r[3], r[4]]) };
        Ok((bumps, odometry))
    }

    /// Turns in place by `angle` radians (positive: to the left) with a timed Drive command.
    pub fn turn(&mut self, angle: f64) -> std::result::Result<(), CreateError> {
        let v = self.params.turn_speed;
        let radius = if angle >= 0.0 { Radius::TurnLeft } else { Radius::TurnRight };
        let rate = 2.0 * f64::from(v) / self.params.wheel_base; // rad/s
        self.send(&Command::drive(v, radius).map_err(CreateError::Command)?)?;
        self.clock.sleep(Duration::from_secs_f64(angle.abs() / rate));
        self.send(&Command::stop())
    }

    /// Drives `distance` m straight ahead, polling the bumper; stops early when it is pressed.
    /// Returns whether it was.
    pub fn forward(&mut self, distance: f64) -> std::result::Result<bool, CreateError> {
        let v = self.params.speed;
        let total = Duration::from_secs_f64(distance * 1000.0 / f64::from(v));
        self.send(&Command::drive(v, Radius::Straight).map_err(CreateError::Command)?)?;
        let start = self.clock.now();
        let result = loop {
            let elapsed = self.clock.now().saturating_sub(start);
            if elapsed >= total {
                break Ok(false);
            }
            self.clock.sleep(self.params.poll.min(total - elapsed));
            match self.bumps() {
                Ok(b) if b.bumped() => break Ok(true),
                Ok(_) => {}
                Err(e) => break Err(e),
            }
        };
        // Stop whatever happened, then report the first error.
        let stopped = self.send(&Command::stop());
        let bumped = result?;
        stopped?;
        Ok(bumped)
    }

    fn observe(&mut self) -> Result<Vec<f64>> {
        self.clock.sleep(self.params.settle);
        let frame = self.camera.capture()?;
        self.params.pipeline.process(&frame)
    }

    fn act(&mut self, action: Action) -> std::result::Result<bool, CreateError> {
        let bumped_on_the_way = match action {
            Action::Left => {
                self.turn(self.params.turn)?;
                false
            }
            Action::Right => {
                self.turn(-self.params.turn)?;
                false
            }
            Action::Forward => self.forward(self.params.forward)?,
        };
        let (bumps, odometry) = self.sense()?;
        self.odometry = odometry;
        Ok(bumped_on_the_way || bumps.bumped())
    }
}

impl<T: Read + Write, C: Camera, K: Clock> Env for Create<T, C, K> {
    fn n_actions(&self) -> usize {
        Action::ALL.len()
    }

    fn n_features(&self) -> usize {
        self.params.pipeline.output_len()
    }

    /// Starts the OI (Start, Safe) the first time, stops the robot, discards stale input,
    /// reads the sensors once (which also resets the odometry) and takes a picture. The robot
    /// stays where it is: place it by hand for a new trial. The seed is ignored (a robot has
    /// no random number generator).
    fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>> {
        self.active = false;
        if !self.started {
            self.start()?;
        }
        self.send(&Command::stop())?;
        self.drain()?;
        self.sense()?;
        let obs = self.observe()?;
        self.active = true;
        Ok(obs)
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        check_action(action, self.n_actions())?;
        if !self.active {
            return Err(EnvError::NeedsReset);
        }
        let action = Action::ALL[action];
        self.active = false; // until the step has succeeded
        let bumped = self.act(action)?;
        let obs = self.observe()?;
        self.active = !bumped;
        let reward = if action == Action::Forward && !bumped { 1.0 } else { 0.0 };
        Ok(Step { obs, reward, terminated: bumped, truncated: false })
    }
}

impl<T: Read + Write, C: Camera, K: Clock> Recover for Create<T, C, K> {
    /// Turns 180 degrees in place, reads the sensors and takes a picture.
    fn recover(&mut self) -> Result<Vec<f64>> {
        if !self.started {
            return Err(EnvError::NeedsReset);
        }
        self.active = false;
        self.turn(std::f64::consts::PI)?;
        self.sense()?;
        let obs = self.observe()?;
        self.active = true;
        Ok(obs)
    }
}
