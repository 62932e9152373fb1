//! [`SimCreate`]: the simulated robot in its enclosure, seen through its simulated camera.
use super::camera::{Enclosure, Frame, FrameInfo, Lighting, PinholeCamera, Renderer};
use super::pipeline::Pipeline;
use super::realism::FrameRecord;
use super::{Action, FORWARD_DISTANCE, Pose, ROBOT_RADIUS, Recover, TURN_ANGLE, wrap_angle};
use crate::env::{Env, Step, check_action};
use crate::error::{EnvError, Result};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The turning and driving noise of a real robot: every turn is off by `N(0, turn_sd)`,
/// every forward move drives `N(0, drive_sd)` more or less than 7.5 cm and veers by
/// `N(0, drift_sd)`.
///
/// A parameter type, checked by [`SimCreate::with_parts`] (and by deserialisation, where
/// left-out fields take the defaults).
///
/// ```
/// use pp_envs::create::MotionNoise;
/// assert!(MotionNoise::default().turn_sd(0.05).check().is_ok());
/// assert!(MotionNoise::none().drive_sd(-1.0).check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MotionNoiseRepr", into = "MotionNoiseRepr")]
pub struct MotionNoise {
    turn_sd: f64,
    drive_sd: f64,
    drift_sd: f64,
}

/// The serialised form of [`MotionNoise`] (every field optional, defaulting to [`MotionNoise::default`]).
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct MotionNoiseRepr {
    turn_sd: f64,
    drive_sd: f64,
    drift_sd: f64,
}

impl Default for MotionNoiseRepr {
    fn default() -> Self {
        MotionNoise::default().into()
    }
}

impl TryFrom<MotionNoiseRepr> for MotionNoise {
    type Error = EnvError;
    fn try_from(r: MotionNoiseRepr) -> Result<Self> {
        let value = Self { turn_sd: r.turn_sd, drive_sd: r.drive_sd, drift_sd: r.drift_sd };
        value.check()?;
        Ok(value)
    }
}

impl From<MotionNoise> for MotionNoiseRepr {
    fn from(v: MotionNoise) -> Self {
        Self { turn_sd: v.turn_sd, drive_sd: v.drive_sd, drift_sd: v.drift_sd }
    }
}

impl Default for MotionNoise {
    /// 1.5 degrees per turn; 4 mm and 1 degree per forward move.
    fn default() -> Self {
        Self { turn_sd: 1.5f64.to_radians(), drive_sd: 0.004, drift_sd: 1f64.to_radians() }
    }
}

impl MotionNoise {
    /// No noise: every action does exactly what it says.
    pub fn none() -> Self {
        Self { turn_sd: 0.0, drive_sd: 0.0, drift_sd: 0.0 }
    }

    /// Sets the standard deviation of a turn's error, radians, in `[0, 0.5]` (default 1.5
    /// degrees).
    #[must_use]
    pub fn turn_sd(mut self, turn_sd: f64) -> Self {
        self.turn_sd = turn_sd;
        self
    }
    /// Sets the standard deviation of a forward move's length error, m, in `[0, 0.05]` (default
    /// 4 mm).
    #[must_use]
    pub fn drive_sd(mut self, drive_sd: f64) -> Self {
        self.drive_sd = drive_sd;
        self
    }
    /// Sets the standard deviation of a forward move's change of heading, radians, in
    /// `[0, 0.5]` (default 1 degree).
    #[must_use]
    pub fn drift_sd(mut self, drift_sd: f64) -> Self {
        self.drift_sd = drift_sd;
        self
    }

    /// Checks every field against the range its setter states.
    pub fn check(&self) -> Result<()> {
        for (name, v, max) in
            [("turn_sd", self.turn_sd, 0.5), ("drive_sd", self.drive_sd, 0.05), ("drift_sd", self.drift_sd, 0.5)]
        {
            if !(v >= 0.0 && v <= max) {
                return Err(EnvError::invalid(name, v, "non-negative and small (at most 0.5 rad, 0.05 m)"));
            }
        }
        Ok(())
    }
}

