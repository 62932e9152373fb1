//! Camera frames, the [`Camera`] trait, and the pinhole [`Renderer`] of the simulated robot's
//! webcam.
//!
//! The renderer draws what a webcam on the robot sees in the enclosure: the inner faces of
//! four walls of finite height standing on a carpeted floor, in perspective, and above them
//! the room beyond (its walls and its floor, a few metres away). The camera sits above the
//! walls' top edge (an independent prototype found that a camera below it sees nothing but
//! wall close to the wall, where collisions are decided), pitched slightly down, and the
//! robot's own front covers the bottom rows.
//!
//! Every pixel's ray is fixed in the robot's frame, so it is computed once; a frame then costs
//! one rotation and one 2-D exit test against the enclosure's square per pixel (and, for rays
//! that pass above the walls, one against the room's), which is exact for the pitched camera
//! and takes well under a millisecond for 160 x 120 pixels (see `benches/render.rs`).
//!
//! Lighting varies per frame like a cheap webcam's: the room's light level is log-normal
//! around 1, and the camera's auto-exposure meters the frame and compensates part of it, with
//! some jitter of its own; then each pixel gets sensor noise and is quantised to 8 bits.
//! Without the auto-exposure the lighting and the amount of (bright) wall in view mix in the
//! leading principal components.
use super::Pose;
use crate::error::{EnvError, Result};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// An 8-bit RGB image, row-major, the three channels of a pixel next to each other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl Frame {
    /// A frame from `width * height * 3` bytes (row-major `R, G, B` triples). Errors if a size
    /// is 0 or the byte count does not match.
    ///
    /// ```
    /// use pp_envs::create::Frame;
    /// let f = Frame::new(2, 1, vec![255, 0, 0, 0, 0, 255])?;
    /// assert_eq!(f.pixel(1, 0), Some([0, 0, 255]));
    /// assert!(Frame::new(2, 2, vec![0; 3]).is_err());
    /// # Ok::<(), pp_envs::EnvError>(())
    /// ```
    pub fn new(width: usize, height: usize, data: Vec<u8>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(EnvError::invalid("frame size", (width, height), "at least 1 x 1 pixel"));
        }
        if width.checked_mul(height).and_then(|n| n.checked_mul(3)) != Some(data.len()) {
            return Err(EnvError::invalid("frame data length", data.len(), "width * height * 3 bytes"));
        }
        Ok(Self { width, height, data })
    }
    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
    /// The bytes, row-major `R, G, B` triples.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    /// The bytes, consuming the frame.
    pub fn into_data(self) -> Vec<u8> {
        self.data
    }
    /// The pixel in column `x` and row `y` (row 0 at the top), if it exists.
    pub fn pixel(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = 3 * (y * self.width + x);
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }
    /// The frame in greyscale, one byte per pixel (row-major): the luma
    /// `Y = 0.299 R + 0.587 G + 0.114 B` (ITU-R BT.601) in integer arithmetic,
    /// `(77 R + 150 G + 29 B + 128) / 256`, so white stays 255 and black 0.
    ///
    /// ```
    /// use pp_envs::create::Frame;
    /// let f = Frame::new(4, 1, vec![255, 255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 0])?; // white, red, green, black
    /// assert_eq!(f.grey(), vec![255, 77, 149, 0]);
    /// # Ok::<(), pp_envs::EnvError>(())
    /// ```
    pub fn grey(&self) -> Vec<u8> {
        self.data
            .chunks_exact(3)
            .map(|p| {
                let y = 77 * u32::from(p[0]) + 150 * u32::from(p[1]) + 29 * u32::from(p[2]) + 128;
                // At most (256 * 255 + 128) / 256 = 255.
                u8::try_from(y >> 8).unwrap_or(u8::MAX)
            })
            .collect()
    }
}

/// A source of camera frames: a real webcam, or a simulated one.
///
/// Implement it for your webcam (for example over the `nokhwa` or `v4l` crates) to run
/// [`Create`](super::Create) on hardware; report capture failures as
/// [`EnvError::Device`] or [`EnvError::Io`]. The frames should be 160 x 120 for the paper's
/// [`Pipeline`](super::Pipeline), which checks the size.
///
/// ```
/// use pp_envs::create::{Camera, Frame};
/// /// A camera that always sees grey.
/// struct Grey;
/// impl Camera for Grey {
///     fn capture(&mut self) -> Result<Frame, pp_envs::EnvError> {
///         Frame::new(160, 120, vec![128; 160 * 120 * 3])
///     }
/// }
/// assert_eq!(Grey.capture()?.width(), 160);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub trait Camera {
    /// Takes a picture now.
    fn capture(&mut self) -> Result<Frame>;
}

impl<C: Camera + ?Sized> Camera for &mut C {
    fn capture(&mut self) -> Result<Frame> {
        (**self).capture()
    }
}

impl<C: Camera + ?Sized> Camera for Box<C> {
    fn capture(&mut self) -> Result<Frame> {
        (**self).capture()
    }
}

