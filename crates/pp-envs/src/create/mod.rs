//! The seed paper's robot task (§3.2): an iRobot Create with a webcam in a walled enclosure,
//! simulated, and the same task on a real Create.
//!
//! The pieces, each in a module named after it:
//!
//! * [`camera`]: camera frames ([`Frame`]), the [`Camera`] trait a real webcam implements, and
//!   the pinhole [`Renderer`] that draws what the robot's camera sees in the enclosure
//!   (finite walls on a textured floor, the room beyond them, auto-exposure, pixel noise);
//! * [`pipeline`]: the image pipeline of the paper: crop 160 x 120 to 160 x 100, resize to
//!   20 x 20 by area averaging, flatten to 1200 values (PCA and whitening follow in the
//!   experiment, as for every environment);
//! * [`sim`]: [`SimCreate`], the simulated robot as an [`Env`] whose observation is the
//!   processed image;
//! * [`protocol`]: [`collect_with_recovery`], the paper's data protocol (a random policy;
//!   after each collision the robot turns 180 degrees in place and goes on), for any [`Recover`]
//!   environment;
//! * [`realism`]: the check that the simulated images have the structure the paper reports
//!   (the first principal component follows the wall in view, the second the lighting);
//! * [`oi`]: the iRobot Open Interface as a small codec;
//! * [`hardware`]: [`Create`], the real robot as an [`Env`] over any `Read + Write`
//!   transport and any [`Camera`];
//! * [`loopback`]: a simulated robot that speaks the Open Interface over an in-memory
//!   transport, with fault injection, for testing [`Create`] without hardware;
//! * `serial` (feature `serial`): the serial-port transport.
//!
//! ## Conventions
//!
//! Lengths are metres and angles radians. The enclosure is the square `[0, 1.32]^2` (m), seen
//! from above with `x` to the east and `y` to the north; a [`Pose`]'s heading is measured
//! counter-clockwise from the `x` axis. [`Action::Left`] turns the robot to its left
//! (counter-clockwise, the heading grows by 18 degrees) and [`Action::Right`] to its right; the
//! paper writes these turns as -18 and +18 degrees, in its own sign convention.
//!
//! ```
//! use pp_envs::Env;
//! use pp_envs::create::{Action, SimCreate};
//! let mut robot = SimCreate::new();
//! let obs = robot.reset(Some(3))?;
//! assert_eq!(obs.len(), 1200); // 3 channels x 20 x 20, values in [0, 1]
//! let step = robot.step(Action::Forward.id())?;
//! assert!(step.reward == 1.0 || step.terminated);
//! let [x, y, heading] = robot.true_state().unwrap()[..] else { unreachable!() };
//! assert!((0.0..1.32).contains(&x) && (0.0..1.32).contains(&y) && heading.is_finite());
//! # Ok::<(), pp_envs::EnvError>(())
//! ```
//!
//! ## Reference
//! N. Sprague, "Predictive Projections", IJCAI 2009, §3.2; iRobot Create Open Interface
//! Specification (2006).
use crate::env::Env;
use crate::error::Result;
use serde::{Deserialize, Serialize};

pub mod camera;
pub mod hardware;
pub mod loopback;
pub mod oi;
pub mod pipeline;
pub mod protocol;
pub mod realism;
#[cfg(feature = "serial")]
pub mod serial;
pub mod sim;

pub use camera::{Camera, Enclosure, Frame, FrameInfo, Lighting, PinholeCamera, Renderer};
pub use hardware::{Clock, Create, CreateError, CreateParams, ManualClock, Odometry, SystemClock};

pub use pipeline::{Pipeline, PipelineParams};
pub use protocol::{Recorded, collect_with_recovery};
pub use realism::{FrameRecord, RealismReport};
pub use sim::{MotionNoise, SimCreate};

/// Side of the square enclosure, m (132 cm).
pub const ARENA_SIZE: f64 = 1.32;
/// Height of the enclosure's walls, m.
pub const WALL_HEIGHT: f64 = 0.40;
/// Radius of the robot, m (a Create is about 33 cm across).
pub const ROBOT_RADIUS: f64 = 0.165;
/// How far [`Action::Forward`] drives, m (7.5 cm).
pub const FORWARD_DISTANCE: f64 = 0.075;
/// How far [`Action::Left`] and [`Action::Right`] turn, radians (18 degrees).
pub const TURN_ANGLE: f64 = 18.0 * std::f64::consts::PI / 180.0;

/// The robot's three actions; [`id`](Action::id) gives the [`Env`] action id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Action {
    /// Turn 18 degrees to the left (counter-clockwise) in place. Id 0.
    Left,
    /// Turn 18 degrees to the right (clockwise) in place. Id 1.
    Right,
    /// Drive 7.5 cm straight ahead. Id 2.
    Forward,
}

impl Action {
    /// All actions, in id order.
    pub const ALL: [Action; 3] = [Action::Left, Action::Right, Action::Forward];

    /// The action id used by [`Env::step`].
    pub fn id(self) -> usize {
        self as usize
    }