/// Moves a round robot of radius `radius` in the square `[0, size]^2` by one action, with the
/// given errors (the turn's, or a forward move's change of heading; and a forward move's
/// length error). Returns the new pose and whether the robot bumped into a wall.
///
/// A turn happens in place and never bumps. A forward move drives `7.5 cm + drive_error`
/// along the new heading; if that would take the robot's body into a wall, it stops where it
/// touches the wall and the move bumps: a robot that faces a wall squarely bumps when the
/// wall is less than `7.5 cm + radius` from its centre.
///
/// ```
/// use pp_envs::create::{Action, Pose, ROBOT_RADIUS, sim::kinematics};
/// let facing = Pose::new(1.32 - ROBOT_RADIUS - 0.07, 0.66, 0.0); // 7 cm from the east wall
/// let (pose, bumped) = kinematics(facing, Action::Forward, 1.32, ROBOT_RADIUS, 0.0, 0.0);
/// assert!(bumped && (pose.x - (1.32 - ROBOT_RADIUS)).abs() < 1e-12);
/// let (pose, bumped) = kinematics(facing, Action::Left, 1.32, ROBOT_RADIUS, 0.0, 0.0);
/// assert!(!bumped && pose.x == facing.x && pose.heading > 0.3);
/// ```
pub fn kinematics(
    pose: Pose,
    action: Action,
    size: f64,
    radius: f64,
    turn_error: f64,
    drive_error: f64,
) -> (Pose, bool) {
    match action {
        Action::Left => (Pose { heading: wrap_angle(pose.heading + TURN_ANGLE + turn_error), ..pose }, false),
        Action::Right => (Pose { heading: wrap_angle(pose.heading - TURN_ANGLE + turn_error), ..pose }, false),
        Action::Forward => {
            let heading = wrap_angle(pose.heading + turn_error);
            let d = (FORWARD_DISTANCE + drive_error).max(0.0);
            let (dy, dx) = heading.sin_cos();
            let (dx, dy) = (d * dx, d * dy);
            let (lo, hi) = (radius, size - radius);
            // The largest fraction of the move that keeps the centre in [lo, hi]^2.
            let mut fraction: f64 = 1.0;
            for (p, delta) in [(pose.x, dx), (pose.y, dy)] {
                let end = p + delta;
                if end > hi {
                    fraction = fraction.min(((hi - p) / delta).max(0.0));
                } else if end < lo {
                    fraction = fraction.min(((lo - p) / delta).max(0.0));
                }
            }
            let bumped = fraction < 1.0;
            let x = (pose.x + fraction * dx).clamp(lo, hi);
            let y = (pose.y + fraction * dy).clamp(lo, hi);
            (Pose { x, y, heading }, bumped)
        }
    }
}

/// The simulated Create of the paper's §3.2 in its 132 cm enclosure: actions
/// [`Action::Left`], [`Action::Right`] (turn 18 degrees in place) and [`Action::Forward`]
/// (drive 7.5 cm), with [`MotionNoise`]; reward 1 for a forward move that does not bump, 0
/// otherwise; a bump terminates the episode (the robot stays touching the wall).
///
/// The observation is the camera's frame after the paper's [`Pipeline`] (1200 values in
/// `[0, 1]` by default); the frame itself is [`frame`](SimCreate::frame), and
/// [`true_state`](Env::true_state) is the pose `[x, y, heading]`. `reset` puts the robot at a
/// uniformly random pose (at least 1 cm from every wall, any heading);
/// [`reset_to`](SimCreate::reset_to) at a given one; [`recover`](Recover::recover) turns it
/// 180 degrees in place and lets the episode go on (the paper's data protocol). There is no
/// time limit: collectors impose one.
///
/// All randomness (poses, motion noise, lighting, pixel noise) comes from one
/// `Xoshiro256PlusPlus`, seeded with 0 at construction and reseeded by `reset(Some(seed))`.
///
/// ```
/// use pp_envs::{Env, check_env};
/// use pp_envs::create::{Action, Pose, SimCreate};
/// let mut robot = SimCreate::new();
/// check_env(&mut robot).unwrap();
/// // 10 cm from the east wall, facing it: the first forward move bumps.
/// robot.reset_to(Pose::new(1.32 - 0.165 - 0.10, 0.66, 0.0))?;
/// assert_eq!(robot.step(Action::Forward.id())?.reward, 1.0);
/// let bump = robot.step(Action::Forward.id())?;
/// assert!(bump.terminated && bump.reward == 0.0);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct SimCreate {
    renderer: Renderer,
    pipeline: Pipeline,
    noise: MotionNoise,
    pose: Option<Pose>,
    active: bool,
    rng: Xoshiro256PlusPlus,
    frame: Option<(Frame, FrameInfo)>,
}