/// The webcam's intrinsics and mounting on the robot: a parameter type, checked by
/// [`Renderer::new`] (and by deserialisation, where left-out fields take the defaults).
///
/// The defaults are those of the prototype that worked: a 160 x 120 camera with a 58 degree
/// horizontal field of view, 45 cm above the floor (above the 40 cm walls), pitched 12 degrees
/// down, above the robot's centre, with the robot's front covering up to the bottom 20 rows.
///
/// ```
/// use pp_envs::create::PinholeCamera;
/// let camera = PinholeCamera::default().pitch(0.3).body_rows(10);
/// assert!(camera.check().is_ok());
/// assert!(PinholeCamera::default().horizontal_fov(0.0).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PinholeCameraRepr", into = "PinholeCameraRepr")]
pub struct PinholeCamera {
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) horizontal_fov: f64,
    pub(crate) mount_height: f64,
    pub(crate) pitch: f64,
    pub(crate) forward_offset: f64,
    pub(crate) body_rows: usize,
}

/// The serialised form of [`PinholeCamera`] (every field optional, defaulting to [`PinholeCamera::default`]).
#[derive(Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PinholeCameraRepr {
    width: usize,
    height: usize,
    horizontal_fov: f64,
    mount_height: f64,
    pitch: f64,
    forward_offset: f64,
    body_rows: usize,
}

impl Default for PinholeCameraRepr {
    fn default() -> Self {
        PinholeCamera::default().into()
    }
}

impl TryFrom<PinholeCameraRepr> for PinholeCamera {
    type Error = EnvError;
    fn try_from(r: PinholeCameraRepr) -> Result<Self> {
        let value = Self {
            width: r.width,
            height: r.height,
            horizontal_fov: r.horizontal_fov,
            mount_height: r.mount_height,
            pitch: r.pitch,
            forward_offset: r.forward_offset,
            body_rows: r.body_rows,
        };
        value.check()?;
        Ok(value)
    }
}

impl From<PinholeCamera> for PinholeCameraRepr {
    fn from(v: PinholeCamera) -> Self {
        Self {
            width: v.width,
            height: v.height,
            horizontal_fov: v.horizontal_fov,
            mount_height: v.mount_height,
            pitch: v.pitch,
            forward_offset: v.forward_offset,
            body_rows: v.body_rows,
        }
    }
}

impl Default for PinholeCamera {
    fn default() -> Self {
        Self {
            width: 160,
            height: 120,
            horizontal_fov: 58f64.to_radians(),
            mount_height: 0.45,
            pitch: 12f64.to_radians(),
            forward_offset: 0.0,
            body_rows: 20,
        }
    }
}

impl PinholeCamera {
    /// Sets the image width, pixels, 1 to 4096 (default 160).
    #[must_use]
    pub fn width(mut self, width: usize) -> Self {
        self.width = width;
        self
    }
    /// Sets the image height, pixels, 1 to 4096 (default 120).
    #[must_use]
    pub fn height(mut self, height: usize) -> Self {
        self.height = height;
        self
    }
    /// Sets the horizontal field of view, radians, in `(0, 3)` (default 58 degrees).
    #[must_use]
    pub fn horizontal_fov(mut self, horizontal_fov: f64) -> Self {
        self.horizontal_fov = horizontal_fov;
        self
    }
    /// Sets the height of the optical centre above the floor, m, positive (default 0.45).
    #[must_use]
    pub fn mount_height(mut self, mount_height: f64) -> Self {
        self.mount_height = mount_height;
        self
    }
    /// Sets the downward pitch of the optical axis, radians, in `(-1.5, 1.5)` (default 12 degrees).
    #[must_use]
    pub fn pitch(mut self, pitch: f64) -> Self {
        self.pitch = pitch;
        self
    }
    /// Sets how far ahead of the robot's centre the camera sits, m; it must stay inside the
    /// robot, `|offset| <` [`ROBOT_RADIUS`](super::ROBOT_RADIUS) (default 0).
    #[must_use]
    pub fn forward_offset(mut self, forward_offset: f64) -> Self {
        self.forward_offset = forward_offset;
        self
    }
    /// Sets how many bottom rows the robot's own front covers at the image's centre column (a
    /// shallow arc, half as many at the sides), at most the height; 0 for none (default 20).
    #[must_use]
    pub fn body_rows(mut self, body_rows: usize) -> Self {
        self.body_rows = body_rows;
        self
    }

    /// The focal length in pixels, `(width / 2) / tan(horizontal_fov / 2)`.
    pub fn focal_length(&self) -> f64 {
        self.width as f64 / 2.0 / (self.horizontal_fov / 2.0).tan()
    }

