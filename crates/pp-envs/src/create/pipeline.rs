//! The paper's image pipeline (§3.2): crop, resize by area averaging, flatten.
//!
//! A 160 x 120 frame is cropped to its top 160 x 100 (the bottom rows show the robot
//! itself), resized to 20 x 20 by averaging the source area under each output pixel, and
//! flattened to 1200 values in `[0, 1]`, channel after channel (`R` for the 400 pixels in
//! row-major order, then `G`, then `B`). PCA to 25 dimensions and whitening follow in the
//! experiment, fitted on the training images (see [`pp_linalg::Whitening`]).
//!
//! The steps are also available one by one: [`crop`], [`resize_area`], [`flatten_planar`].
use super::camera::Frame;
use crate::error::{EnvError, Result};
use serde::{Deserialize, Serialize};

/// A float RGB image, row-major, values in `[0, 1]` for images made from frames.
#[derive(Debug, Clone, PartialEq)]
pub struct FloatImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` pixels, row-major.
    pub pixels: Vec<[f64; 3]>,
}

/// The rectangle of `frame` with top-left corner `(x, y)` and size `width x height`. Errors if
/// it is empty or does not fit in the frame.
///
/// ```
/// use pp_envs::create::{Frame, pipeline::crop};
/// let frame = Frame::new(4, 3, (0..36).collect())?;
/// let c = crop(&frame, 1, 1, 2, 2)?;
/// assert_eq!(c.pixel(0, 0), frame.pixel(1, 1));
/// assert!(crop(&frame, 3, 0, 2, 1).is_err());
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub fn crop(frame: &Frame, x: usize, y: usize, width: usize, height: usize) -> Result<Frame> {
    check_rect(frame, x, y, width, height)?;
    let mut data = Vec::with_capacity(width * height * 3);
    for row in y..y + height {
        let start = 3 * (row * frame.width() + x);
        data.extend_from_slice(&frame.data()[start..start + 3 * width]);
    }
    Frame::new(width, height, data)
}

fn check_rect(frame: &Frame, x: usize, y: usize, width: usize, height: usize) -> Result<()> {
    let fits =
        |start: usize, len: usize, total: usize| len > 0 && start.checked_add(len).is_some_and(|end| end <= total);
    if !fits(x, width, frame.width()) || !fits(y, height, frame.height()) {
        return Err(EnvError::invalid(
            "crop rectangle (x, y, width, height)",
            (x, y, width, height),
            "non-empty and inside the frame",
        ));
    }
    Ok(())
}

/// For each of `n_out` output cells spanning `n_in` source cells, the source cells it covers
/// and their overlap lengths (in units of a source cell), summing to `n_in / n_out`.
fn area_weights(n_in: usize, n_out: usize) -> Vec<Vec<(usize, f64)>> {
    let ratio = n_in as f64 / n_out as f64;
    (0..n_out)
        .map(|o| {
            let (lo, hi) = (o as f64 * ratio, (o + 1) as f64 * ratio);
            let first = lo.floor() as usize;
            let last = (hi.ceil() as usize).min(n_in);
            (first..last)
                .filter_map(|i| {
                    let overlap = hi.min((i + 1) as f64) - lo.max(i as f64);
                    (overlap > 1e-12).then_some((i, overlap))
                })
                .collect()
        })
        .collect()
}

/// Resizes the rectangle `(x, y, width, height)` of `frame` to `out_width x out_height` by
/// area averaging: each output pixel is the mean of the source area it covers (fractional
/// pixels weighted by their overlap), scaled to `[0, 1]`. Any sizes work; upsampling repeats
/// pixels.
fn resize_rect(
    frame: &Frame,
    (x, y, width, height): (usize, usize, usize, usize),
    out_width: usize,
    out_height: usize,
) -> Result<FloatImage> {
    check_rect(frame, x, y, width, height)?;
    if out_width == 0 || out_height == 0 {
        return Err(EnvError::invalid("output size", (out_width, out_height), "at least 1 x 1 pixel"));
    }
    let (wx, wy) = (area_weights(width, out_width), area_weights(height, out_height));
    let norm = (out_width * out_height) as f64 / (width * height) as f64 / 255.0;
    let data = frame.data();
    let mut pixels = Vec::with_capacity(out_width * out_height);
    for rows in &wy {
        for cols in &wx {
            let mut sum = [0.0; 3];
            for &(r, a) in rows {
                let base = 3 * ((y + r) * frame.width() + x);
                for &(c, b) in cols {
                    let i = base + 3 * c;
                    let w = a * b;
                    for (k, s) in sum.iter_mut().enumerate() {
                        *s += w * f64::from(data[i + k]);
                    }
                }
            }
            pixels.push(sum.map(|s| s * norm));
        }
    }
    Ok(FloatImage { width: out_width, height: out_height, pixels })
}