    /// The action with id `id`, if there is one.
    ///
    /// ```
    /// use pp_envs::create::Action;
    /// assert_eq!(Action::from_id(2), Some(Action::Forward));
    /// assert_eq!(Action::from_id(3), None);
    /// ```
    pub fn from_id(id: usize) -> Option<Self> {
        Self::ALL.get(id).copied()
    }
}

/// Where the robot is: the position of its centre (m) and its heading (radians,
/// counter-clockwise from the `x` axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// East coordinate of the centre, m.
    pub x: f64,
    /// North coordinate of the centre, m.
    pub y: f64,
    /// Heading, radians counter-clockwise from east (any value; [`wrap_angle`] normalises).
    pub heading: f64,
}

impl Pose {
    /// A pose.
    pub fn new(x: f64, y: f64, heading: f64) -> Self {
        Self { x, y, heading }
    }

    /// `[x, y, heading]`, the [`Env::true_state`] of the simulated robot (heading wrapped to
    /// `(-pi, pi]`).
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, wrap_angle(self.heading)]
    }
}

/// Wraps an angle to `(-pi, pi]`.
///
/// ```
/// use pp_envs::create::wrap_angle;
/// use std::f64::consts::PI;
/// assert!((wrap_angle(1.5 * PI) + 0.5 * PI).abs() < 1e-12);
/// assert_eq!(wrap_angle(PI), PI);
/// ```
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = a - tau * (a / tau).round();
    if w <= -std::f64::consts::PI { w + tau } else { w }
}

/// The wall straight ahead of a pose, as the experiment's structure measures use it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WallAhead {
    /// Distance from the robot's centre to the wall along the heading, m.
    pub distance: f64,
    /// Signed angle from the wall's outward normal to the heading, radians in
    /// `(-pi/2, pi/2)`: 0 when the robot faces the wall squarely, positive when it is turned
    /// to the left of the normal (its heading is counter-clockwise from the normal).
    pub angle: f64,
    /// Which wall: 0 east (`x = size`), 1 north (`y = size`), 2 west (`x = 0`), 3 south (`y = 0`).
    pub wall: usize,
}

/// The wall that the ray from `pose`'s centre along its heading meets in the square
/// `[0, size]^2`. The pose must be inside the square.
///
/// ```
/// use pp_envs::create::{Pose, wall_ahead};
/// let w = wall_ahead(Pose::new(0.5, 0.66, 0.0), 1.32);
/// assert!((w.distance - 0.82).abs() < 1e-12 && w.angle.abs() < 1e-12 && w.wall == 0);
/// ```
pub fn wall_ahead(pose: Pose, size: f64) -> WallAhead {
    let (dy, dx) = pose.heading.sin_cos();
    let tx = if dx > 0.0 {
        (size - pose.x) / dx
    } else if dx < 0.0 {
        -pose.x / dx
    } else {
        f64::INFINITY
    };
    let ty = if dy > 0.0 {
        (size - pose.y) / dy
    } else if dy < 0.0 {
        -pose.y / dy
    } else {
        f64::INFINITY
    };
    let (distance, wall) =
        if tx <= ty { (tx, if dx > 0.0 { 0 } else { 2 }) } else { (ty, if dy > 0.0 { 1 } else { 3 }) };
    let normal = wall as f64 * std::f64::consts::FRAC_PI_2;
    WallAhead { distance, angle: wrap_angle(pose.heading - normal), wall }
}

/// An environment that can go on after a terminal step without being reset, the way the
/// paper's robot does: after a collision it turns 180 degrees in place and carries on. Used by
/// [`collect_with_recovery`].
pub trait Recover: Env {
    /// Gets going again after a terminal step (or at any time) without a reset: turns 180
    /// degrees in place and returns the new observation. The next [`step`](Env::step) is
    /// allowed again.
    fn recover(&mut self) -> Result<Vec<f64>>;
}

impl<E: Recover + ?Sized> Recover for &mut E {
    fn recover(&mut self) -> Result<Vec<f64>> {
        (**self).recover()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, PI};

    #[test]
    fn wall_ahead_finds_each_wall_and_signs_the_angle() {
        let c = ARENA_SIZE / 2.0;
        for (k, heading) in [0.0, FRAC_PI_2, PI, -FRAC_PI_2].into_iter().enumerate() {
            let w = wall_ahead(Pose::new(c, c, heading), ARENA_SIZE);
            assert_eq!(w.wall, k);
            assert!((w.distance - c).abs() < 1e-12 && w.angle.abs() < 1e-12, "{w:?}");
        }
        // Heading 30 degrees counter-clockwise from east, from the centre: the east wall,
        // the wall to the robot's right, positive angle.
        let w = wall_ahead(Pose::new(c, c, FRAC_PI_6), ARENA_SIZE);
        assert_eq!(w.wall, 0);
        assert!((w.angle - FRAC_PI_6).abs() < 1e-12);
        assert!((w.distance - c / FRAC_PI_6.cos()).abs() < 1e-9);
    }

    #[test]
    fn actions_round_trip() {
        for a in Action::ALL {
            assert_eq!(Action::from_id(a.id()), Some(a));
        }
    }
}