    /// Checks every field against the range its setter states.
    pub fn check(&self) -> Result<()> {
        let robot_radius = super::ROBOT_RADIUS;
        if self.width == 0 || self.height == 0 || self.width > 4096 || self.height > 4096 {
            return Err(EnvError::invalid(
                "camera size",
                (self.width, self.height),
                "between 1 and 4096 pixels a side",
            ));
        }
        if !(self.horizontal_fov > 0.0 && self.horizontal_fov < 3.0) {
            return Err(EnvError::invalid("horizontal_fov", self.horizontal_fov, "in (0, 3) radians"));
        }
        if !(self.mount_height > 0.0 && self.mount_height.is_finite()) {
            return Err(EnvError::invalid("mount_height", self.mount_height, "positive and finite (m)"));
        }
        if self.pitch.is_nan() || self.pitch.abs() >= 1.5 {
            return Err(EnvError::invalid("pitch", self.pitch, "in (-1.5, 1.5) radians"));
        }
        if self.forward_offset.is_nan() || self.forward_offset.abs() >= robot_radius {
            return Err(EnvError::invalid(
                "forward_offset",
                self.forward_offset,
                "inside the robot (|offset| < radius)",
            ));
        }
        if self.body_rows > self.height {
            return Err(EnvError::invalid("body_rows", self.body_rows, "at most the image height"));
        }
        Ok(())
    }
}

/// The enclosure and the room around it: a parameter type, checked by [`Renderer::new`] (and
/// by deserialisation, where left-out fields take the defaults).
///
/// ```
/// use pp_envs::create::Enclosure;
/// assert!(Enclosure::default().room_size(8.0).check().is_ok());
/// assert!(Enclosure::default().room_size(1.0).check().is_err()); // smaller than the enclosure
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "EnclosureRepr", into = "EnclosureRepr")]
pub struct Enclosure {
    pub(crate) size: f64,
    pub(crate) wall_height: f64,
    pub(crate) room_size: f64,
}

/// The serialised form of [`Enclosure`] (every field optional, defaulting to [`Enclosure::default`]).
#[derive(Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct EnclosureRepr {
    size: f64,
    wall_height: f64,
    room_size: f64,
}

impl Default for EnclosureRepr {
    fn default() -> Self {
        Enclosure::default().into()
    }
}

impl TryFrom<EnclosureRepr> for Enclosure {
    type Error = EnvError;
    fn try_from(r: EnclosureRepr) -> Result<Self> {
        let value = Self { size: r.size, wall_height: r.wall_height, room_size: r.room_size };
        value.check()?;
        Ok(value)
    }
}

impl From<Enclosure> for EnclosureRepr {
    fn from(v: Enclosure) -> Self {
        Self { size: v.size, wall_height: v.wall_height, room_size: v.room_size }
    }
}

impl Default for Enclosure {
    /// The paper's 132 cm square with the prototype's 40 cm walls, in a 6 m room.
    fn default() -> Self {
        Self { size: super::ARENA_SIZE, wall_height: super::WALL_HEIGHT, room_size: 6.0 }
    }
}

impl Enclosure {
    /// Sets the side of the square enclosure, m, finite and wider than the robot (default
    /// [`ARENA_SIZE`](super::ARENA_SIZE), 1.32).
    #[must_use]
    pub fn size(mut self, size: f64) -> Self {
        self.size = size;
        self
    }
    /// Sets the height of its walls, m, positive (default [`WALL_HEIGHT`](super::WALL_HEIGHT), 0.40).
    #[must_use]
    pub fn wall_height(mut self, wall_height: f64) -> Self {
        self.wall_height = wall_height;
        self
    }
    /// Sets the side of the square room around it (same centre), m, larger than the enclosure;
    /// its walls are seen above the enclosure's (default 6).
    #[must_use]
    pub fn room_size(mut self, room_size: f64) -> Self {
        self.room_size = room_size;
        self
    }

    /// Checks every field against the range its setter states.
    pub fn check(&self) -> Result<()> {
        let robot_radius = super::ROBOT_RADIUS;
        if !(self.size > 2.0 * robot_radius && self.size.is_finite()) {
            return Err(EnvError::invalid("enclosure size", self.size, "finite and wider than the robot (m)"));
        }
        if !(self.wall_height > 0.0 && self.wall_height.is_finite()) {
            return Err(EnvError::invalid("wall_height", self.wall_height, "positive and finite (m)"));
        }
        if !(self.room_size > self.size && self.room_size.is_finite()) {
            return Err(EnvError::invalid("room_size", self.room_size, "finite and larger than the enclosure (m)"));
        }
        Ok(())
    }
}

/// How the light level varies between frames, and the sensor's noise.
///
/// Per frame the room's light is `L = exp(room_sd * n1)`; the auto-exposure meters the
/// frame's mean brightness `m` (under light `L`) and sets the gain
/// `g = (target / m)^compensation * exp(jitter_sd * n2)` (`n1, n2` standard normal), so the
/// scene is recorded at the *exposure* `e = g * L`: `compensation = 1` removes the light's
/// variation entirely, 0 leaves it. Each channel of each pixel then gets zero-mean triangular
/// noise of standard deviation `pixel_noise` (in units of the full scale) and is quantised to
/// 8 bits.
///
/// A parameter type, checked by [`Renderer::new`] (and by deserialisation, where left-out
/// fields take the defaults).
///
/// ```
/// use pp_envs::create::Lighting;
/// assert!(Lighting::default().room_sd(0.5).compensation(0.5).check().is_ok());
/// assert!(Lighting::default().compensation(1.5).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LightingRepr", into = "LightingRepr")]
pub struct Lighting {
    room_sd: f64,
    compensation: f64,
    target: f64,
    jitter_sd: f64,
    pixel_noise: f64,
}