impl Default for SimCreate {
    fn default() -> Self {
        Self::new()
    }
}

impl SimCreate {
    /// The paper's robot: the default camera, enclosure, lighting, pipeline and motion noise.
    pub fn new() -> Self {
        let renderer = Renderer::new(PinholeCamera::default(), Enclosure::default(), Lighting::default())
            .expect("the default camera is valid");
        Self::with_parts(renderer, Pipeline::default(), MotionNoise::default()).expect("the defaults fit together")
    }

    /// A robot with its own camera, scene and lighting (`renderer`), image pipeline and
    /// motion noise. Errors if the pipeline does not take the camera's frame size or a noise
    /// level is negative or implausibly large ([`MotionNoise::check`]).
    pub fn with_parts(renderer: Renderer, pipeline: Pipeline, noise: MotionNoise) -> Result<Self> {
        noise.check()?;
        let camera = renderer.camera();
        if (camera.width, camera.height) != (pipeline.in_width(), pipeline.in_height()) {
            return Err(EnvError::invalid(
                "pipeline input size",
                (pipeline.in_width(), pipeline.in_height()),
                "the camera's frame size",
            ));
        }
        Ok(Self {
            renderer,
            pipeline,
            noise,
            pose: None,
            active: false,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            frame: None,
        })
    }

    /// The current pose (`None` before the first reset).
    pub fn pose(&self) -> Option<Pose> {
        self.pose
    }
    /// The last camera frame (`None` before the first reset).
    pub fn frame(&self) -> Option<&Frame> {
        self.frame.as_ref().map(|(f, _)| f)
    }
    /// What the renderer knows about the last frame: light level, exposure, wall in view.
    pub fn frame_info(&self) -> Option<FrameInfo> {
        self.frame.as_ref().map(|&(_, i)| i)
    }
    /// The pose and frame information of the last observation, for experiments.
    pub fn record(&self) -> Option<FrameRecord> {
        Some(FrameRecord { pose: self.pose?, info: self.frame_info()? })
    }
    /// The renderer (camera, enclosure, lighting); [`Renderer::render_clean`] draws any pose.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }
    /// The renderer, mutably (rendering uses scratch space).
    pub fn renderer_mut(&mut self) -> &mut Renderer {
        &mut self.renderer
    }
    /// The image pipeline.
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }
    /// The motion noise.
    pub fn noise(&self) -> MotionNoise {
        self.noise
    }
    /// Side of the enclosure, m.
    pub fn size(&self) -> f64 {
        self.renderer.enclosure().size
    }

    /// Whether the robot's centre may be at `(x, y)`: its body inside the enclosure.
    pub fn is_free(&self, x: f64, y: f64) -> bool {
        let (lo, hi) = (ROBOT_RADIUS, self.size() - ROBOT_RADIUS);
        (lo..=hi).contains(&x) && (lo..=hi).contains(&y)
    }

    /// Starts an episode at `pose`, keeping the random stream, and returns the observation.
    /// Errors if a value is not finite or the robot's body would not be inside the enclosure.
    pub fn reset_to(&mut self, pose: Pose) -> Result<Vec<f64>> {
        if ![pose.x, pose.y, pose.heading].iter().all(|v| v.is_finite()) || !self.is_free(pose.x, pose.y) {
            return Err(EnvError::invalid("pose", pose, "finite, with the robot's body inside the enclosure"));
        }
        self.pose = Some(Pose { heading: wrap_angle(pose.heading), ..pose });
        self.active = true;
        self.observe()
    }

    fn observe(&mut self) -> Result<Vec<f64>> {
        let pose = self.pose.ok_or(EnvError::NeedsReset)?;
        let (frame, info) = self.renderer.render(pose, &mut self.rng);
        let obs = self.pipeline.process(&frame)?;
        self.frame = Some((frame, info));
        Ok(obs)
    }

    fn normal(&mut self, sd: f64) -> f64 {
        let n: f64 = StandardNormal.sample(&mut self.rng);
        sd * n
    }
}

