//! The realism check of the simulated camera: the structure the paper reports in real images.
//!
//! On images the random policy collects, the first principal component of the processed
//! images should follow how much wall is in view (and so the distance to it), the second the
//! lighting level, and neither the robot's angle to the wall (paper §3.2).
//! [`RealismReport`] measures these correlations.
use super::camera::FrameInfo;
use super::sim::SimCreate;
use super::{Pose, collect_with_recovery, wall_ahead};
use crate::collect::uniform_random;
use crate::error::Result;
use pp_linalg::{MatRef, Pca};
use serde::{Deserialize, Serialize};

/// The hidden quantities behind one simulated frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The robot's pose.
    pub pose: Pose,
    /// The renderer's information about the frame (lighting, wall in view).
    pub info: FrameInfo,
}

/// Pearson's correlation of two equally long series (0 if either is constant or they are
/// shorter than 2).
///
/// ```
/// use pp_envs::create::realism::correlation;
/// assert!((correlation(&[1.0, 2.0, 3.0], &[2.0, 4.0, 7.0]) - 0.9934).abs() < 1e-4);
/// assert_eq!(correlation(&[1.0, 1.0], &[1.0, 2.0]), 0.0);
/// ```
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let (ma, mb) = (a[..n].iter().sum::<f64>() / n as f64, b[..n].iter().sum::<f64>() / n as f64);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - ma, y - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    if saa <= 0.0 || sbb <= 0.0 { 0.0 } else { sab / (saa * sbb).sqrt() }
}

/// Correlations of the first two principal components of processed images with the hidden
/// quantities behind them. Signs are arbitrary (a component's sign is a convention); compare
/// magnitudes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RealismReport {
    /// Number of frames.
    pub frames: usize,
    /// Fraction of the variance along PC1 and PC2.
    pub explained: [f64; 2],
    /// Correlation of PC1 and PC2 with how much of the view shows the enclosure below the
    /// walls' top edge ([`FrameInfo::enclosure_fraction`]).
    pub wall: [f64; 2],
    /// ... with the distance to the wall straight ahead ([`wall_ahead`]).
    pub distance: [f64; 2],
    /// ... with the lighting level of the image: its overall brightness (the mean of its
    /// processed values), which is what the paper could measure.
    pub lighting: [f64; 2],
    /// ... with the exposure the scene was recorded at ([`FrameInfo::exposure`]): the room's
    /// light times the auto-exposure's gain, which also answers to what is in view.
    pub exposure: [f64; 2],
    /// ... with the room's light level alone ([`FrameInfo::room_light`]).
    pub room_light: [f64; 2],
    /// ... with the signed angle between the heading and the normal of the wall ahead.
    pub angle: [f64; 2],
}

impl RealismReport {
    /// Measures the correlations on `states` (one processed image per row) with the hidden
    /// quantities `records` of the same frames in an enclosure of side `size`.
    ///
    /// Errors if PCA fails (fewer than 3 frames, no variance) or the counts differ.
    pub fn from_samples(states: MatRef<'_, f64>, records: &[FrameRecord], size: f64) -> Result<Self> {
        if states.nrows() != records.len() {
            return Err(crate::EnvError::invalid("records", records.len(), "one per row of the states"));
        }
        let pca = Pca::fit(states, pp_linalg::KeepComponents::Count(2))?;
        let z = pca.project(states)?;
        let pc = |c: usize| (0..z.nrows()).map(|i| z[(i, c)]).collect::<Vec<f64>>();
        let (pc1, pc2) = (pc(0), pc(1));
        let series = |f: &dyn Fn(&FrameRecord) -> f64| records.iter().map(f).collect::<Vec<f64>>();
        let both = |s: Vec<f64>| [correlation(&pc1, &s), correlation(&pc2, &s)];
        let v = pca.variances();
        let total = (v[0] + v[1]) / pca.explained_variance_ratio();
        Ok(Self {
            frames: records.len(),
            explained: [v[0] / total, v[1] / total],
            wall: both(series(&|r| r.info.enclosure_fraction)),
            distance: both(series(&|r| wall_ahead(r.pose, size).distance)),
            lighting: both((0..states.nrows()).map(|i| (0..states.ncols()).map(|j| states[(i, j)]).sum()).collect()),
            exposure: both(series(&|r| r.info.exposure)),
            room_light: both(series(&|r| r.info.room_light)),
            angle: both(series(&|r| wall_ahead(r.pose, size).angle)),
        })
    }

    /// Collects `n_frames` transitions with the paper's protocol (uniformly random actions,
    /// turning 180 degrees after each collision) from `robot`, seeded with `seed`, and
    /// measures the correlations on their states.
    ///
    /// ```no_run
    /// use pp_envs::create::{RealismReport, SimCreate};
    /// let report = RealismReport::collect(&mut SimCreate::new(), 6000, 0)?;
    /// assert!(report.passes(), "{report:?}");
    /// # Ok::<(), pp_envs::EnvError>(())
    /// ```
    pub fn collect(robot: &mut SimCreate, n_frames: usize, seed: u64) -> Result<Self> {
        let data = collect_with_recovery(robot, n_frames, seed, uniform_random(3)?, |r| r.record())?;
        let records: Vec<FrameRecord> = data.states.into_iter().flatten().collect();
        Self::from_samples(data.transitions.states(), &records, robot.size())
    }

    /// The paper's structure, with the thresholds of the issue: `|corr(PC1, distance)| >=
    /// 0.85`, `|corr(PC2, lighting)| >= 0.9`, and neither component correlated with the
    /// angle to the wall (`|corr| < 0.3`).
    pub fn passes(&self) -> bool {
        self.distance[0].abs() >= 0.85 && self.lighting[1].abs() >= 0.9 && self.angle.iter().all(|c| c.abs() < 0.3)
    }
}

impl std::fmt::Display for RealismReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "PCA of {} frames: PC1 explains {:.1}%, PC2 {:.1}% of the variance",
            self.frames,
            100.0 * self.explained[0],
            100.0 * self.explained[1]
        )?;
        writeln!(f, "|corr|          PC1    PC2")?;
        for (name, c) in [
            ("wall in view", self.wall),
            ("distance", self.distance),
            ("lighting", self.lighting),
            ("exposure", self.exposure),
            ("room light", self.room_light),
            ("angle", self.angle),
        ] {
            writeln!(f, "{name:<14} {:>5.3}  {:>5.3}", c[0].abs(), c[1].abs())?;
        }
        Ok(())
    }
}