/// The serialised form of [`Lighting`] (every field optional, defaulting to [`Lighting::default`]).
#[derive(Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct LightingRepr {
    room_sd: f64,
    compensation: f64,
    target: f64,
    jitter_sd: f64,
    pixel_noise: f64,
}

impl Default for LightingRepr {
    fn default() -> Self {
        Lighting::default().into()
    }
}

impl TryFrom<LightingRepr> for Lighting {
    type Error = EnvError;
    fn try_from(r: LightingRepr) -> Result<Self> {
        let value = Self {
            room_sd: r.room_sd,
            compensation: r.compensation,
            target: r.target,
            jitter_sd: r.jitter_sd,
            pixel_noise: r.pixel_noise,
        };
        value.check()?;
        Ok(value)
    }
}

impl From<Lighting> for LightingRepr {
    fn from(v: Lighting) -> Self {
        Self {
            room_sd: v.room_sd,
            compensation: v.compensation,
            target: v.target,
            jitter_sd: v.jitter_sd,
            pixel_noise: v.pixel_noise,
        }
    }
}

impl Default for Lighting {
    fn default() -> Self {
        Self { room_sd: 0.3, compensation: 0.8, target: 0.5, jitter_sd: 0.05, pixel_noise: 0.02 }
    }
}

impl Lighting {
    /// Constant light, an exactly compensating auto-exposure, no noise: every frame of a pose
    /// is the same.
    pub fn constant() -> Self {
        Self { room_sd: 0.0, compensation: 0.0, target: 0.5, jitter_sd: 0.0, pixel_noise: 0.0 }
    }

    /// Sets the standard deviation of the log of the room's light level, in `[0, 2]` (default 0.3).
    #[must_use]
    pub fn room_sd(mut self, room_sd: f64) -> Self {
        self.room_sd = room_sd;
        self
    }
    /// Sets how much of the metered brightness the auto-exposure compensates, in `[0, 1]`
    /// (default 0.8).
    #[must_use]
    pub fn compensation(mut self, compensation: f64) -> Self {
        self.compensation = compensation;
        self
    }
    /// Sets the brightness the auto-exposure aims for, in `(0, 1]` (default 0.5).
    #[must_use]
    pub fn target(mut self, target: f64) -> Self {
        self.target = target;
        self
    }
    /// Sets the standard deviation of the log of the auto-exposure's own jitter, in `[0, 2]`
    /// (default 0.05).
    #[must_use]
    pub fn jitter_sd(mut self, jitter_sd: f64) -> Self {
        self.jitter_sd = jitter_sd;
        self
    }
    /// Sets the standard deviation of each pixel's noise, in units of the full scale, in
    /// `[0, 2]` (default 0.02).
    #[must_use]
    pub fn pixel_noise(mut self, pixel_noise: f64) -> Self {
        self.pixel_noise = pixel_noise;
        self
    }

    /// Checks every field against the range its setter states.
    pub fn check(&self) -> Result<()> {
        for (name, v) in [("room_sd", self.room_sd), ("jitter_sd", self.jitter_sd), ("pixel_noise", self.pixel_noise)] {
            if !(0.0..=2.0).contains(&v) {
                return Err(EnvError::invalid(name, v, "in [0, 2]"));
            }
        }
        if !(0.0..=1.0).contains(&self.compensation) {
            return Err(EnvError::invalid("compensation", self.compensation, "in [0, 1]"));
        }
        if !(self.target > 0.0 && self.target <= 1.0) {
            return Err(EnvError::invalid("target", self.target, "in (0, 1]"));
        }
        Ok(())
    }
}

/// What the renderer knows about a frame it drew (for experiments; a learner sees only the
/// pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameInfo {
    /// The room's light level `L` of this frame (1 on average).
    pub room_light: f64,
    /// The exposure `e = g * L` the scene was recorded at: the lighting level of the frame.
    pub exposure: f64,
    /// The fraction of the pixels above the robot's body rows (the rows the paper's crop
    /// keeps) that show the enclosure's walls.
    pub wall_fraction: f64,
    /// The fraction of those pixels that show the inside of the enclosure (its walls or its
    /// floor) rather than the room beyond: with the camera above the walls, this is how much
    /// of the view lies below the walls' top edge, which falls as the robot nears a wall.
    pub enclosure_fraction: f64,
}