impl Env for SimCreate {
    fn n_actions(&self) -> usize {
        Action::ALL.len()
    }

    fn n_features(&self) -> usize {
        self.pipeline.output_len()
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        let margin = 0.01;
        let (lo, hi) = (ROBOT_RADIUS + margin, self.size() - ROBOT_RADIUS - margin);
        let x = self.rng.random_range(lo..hi);
        let y = self.rng.random_range(lo..hi);
        let heading = self.rng.random_range(-PI..PI);
        self.reset_to(Pose::new(x, y, heading))
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        check_action(action, self.n_actions())?;
        let pose = match (self.pose, self.active) {
            (Some(pose), true) => pose,
            _ => return Err(EnvError::NeedsReset),
        };
        let action = Action::ALL[action];
        let (turn_error, drive_error) = match action {
            Action::Forward => (self.normal(self.noise.drift_sd), self.normal(self.noise.drive_sd)),
            _ => (self.normal(self.noise.turn_sd), 0.0),
        };
        let (pose, bumped) = kinematics(pose, action, self.size(), ROBOT_RADIUS, turn_error, drive_error);
        self.pose = Some(pose);
        self.active = !bumped;
        let obs = self.observe()?;
        let reward = if action == Action::Forward && !bumped { 1.0 } else { 0.0 };
        Ok(Step { obs, reward, terminated: bumped, truncated: false })
    }

    fn true_state(&self) -> Option<Vec<f64>> {
        self.pose.map(|p| p.to_array().to_vec())
    }
}