/// Resizes `frame` to `width x height` by area averaging, to values in `[0, 1]`.
///
/// ```
/// use pp_envs::create::{Frame, pipeline::resize_area};
/// // A 2 x 2 frame with one white pixel averages to a quarter grey.
/// let mut data = vec![0; 12];
/// data[..3].copy_from_slice(&[255, 255, 255]);
/// let small = resize_area(&Frame::new(2, 2, data)?, 1, 1)?;
/// assert_eq!(small.pixels, vec![[0.25; 3]]);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub fn resize_area(frame: &Frame, width: usize, height: usize) -> Result<FloatImage> {
    resize_rect(frame, (0, 0, frame.width(), frame.height()), width, height)
}

/// Flattens an image channel after channel: all red values (row-major), then green, then blue.
pub fn flatten_planar(image: &FloatImage) -> Vec<f64> {
    (0..3).flat_map(|c| image.pixels.iter().map(move |p| p[c])).collect()
}

/// The sizes of a [`Pipeline`]: a parameter type, checked by [`Pipeline::new`]. [`Default`]
/// is the paper's (160 x 120 in, top 100 rows, 20 x 20 out).
///
/// ```
/// use pp_envs::create::{Pipeline, PipelineParams};
/// let pipeline = Pipeline::new(PipelineParams::default().crop_rows(90).out_width(10))?;
/// assert_eq!(pipeline.output_len(), 3 * 10 * 20);
/// assert!(Pipeline::new(PipelineParams::default().crop_rows(121)).is_err());
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PipelineParams {
    in_width: usize,
    in_height: usize,
    crop_rows: usize,
    out_width: usize,
    out_height: usize,
}

impl Default for PipelineParams {
    fn default() -> Self {
        Self { in_width: 160, in_height: 120, crop_rows: 100, out_width: 20, out_height: 20 }
    }
}

impl PipelineParams {
    /// Sets the width of the frames the pipeline takes, pixels, positive (default 160).
    #[must_use]
    pub fn in_width(mut self, in_width: usize) -> Self {
        self.in_width = in_width;
        self
    }
    /// Sets the height of the frames the pipeline takes, pixels, positive (default 120).
    #[must_use]
    pub fn in_height(mut self, in_height: usize) -> Self {
        self.in_height = in_height;
        self
    }
    /// Sets how many rows to keep, from the top, in `1..=in_height` (default 100).
    #[must_use]
    pub fn crop_rows(mut self, crop_rows: usize) -> Self {
        self.crop_rows = crop_rows;
        self
    }
    /// Sets the output width, pixels, positive (default 20).
    #[must_use]
    pub fn out_width(mut self, out_width: usize) -> Self {
        self.out_width = out_width;
        self
    }
    /// Sets the output height, pixels, positive (default 20).
    #[must_use]
    pub fn out_height(mut self, out_height: usize) -> Self {
        self.out_height = out_height;
        self
    }

    /// Checks the sizes: all positive, `crop_rows <= in_height`.
    pub fn check(&self) -> Result<()> {
        if self.in_width == 0 || self.crop_rows == 0 || self.crop_rows > self.in_height {
            return Err(EnvError::invalid(
                "pipeline (in_width, in_height, crop_rows)",
                (self.in_width, self.in_height, self.crop_rows),
                "positive sizes with crop_rows <= in_height",
            ));
        }
        if self.out_width == 0 || self.out_height == 0 {
            return Err(EnvError::invalid("pipeline output size", (self.out_width, self.out_height), "positive"));
        }
        // The output length, 3 * out_width * out_height, must be a possible vector length.
        if self
            .out_width
            .checked_mul(self.out_height)
            .and_then(|n| n.checked_mul(3 * 8))
            .is_none_or(|b| b > isize::MAX as usize)
        {
            return Err(EnvError::invalid(
                "pipeline output size",
                (self.out_width, self.out_height),
                "small enough to hold in memory",
            ));
        }
        Ok(())
    }
}