/// Draws the robot camera's view of the enclosure; see the [module docs](self).
///
/// ```
/// use pp_envs::create::{Enclosure, Lighting, PinholeCamera, Pose, Renderer};
/// use rand::SeedableRng;
/// let mut renderer = Renderer::new(PinholeCamera::default(), Enclosure::default(), Lighting::default())?;
/// let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
/// // Facing the east wall from the far side: wall from top to bottom of the crop, some floor.
/// let (frame, far) = renderer.render(Pose::new(0.2, 0.66, 0.0), &mut rng);
/// assert_eq!((frame.width(), frame.height()), (160, 120));
/// assert!(far.wall_fraction > 0.4 && far.enclosure_fraction > 0.6);
/// // Close to it: the camera looks over the wall into the room.
/// let (_, near) = renderer.render(Pose::new(1.1, 0.66, 0.0), &mut rng);
/// assert!(near.enclosure_fraction < far.enclosure_fraction - 0.2);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: PinholeCamera,
    enclosure: Enclosure,
    lighting: Lighting,
    /// Per pixel, the ray `(forward, right, up)` in the robot's frame (not normalised).
    rays: Vec<[f32; 3]>,
    /// Per column, the first row of the robot's body.
    body_top: Vec<usize>,
    /// Per pixel, the linear radiance under unit light.
    radiance: Vec<[f32; 3]>,
}

/// Relative brightness of the enclosure's inner faces (east, north, west, south): light from
/// one side of the room.
const FACE_LIGHT: [f32; 4] = [1.0, 0.93, 0.85, 0.93];
/// The same for the room's walls.
const ROOM_LIGHT: [f32; 4] = [1.0, 0.96, 0.92, 0.96];
/// Standard deviation of the triangular noise `a + b - 1` of two uniforms on `(0, 1)`.
const TRIANGULAR_SD: f32 = 0.408_248_3;

impl Renderer {
    /// A renderer for `camera` in `enclosure` under `lighting`. Errors for out-of-range
    /// parameters (sizes 0 or above 4096, a field of view outside `(0, 3)`, a camera not above
    /// the floor or outside the robot, negative noise levels, compensation outside `[0, 1]`).
    pub fn new(camera: PinholeCamera, enclosure: Enclosure, lighting: Lighting) -> Result<Self> {
        camera.check()?;
        enclosure.check()?;
        lighting.check()?;
        let (w, h) = (camera.width, camera.height);
        let f = camera.focal_length();
        let (sp, cp) = camera.pitch.sin_cos();
        let mut rays = Vec::with_capacity(w * h);
        for v in 0..h {
            let yc = (v as f64 + 0.5 - h as f64 / 2.0) / f;
            for u in 0..w {
                let xc = (u as f64 + 0.5 - w as f64 / 2.0) / f;
                rays.push([(cp - yc * sp) as f32, xc as f32, (-sp - yc * cp) as f32]);
            }
        }
        let body_top = (0..w)
            .map(|u| {
                let s = (u as f64 + 0.5) / w as f64 * 2.0 - 1.0;
                h - (camera.body_rows as f64 * (1.0 - 0.5 * s * s)).round() as usize
            })
            .collect();
        Ok(Self { camera, enclosure, lighting, rays, body_top, radiance: vec![[0.0; 3]; w * h] })
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }
    /// The enclosure.
    pub fn enclosure(&self) -> &Enclosure {
        &self.enclosure
    }
    /// The lighting model.
    pub fn lighting(&self) -> &Lighting {
        &self.lighting
    }

    /// Renders the view from `pose` under a random light level, with auto-exposure jitter and
    /// pixel noise drawn from `rng`.
    pub fn render<R: Rng + ?Sized>(&mut self, pose: Pose, rng: &mut R) -> (Frame, FrameInfo) {
        let n1: f64 = StandardNormal.sample(rng);
        let n2: f64 = StandardNormal.sample(rng);
        let room = (self.lighting.room_sd * n1).exp();
        let jitter = (self.lighting.jitter_sd * n2).exp();
        self.render_at(pose, room, jitter, Some(rng))
    }

    /// Renders the view from `pose` at the average light level, without jitter or noise (for
    /// pictures and thumbnails).
    pub fn render_clean(&mut self, pose: Pose) -> (Frame, FrameInfo) {
        self.render_at::<rand::rngs::Xoshiro256PlusPlus>(pose, 1.0, 1.0, None)
    }