impl Recover for SimCreate {
    /// Turns 180 degrees in place (with the turning noise of one turn) and goes on.
    fn recover(&mut self) -> Result<Vec<f64>> {
        let pose = self.pose.ok_or(EnvError::NeedsReset)?;
        let error = self.normal(self.noise.turn_sd);
        self.pose = Some(Pose { heading: wrap_angle(pose.heading + PI + error), ..pose });
        self.active = true;
        self.observe()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check_env;
    use crate::create::{ARENA_SIZE, wall_ahead};

    #[test]
    fn passes_check_env() {
        check_env(&mut SimCreate::new()).unwrap();
    }

    #[test]
    fn forward_bumps_exactly_when_the_wall_is_closer_than_a_move_plus_the_radius() {
        let size = ARENA_SIZE;
        for (gap, bumps) in [(0.074, true), (0.076, false)] {
            for (heading, x, y) in [
                (0.0, size - ROBOT_RADIUS - gap, 0.66),
                (PI, ROBOT_RADIUS + gap, 0.66),
                (PI / 2.0, 0.66, size - ROBOT_RADIUS - gap),
                (-PI / 2.0, 0.66, ROBOT_RADIUS + gap),
            ] {
                let start = Pose::new(x, y, heading);
                let (end, bumped) = kinematics(start, Action::Forward, size, ROBOT_RADIUS, 0.0, 0.0);
                assert_eq!(bumped, bumps, "gap {gap} heading {heading}");
                let moved = (end.x - x).hypot(end.y - y);
                let expected = if bumps { gap } else { FORWARD_DISTANCE };
                assert!((moved - expected).abs() < 1e-12, "moved {moved}");
            }
        }
    }

    #[test]
    fn a_glancing_move_along_a_wall_bumps_only_if_it_reaches_it() {
        // Parallel to the north wall and touching it: free to drive along it.
        let along = Pose::new(0.66, ARENA_SIZE - ROBOT_RADIUS, 0.0);
        assert!(!kinematics(along, Action::Forward, ARENA_SIZE, ROBOT_RADIUS, 0.0, 0.0).1);
        // Into the corner at 45 degrees: stops at the first wall it touches.
        let corner = Pose::new(ARENA_SIZE - ROBOT_RADIUS - 0.03, ARENA_SIZE - ROBOT_RADIUS - 0.01, PI / 4.0);
        let (end, bumped) = kinematics(corner, Action::Forward, ARENA_SIZE, ROBOT_RADIUS, 0.0, 0.0);
        assert!(bumped && (end.y - (ARENA_SIZE - ROBOT_RADIUS)).abs() < 1e-12 && end.x < ARENA_SIZE - ROBOT_RADIUS);
    }

    #[test]
    fn turning_keeps_the_position_and_turns_18_degrees() {
        let mut robot =
            SimCreate::with_parts(SimCreate::new().renderer.clone(), Pipeline::default(), MotionNoise::none()).unwrap();
        let start = Pose::new(0.5, 0.7, 0.1);
        robot.reset_to(start).unwrap();
        let step = robot.step(Action::Left.id()).unwrap();
        assert_eq!((step.reward, step.terminated), (0.0, false));
        let pose = robot.pose().unwrap();
        assert_eq!((pose.x, pose.y), (start.x, start.y));
        assert!((pose.heading - 0.1 - TURN_ANGLE).abs() < 1e-12);
        robot.step(Action::Right.id()).unwrap();
        robot.step(Action::Right.id()).unwrap();
        assert!((robot.pose().unwrap().heading - 0.1 + TURN_ANGLE).abs() < 1e-12);
    }

    #[test]
    fn a_bump_ends_the_episode_until_reset_or_recover() {
        let mut robot = SimCreate::new();
        robot.reset_to(Pose::new(ARENA_SIZE - ROBOT_RADIUS - 0.02, 0.66, 0.0)).unwrap();
        let step = robot.step(Action::Forward.id()).unwrap();
        assert!(step.terminated && step.reward == 0.0);
        assert!(matches!(robot.step(0), Err(EnvError::NeedsReset)));
        let before = robot.pose().unwrap();
        robot.recover().unwrap();
        let after = robot.pose().unwrap();
        assert_eq!((after.x, after.y), (before.x, before.y));
        assert!((wrap_angle(after.heading - before.heading).abs() - PI).abs() < 0.2);
        // Facing away from the wall now: driving works.
        assert_eq!(robot.step(Action::Forward.id()).unwrap().reward, 1.0);
    }

    #[test]
    fn resets_put_the_robot_anywhere_inside() {
        let mut robot = SimCreate::new();
        let mut far = 0;
        for seed in 0..200 {
            robot.reset(Some(seed)).unwrap();
            let p = robot.pose().unwrap();
            assert!(robot.is_free(p.x, p.y));
            far += usize::from(wall_ahead(p, ARENA_SIZE).distance > 0.8);
        }
        assert!((20..180).contains(&far), "{far}");
    }

    #[test]
    fn invalid_poses_and_parts_are_errors() {
        let mut robot = SimCreate::new();
        assert!(robot.reset_to(Pose::new(0.1, 0.66, 0.0)).is_err());
        assert!(robot.reset_to(Pose::new(f64::NAN, 0.66, 0.0)).is_err());
        assert!(matches!(robot.step(0), Err(EnvError::NeedsReset)));
        let small = Pipeline::new(crate::create::PipelineParams::default().in_width(80)).unwrap();
        assert!(SimCreate::with_parts(robot.renderer.clone(), small, MotionNoise::default()).is_err());
        let noisy = MotionNoise::default().turn_sd(-1.0);
        assert!(SimCreate::with_parts(robot.renderer.clone(), Pipeline::default(), noisy).is_err());
    }

    #[test]
    fn motion_noise_json_validates() {
        let noise = MotionNoise::default().drive_sd(0.01);
        let json = serde_json::to_string(&noise).unwrap();
        assert_eq!(serde_json::from_str::<MotionNoise>(&json).unwrap(), noise);
        assert_eq!(serde_json::from_str::<MotionNoise>("{}").unwrap(), MotionNoise::default());
        for (bad, needle) in
            [(r#"{"turn_sd":-1}"#, "turn_sd"), (r#"{"drive_sd":1}"#, "drive_sd"), (r#"{"drift_sd":0.6}"#, "drift_sd")]
        {
            let err = serde_json::from_str::<MotionNoise>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
        assert!(serde_json::from_str::<MotionNoise>(r#"{"turn":0.1}"#).is_err());
    }
}