/// The whole pipeline: keep the top `crop_rows` rows, resize to `out_width x out_height` by
/// area averaging, flatten channel after channel. [`Default`] is the paper's (160 x 120 in,
/// top 100 rows, 20 x 20, 1200 values); [`Pipeline::new`] builds any other from checked
/// [`PipelineParams`], so a pipeline is always valid.
///
/// Serialises as its sizes (`{"in_width": .., "in_height": .., "crop_rows": .., "out_width":
/// .., "out_height": ..}`, left-out fields taking the paper's values); deserialising checks
/// them like [`Pipeline::new`].
///
/// ```
/// use pp_envs::create::{Frame, Pipeline};
/// let p = Pipeline::default();
/// let v = p.process(&Frame::new(160, 120, vec![51; 160 * 120 * 3])?)?;
/// assert_eq!((v.len(), p.output_len()), (1200, 1200));
/// assert!(v.iter().all(|&x| (x - 0.2).abs() < 1e-12));
/// assert!(p.process(&Frame::new(80, 60, vec![0; 80 * 60 * 3])?).is_err()); // wrong size
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "PipelineRepr", into = "PipelineRepr")]
pub struct Pipeline {
    params: PipelineParams,
}

/// The serialised form of a [`Pipeline`].
#[derive(Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct PipelineRepr {
    in_width: usize,
    in_height: usize,
    crop_rows: usize,
    out_width: usize,
    out_height: usize,
}

impl Default for PipelineRepr {
    fn default() -> Self {
        Pipeline::default().into()
    }
}

impl TryFrom<PipelineRepr> for Pipeline {
    type Error = EnvError;
    fn try_from(r: PipelineRepr) -> Result<Self> {
        let PipelineRepr { in_width, in_height, crop_rows, out_width, out_height } = r;
        Pipeline::new(PipelineParams { in_width, in_height, crop_rows, out_width, out_height })
    }
}

impl From<Pipeline> for PipelineRepr {
    fn from(p: Pipeline) -> Self {
        let PipelineParams { in_width, in_height, crop_rows, out_width, out_height } = p.params;
        Self { in_width, in_height, crop_rows, out_width, out_height }
    }
}

impl Pipeline {
    /// A pipeline of the sizes `params`. Errors if they do not pass
    /// [`PipelineParams::check`].
    pub fn new(params: PipelineParams) -> Result<Self> {
        params.check()?;
        Ok(Self { params })
    }

    /// The sizes.
    pub fn params(&self) -> &PipelineParams {
        &self.params
    }

    /// Width of the frames the pipeline takes.
    pub fn in_width(&self) -> usize {
        self.params.in_width
    }

    /// Height of the frames the pipeline takes.
    pub fn in_height(&self) -> usize {
        self.params.in_height
    }

    /// Number of values [`process`](Self::process) returns: `3 * out_width * out_height`.
    pub fn output_len(&self) -> usize {
        3 * self.params.out_width * self.params.out_height
    }

    /// Crops, resizes and flattens `frame`. Errors if the frame is not `in_width x in_height`.
    pub fn process(&self, frame: &Frame) -> Result<Vec<f64>> {
        let p = &self.params;
        if (frame.width(), frame.height()) != (p.in_width, p.in_height) {
            return Err(EnvError::Device(format!(
                "the camera gave a {}x{} frame but the pipeline takes {}x{}; set the camera's resolution or the pipeline's in_width/in_height",
                frame.width(),
                frame.height(),
                p.in_width,
                p.in_height
            )));
        }
        let small = resize_rect(frame, (0, 0, p.in_width, p.crop_rows), p.out_width, p.out_height)?;
        Ok(flatten_planar(&small))
    }