    fn render_at<R: Rng + ?Sized>(
        &mut self,
        pose: Pose,
        room: f64,
        jitter: f64,
        noise: Option<&mut R>,
    ) -> (Frame, FrameInfo) {
        let (wall_pixels, inside_pixels, counted) = self.trace_all(pose);
        let n = self.radiance.len();
        let meter = self.radiance.iter().map(|p| (p[0] + p[1] + p[2]) as f64).sum::<f64>() / (3 * n) as f64;
        let lighting = &self.lighting;
        let gain = (lighting.target / (room * meter).max(1e-6)).powf(lighting.compensation) * jitter;
        let exposure = gain * room;
        let mut data = vec![0u8; 3 * n];
        let e = exposure as f32;
        match noise {
            Some(rng) if lighting.pixel_noise > 0.0 => {
                let scale = lighting.pixel_noise as f32 / TRIANGULAR_SD;
                for (out, p) in data.chunks_exact_mut(3).zip(&self.radiance) {
                    // Six 10-bit uniforms from one draw: two per channel.
                    let bits = rng.next_u64();
                    let tri = |k: u32| {
                        let x = ((bits >> k) & 0x3ff) as f32;
                        let y = ((bits >> (k + 10)) & 0x3ff) as f32;
                        (x + y + 1.0) / 1024.0 - 1.0
                    };
                    let noise = [tri(0), tri(20), tri(40)];
                    for c in 0..3 {
                        out[c] = quantise(e * p[c] + scale * noise[c]);
                    }
                }
            }
            _ => {
                for (out, p) in data.chunks_exact_mut(3).zip(&self.radiance) {
                    for c in 0..3 {
                        out[c] = quantise(e * p[c]);
                    }
                }
            }
        }
        let frame = Frame { width: self.camera.width, height: self.camera.height, data };
        let fraction = |k: usize| if counted == 0 { 0.0 } else { k as f64 / counted as f64 };
        let info = FrameInfo {
            room_light: room,
            exposure,
            wall_fraction: fraction(wall_pixels),
            enclosure_fraction: fraction(inside_pixels),
        };
        (frame, info)
    }

    /// The scene as seen from `pose`.
    fn scene(&self, pose: Pose) -> Scene {
        let (s, c) = pose.heading.sin_cos();
        Scene {
            cx: (pose.x + self.camera.forward_offset * c) as f32,
            cy: (pose.y + self.camera.forward_offset * s) as f32,
            sin: s as f32,
            cos: c as f32,
            height: self.camera.mount_height as f32,
            size: self.enclosure.size as f32,
            wall_height: self.enclosure.wall_height as f32,
            inv_wall_height: (1.0 / self.enclosure.wall_height) as f32,
            margin: ((self.enclosure.room_size - self.enclosure.size) / 2.0) as f32,
        }
    }

    /// Fills `self.radiance`; returns the counts of wall pixels, of pixels inside the
    /// enclosure and of all pixels above the body rows.
    fn trace_all(&mut self, pose: Pose) -> (usize, usize, usize) {
        let (w, h) = (self.camera.width, self.camera.height);
        let scene = self.scene(pose);
        let counted_rows = h - self.camera.body_rows;
        let (mut walls, mut inside) = (0, 0);
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                if v >= self.body_top[u] {
                    self.radiance[i] = if v == self.body_top[u] { [0.45, 0.45, 0.48] } else { [0.16, 0.16, 0.18] };
                    continue;
                }
                let (colour, surface) = scene.ray(self.rays[i]);
                self.radiance[i] = colour;
                if v < counted_rows {
                    walls += usize::from(surface == Surface::Wall);
                    inside += usize::from(matches!(surface, Surface::Wall | Surface::Floor));
                }
            }
        }
        (walls, inside, counted_rows * w)
    }

    /// What each row of column `u` shows from `pose` (`None`: the robot's body).
    #[cfg(test)]
    fn surfaces(&self, pose: Pose, u: usize) -> Vec<Option<Surface>> {
        let scene = self.scene(pose);
        let w = self.camera.width;
        (0..self.camera.height).map(|v| (v < self.body_top[u]).then(|| scene.ray(self.rays[v * w + u]).1)).collect()
    }
}

fn quantise(v: f32) -> u8 {
    (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

/// What a pixel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Surface {
    Floor,
    Wall,
    RoomFloor,
    RoomWall,
}

/// The scene as one frame sees it, in `f32`.
struct Scene {
    cx: f32,
    cy: f32,
    sin: f32,
    cos: f32,
    height: f32,
    size: f32,
    wall_height: f32,
    inv_wall_height: f32,
    margin: f32,
}

/// Where the ray from `(px, py)` along `(dx, dy)` leaves the square `[lo, hi]^2`: the ray
/// parameter, the wall (0 east, 1 north, 2 west, 3 south) and the coordinate along the wall.
#[inline]
fn exit(px: f32, py: f32, dx: f32, dy: f32, lo: f32, hi: f32) -> (f32, usize, f32) {
    let tx = if dx > 0.0 {
        (hi - px) / dx
    } else if dx < 0.0 {
        (lo - px) / dx
    } else {
        f32::INFINITY
    };
    let ty = if dy > 0.0 {
        (hi - py) / dy
    } else if dy < 0.0 {
        (lo - py) / dy
    } else {
        f32::INFINITY
    };
    if tx < ty {
        (tx, if dx > 0.0 { 0 } else { 2 }, py + tx * dy)
    } else {
        (ty, if dy > 0.0 { 1 } else { 3 }, px + ty * dx)
    }
}

/// `floor` without a library call (the baseline x86-64 target has no rounding instruction).
#[inline]
fn floor_i32(v: f32) -> i32 {
    let i = v as i32;
    if (i as f32) > v { i - 1 } else { i }
}

/// The fractional part `v - floor(v)`, in `[0, 1)`.
#[inline]
fn fract(v: f32) -> f32 {
    v - floor_i32(v) as f32
}

/// A hash of the cells `floor(a)`, `floor(b)` and a salt to `[0, 1)`.
#[inline]
fn hash(a: f32, b: f32, salt: u32) -> f32 {
    let mut h = (floor_i32(a) as u32).wrapping_mul(0x8da6_b343)
        ^ (floor_i32(b) as u32).wrapping_mul(0xd816_3841)
        ^ salt.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h >> 8) as f32 / 16_777_216.0
}

fn scale(c: [f32; 3], k: f32) -> [f32; 3] {
    [c[0] * k, c[1] * k, c[2] * k]
}

impl Scene {
    /// The radiance seen along a pixel's ray `(forward, right, up)` in the robot's frame.
    #[inline]
    fn ray(&self, [f, r, up]: [f32; 3]) -> ([f32; 3], Surface) {
        self.trace(f * self.cos + r * self.sin, f * self.sin - r * self.cos, up)
    }

    /// The radiance seen along a ray and the surface it comes from.
    #[inline]
    fn trace(&self, dx: f32, dy: f32, up: f32) -> ([f32; 3], Surface) {
        let (t, wall, along) = exit(self.cx, self.cy, dx, dy, 0.0, self.size);
        let z = self.height + t * up;
        if z < 0.0 {
            let tf = self.height / -up;
            return (carpet(self.cx + tf * dx, self.cy + tf * dy), Surface::Floor);
        }
        if z <= self.wall_height {
            return (self.wall(wall, along, z), Surface::Wall);
        }
        let (t, wall, along) = exit(self.cx, self.cy, dx, dy, -self.margin, self.size + self.margin);
        let z = self.height + t * up;
        if z < 0.0 {
            let tf = self.height / -up;
            return (boards(self.cx + tf * dx, self.cy + tf * dy), Surface::RoomFloor);
        }
        (room_wall(wall, along, z), Surface::RoomWall)
    }

    /// The inner face of the enclosure's wall `k`: painted panels 44 cm wide with a faint
    /// grain, a shadow line at the floor and the plywood's edge along the top.
    #[inline]
    fn wall(&self, k: usize, along: f32, z: f32) -> [f32; 3] {
        if z > self.wall_height - 0.012 {
            return scale([0.62, 0.52, 0.40], FACE_LIGHT[k]);
        }
        let mut light = FACE_LIGHT[k] * (0.9 + 0.1 * z * self.inv_wall_height);
        light *= 0.96 + 0.08 * hash(along * (1.0 / 0.015), k as f32, 3);
        if fract(along * (1.0 / 0.44)) < 0.012 * (1.0 / 0.44) || z < 0.015 {
            light *= 0.7;
        }
        scale([0.85, 0.83, 0.77], light)
    }
}

/// The enclosure's carpet: blue-grey with fine fibres and coarse mottling.
#[inline]
fn carpet(x: f32, y: f32) -> [f32; 3] {
    let k = (0.88 + 0.24 * hash(x * (1.0 / 0.012), y * (1.0 / 0.012), 1))
        * (0.94 + 0.12 * hash(x * (1.0 / 0.15), y * (1.0 / 0.15), 2));
    scale([0.30, 0.32, 0.38], k)
}

/// The room's wooden floor outside the enclosure: 12 cm boards.
#[inline]
fn boards(x: f32, y: f32) -> [f32; 3] {
    let board = y * (1.0 / 0.12);
    let k = 0.9 + 0.2 * hash(board, x * (1.0 / 0.9), 5);
    let k = if fract(board) < 0.05 { 0.75 * k } else { k };
    scale([0.50, 0.41, 0.31], k)
}