    /// The image behind a processed vector (for pictures): `out_width x out_height`.
    /// Errors if `values` does not have [`output_len`](Self::output_len) values.
    pub fn unflatten(&self, values: &[f64]) -> Result<FloatImage> {
        if values.len() != self.output_len() {
            return Err(EnvError::ObservationWidth { expected: self.output_len(), found: values.len() });
        }
        let (w, h) = (self.params.out_width, self.params.out_height);
        let n = w * h;
        let pixels = (0..n).map(|i| [values[i], values[n + i], values[2 * n + i]]).collect();
        Ok(FloatImage { width: w, height: h, pixels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient_frame(w: usize, h: usize) -> Frame {
        let mut data = Vec::new();
        for y in 0..h {
            for x in 0..w {
                data.extend_from_slice(&[(x % 256) as u8, (y % 256) as u8, ((x + y) % 256) as u8]);
            }
        }
        Frame::new(w, h, data).unwrap()
    }

    #[test]
    fn area_weights_cover_each_source_cell_once() {
        for (n_in, n_out) in [(160, 20), (100, 20), (7, 3), (3, 7)] {
            let w = area_weights(n_in, n_out);
            let mut per_source = vec![0.0; n_in];
            for cell in &w {
                let total: f64 = cell.iter().map(|&(_, a)| a).sum();
                assert!((total - n_in as f64 / n_out as f64).abs() < 1e-12);
                cell.iter().for_each(|&(i, a)| per_source[i] += a);
            }
            assert!(per_source.iter().all(|&a| (a - 1.0).abs() < 1e-12), "{n_in} -> {n_out}: {per_source:?}");
        }
    }

    #[test]
    fn the_paper_pipeline_averages_8_by_5_blocks_of_the_top_100_rows() {
        let frame = gradient_frame(160, 120);
        let v = Pipeline::default().process(&frame).unwrap();
        // Output pixel (row 2, column 3): source columns 24..32, rows 10..15.
        let mean = |f: &dyn Fn(usize, usize) -> usize| {
            (10..15).flat_map(|y| (24..32).map(move |x| (x, y))).map(|(x, y)| f(x, y) as f64).sum::<f64>()
                / 40.0
                / 255.0
        };
        let i = 2 * 20 + 3;
        assert!((v[i] - mean(&|x, _| x)).abs() < 1e-12);
        assert!((v[400 + i] - mean(&|_, y| y)).abs() < 1e-12);
        assert!((v[800 + i] - mean(&|x, y| x + y)).abs() < 1e-12);
        // The bottom 20 rows do not matter.
        let mut data = frame.data().to_vec();
        data[3 * 160 * 100..].fill(255);
        assert_eq!(Pipeline::default().process(&Frame::new(160, 120, data).unwrap()).unwrap(), v);
    }

    #[test]
    fn unflatten_inverts_flatten() {
        let p = Pipeline::default();
        let v = p.process(&gradient_frame(160, 120)).unwrap();
        assert_eq!(flatten_planar(&p.unflatten(&v).unwrap()), v);
        assert!(p.unflatten(&v[1..]).is_err());
    }

    #[test]
    fn crop_checks_the_rectangle() {
        let f = gradient_frame(10, 10);
        assert!(crop(&f, 0, 0, 0, 5).is_err());
        assert!(crop(&f, usize::MAX, 0, 2, 2).is_err());
        assert_eq!(crop(&f, 0, 0, 10, 10).unwrap(), f);
    }

    #[test]
    fn pipeline_json_round_trips_and_validates() {
        let p = Pipeline::new(PipelineParams::default().out_width(10).out_height(5)).unwrap();
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(json, r#"{"in_width":160,"in_height":120,"crop_rows":100,"out_width":10,"out_height":5}"#);
        assert_eq!(serde_json::from_str::<Pipeline>(&json).unwrap(), p);
        assert_eq!(serde_json::from_str::<Pipeline>("{}").unwrap(), Pipeline::default());
        for (bad, needle) in [
            (r#"{"crop_rows":121}"#, "crop_rows"),
            (r#"{"in_width":0}"#, "in_width"),
            (r#"{"out_width":0}"#, "output size"),
            (r#"{"out_width":18446744073709551615,"out_height":2}"#, "memory"),
            (r#"{"crop":1}"#, "crop"),
        ] {
            let err = serde_json::from_str::<Pipeline>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
    }
}