/// The room's walls: a light, low-contrast paint above a skirting board.
#[inline]
fn room_wall(k: usize, along: f32, z: f32) -> [f32; 3] {
    if z < 0.08 {
        return scale([0.50, 0.48, 0.45], ROOM_LIGHT[k]);
    }
    scale([0.62, 0.60, 0.56], ROOM_LIGHT[k] * (0.95 + 0.05 * hash(along * (1.0 / 0.5), k as f32, 4)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::create::ARENA_SIZE;
    use rand::SeedableRng;
    use rand::rngs::Xoshiro256PlusPlus;

    fn renderer(lighting: Lighting) -> Renderer {
        Renderer::new(PinholeCamera::default(), Enclosure::default(), lighting).unwrap()
    }

    /// The first row (from the top) of column `u` that shows the enclosure's wall.
    fn wall_top_row(r: &Renderer, pose: Pose, u: usize) -> usize {
        r.surfaces(pose, u).iter().position(|&s| s == Some(Surface::Wall)).unwrap()
    }

    #[test]
    fn the_wall_top_drops_in_the_image_as_the_robot_approaches() {
        let r = renderer(Lighting::constant());
        let rows: Vec<usize> =
            [0.25, 0.6, 0.9, 1.1].iter().map(|&x| wall_top_row(&r, Pose::new(x, ARENA_SIZE / 2.0, 0.0), 80)).collect();
        assert!(rows.windows(2).all(|w| w[0] < w[1]), "{rows:?}");
        // The camera is above the wall, so the top edge stays in the cropped rows.
        assert!(rows[3] < 100, "{rows:?}");
    }

    #[test]
    fn the_top_edge_tilts_with_the_angle_to_the_wall() {
        let r = renderer(Lighting::constant());
        // Turned left of the east wall's normal: the wall's right part is nearer.
        let pose = Pose::new(0.9, ARENA_SIZE / 2.0, 0.4);
        let (left, right) = (wall_top_row(&r, pose, 20), wall_top_row(&r, pose, 140));
        assert!(right > left + 3, "left {left} right {right}");
    }

    #[test]
    fn the_body_covers_the_bottom_rows() {
        let mut r = renderer(Lighting::constant());
        let (frame, _) = r.render_clean(Pose::new(0.66, 0.66, 1.0));
        assert_eq!(frame.pixel(80, 119), Some([41, 41, 46]));
        assert_eq!(frame.pixel(80, 119 - 19), Some([115, 115, 122]));
        assert_ne!(frame.pixel(80, 119 - 20), Some([41, 41, 46]));
    }

    #[test]
    fn exposure_compensates_part_of_the_room_light() {
        let mut r = renderer(Lighting::default().room_sd(0.5).jitter_sd(0.0).compensation(0.5));
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let pose = Pose::new(0.66, 0.66, 0.3);
        for _ in 0..20 {
            let (_, info) = r.render(pose, &mut rng);
            // compensation 0.5: the exposure moves with the square root of the light.
            let clean = r.render_clean(pose).1.exposure;
            assert!((info.exposure / clean - info.room_light.sqrt()).abs() < 1e-9, "{info:?}");
        }
    }

    #[test]
    fn renders_are_seeded() {
        let mut r = renderer(Lighting::default());
        let pose = Pose::new(0.4, 0.5, 2.0);
        let a = r.render(pose, &mut Xoshiro256PlusPlus::seed_from_u64(9));
        let b = r.render(pose, &mut Xoshiro256PlusPlus::seed_from_u64(9));
        let c = r.render(pose, &mut Xoshiro256PlusPlus::seed_from_u64(10));
        assert_eq!(a, b);
        assert_ne!(a.0, c.0);
    }

    #[test]
    fn invalid_parameters_are_errors() {
        let bad = PinholeCamera::default().horizontal_fov(0.0);
        assert!(Renderer::new(bad, Enclosure::default(), Lighting::default()).is_err());
        let bad = Lighting::default().compensation(1.5);
        assert!(Renderer::new(PinholeCamera::default(), Enclosure::default(), bad).is_err());
        let bad = Enclosure::default().room_size(1.0);
        assert!(Renderer::new(PinholeCamera::default(), bad, Lighting::default()).is_err());
    }

    #[test]
    fn config_json_round_trips_and_fills_defaults() {
        let camera = PinholeCamera::default().width(80).height(60).body_rows(10);
        let json = serde_json::to_string(&camera).unwrap();
        assert_eq!(serde_json::from_str::<PinholeCamera>(&json).unwrap(), camera);
        assert_eq!(serde_json::from_str::<PinholeCamera>("{}").unwrap(), PinholeCamera::default());
        assert_eq!(
            serde_json::from_str::<Enclosure>(r#"{"room_size":8.0}"#).unwrap(),
            Enclosure::default().room_size(8.0)
        );
        let lighting = Lighting::constant();
        let back: Lighting = serde_json::from_str(&serde_json::to_string(&lighting).unwrap()).unwrap();
        assert_eq!(back, lighting);
    }

    #[test]
    fn corrupted_config_json_is_an_error() {
        for (bad, needle) in [
            (r#"{"width":0}"#, "camera size"),
            (r#"{"width":100000}"#, "camera size"),
            (r#"{"horizontal_fov":3.5}"#, "horizontal_fov"),
            (r#"{"mount_height":-1}"#, "mount_height"),
            (r#"{"pitch":2.0}"#, "pitch"),
            (r#"{"forward_offset":0.5}"#, "forward_offset"),
            (r#"{"body_rows":500}"#, "body_rows"),
            (r#"{"widht":10}"#, "widht"),
            (r#"{"width":-1}"#, "invalid value"),
            (r#"{"pitch":1e999}"#, "out of range"),
        ] {
            let err = serde_json::from_str::<PinholeCamera>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
        for (bad, needle) in [
            (r#"{"size":0.2}"#, "enclosure size"),
            (r#"{"wall_height":0}"#, "wall_height"),
            (r#"{"room_size":1.0}"#, "room_size"),
        ] {
            let err = serde_json::from_str::<Enclosure>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
        for (bad, needle) in [
            (r#"{"room_sd":-0.1}"#, "room_sd"),
            (r#"{"compensation":1.5}"#, "compensation"),
            (r#"{"target":0}"#, "target"),
            (r#"{"pixel_noise":3}"#, "pixel_noise"),
            (r#"true"#, "expected"),
            (r#"[1,2]"#, "compensation"),
        ] {
            let err = serde_json::from_str::<Lighting>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
    }
}
