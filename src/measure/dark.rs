//! Dark frames: the sensor's signal with the light off, measured per exposure time (real sensors
//! add dark current that grows with exposure; the simulator's offset does not) and cached per
//! exposure for the run. Owns averaging dark frames and the read noise they reveal; judging and
//! merging lit frames is `hdr`.

use std::borrow::Cow;
use std::collections::BTreeMap;

use tokio::time::{Duration, Instant};

use super::noise::pixel_noise_var_of;
use super::MeasureError;
use crate::camera::{Camera, Frame};

/// The averaged dark frame of one exposure.
#[derive(Clone, Debug)]
pub struct DarkFrame {
    /// Exposure it was taken at, µs.
    pub exposure_us: u32,
    /// Frames averaged.
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    /// Per-pixel average, interleaved RGB like the frame's raw buffer (DN).
    pixels: Vec<f64>,
    /// Region-of-interest mean per channel (DN).
    pub level: [f64; 3],
    /// Read noise per pixel of a single frame per channel (DN, σ), at least the quantization
    /// noise 1/√12 DN.
    pub read_noise: [f64; 3],
    /// Variance of `level` itself (DN²): read_noise² / (pixels · frames).
    pub level_var: [f64; 3],
    /// Rig clock when it was measured.
    pub taken_at: Instant,
}

/// Quantization noise of an integer ADC, σ = 1/√12 DN: the least noise a frame can have.
pub const QUANTIZATION_SIGMA_DN: f64 = 0.288_675_134_594_812_9;

impl DarkFrame {
    /// Averages `frames` (all of one exposure and one size). Errors when empty, of different
    /// sizes, or too small for a noise estimate.
    pub fn from_frames(
        exposure_us: u32,
        frames: &[Frame],
        taken_at: Instant,
    ) -> Result<Self, MeasureError> {
        let first = frames.first().ok_or(MeasureError::NoFrames)?;
        let (width, height) = first.dimensions();
        if let Some(f) = frames.iter().find(|f| f.dimensions() != (width, height)) {
            return Err(MeasureError::FrameSize {
                expected: (width, height),
                found: f.dimensions(),
            });
        }
        let n = frames.len() as f64;
        let mut pixels = vec![0.0; first.as_raw().len()];
        for f in frames {
            for (acc, &v) in pixels.iter_mut().zip(f.as_raw()) {
                *acc += f64::from(v) / n;
            }
        }
        let npix = f64::from(width) * f64::from(height);
        let mut level = [0.0; 3];
        let mut read_noise = [0.0; 3];
        let mut level_var = [0.0; 3];
        for c in 0..3 {
            level[c] = pixels.iter().skip(c).step_by(3).sum::<f64>() / npix;
            let mut var = 0.0;
            let mut values = Vec::with_capacity(npix as usize);
            for f in frames {
                values.clear();
                values.extend(f.as_raw().iter().skip(c).step_by(3).map(|&v| f64::from(v)));
                let v = pixel_noise_var_of(width, height, 1, &values)
                    .ok_or(MeasureError::RoiTooSmall { width, height })?;
                var += v / n;
            }
            read_noise[c] = var.sqrt().max(QUANTIZATION_SIGMA_DN);
            level_var[c] = read_noise[c].powi(2) / (npix * n);
        }
        Ok(Self {
            exposure_us,
            frames: frames.len(),
            width,
            height,
            pixels,
            level,
            read_noise,
            level_var,
            taken_at,
        })
    }

    /// A dark known only as a level (from `CameraInfo::dark_hint_dn` or another exposure),
    /// for judging frames before a real dark frame exists.
    pub fn hint(exposure_us: u32, level: [f64; 3], read_noise: [f64; 3]) -> Self {
        Self {
            exposure_us,
            frames: 0,
            width: 0,
            height: 0,
            pixels: Vec::new(),
            level,
            read_noise: read_noise.map(|r| r.max(QUANTIZATION_SIGMA_DN)),
            level_var: [0.0; 3],
            taken_at: Instant::now(),
        }
    }

    /// True when the per-pixel dark applies to a frame of this size (otherwise the level is used).
    pub fn matches(&self, width: u32, height: u32) -> bool {
        self.frames > 0 && (self.width, self.height) == (width, height)
    }

    /// Dark value of one pixel and channel (DN); call only when `matches`.
    pub fn pixel(&self, x: u32, y: u32, c: usize) -> f64 {
        self.pixels[(y as usize * self.width as usize + x as usize) * 3 + c]
    }

    /// Channel `c` of `frame` minus this dark, S − D per pixel, row-major, into `out` (cleared
    /// first): the per-pixel dark when it `matches` the frame's size, else the level.
    pub fn net_into(&self, frame: &Frame, c: usize, out: &mut Vec<f64>) {
        out.clear();
        let signal = frame.as_raw().iter().skip(c).step_by(3).map(|&s| f64::from(s));
        if self.matches(frame.width(), frame.height()) {
            let dark = self.pixels.iter().skip(c).step_by(3);
            out.extend(signal.zip(dark).map(|(s, d)| s - d));
        } else {
            let level = self.level[c];
            out.extend(signal.map(|s| s - level));
        }
    }
}

/// Dark frames of a run, one per exposure, re-measured when older than a maximum age.
#[derive(Clone, Debug, Default)]
pub struct DarkCache {
    frames: BTreeMap<u32, DarkFrame>,
}

impl DarkCache {
    pub fn new() -> Self {
        Self::default()
    }

    /// The cached dark of `exposure_us`, if any.
    pub fn get(&self, exposure_us: u32) -> Option<&DarkFrame> {
        self.frames.get(&exposure_us)
    }

    /// True when a dark of `exposure_us` exists and is younger than `max_age`.
    pub fn is_fresh(&self, exposure_us: u32, max_age: Option<Duration>) -> bool {
        self.frames
            .get(&exposure_us)
            .is_some_and(|d| max_age.is_none_or(|age| d.taken_at.elapsed() <= age))
    }

    pub fn insert(&mut self, dark: DarkFrame) {
        self.frames.insert(dark.exposure_us, dark);
    }

    /// Forgets every dark (e.g. after the sensor's temperature changed).
    pub fn clear(&mut self) {
        self.frames.clear();
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Best available dark for judging a frame of `exposure_us`: the cached one, else the
    /// nearest cached exposure's level, else the camera's hint, else zero.
    pub fn estimate(
        &self,
        exposure_us: u32,
        hint_dn: Option<f64>,
        read_noise_hint: Option<f64>,
    ) -> Cow<'_, DarkFrame> {
        if let Some(d) = self.frames.get(&exposure_us) {
            return Cow::Borrowed(d);
        }
        let nearest = self.frames.values().min_by(|a, b| {
            let d = |x: &DarkFrame| {
                (f64::from(x.exposure_us).ln() - f64::from(exposure_us.max(1)).ln()).abs()
            };
            d(a).total_cmp(&d(b))
        });
        Cow::Owned(match nearest {
            Some(d) => DarkFrame::hint(exposure_us, d.level, d.read_noise),
            None => DarkFrame::hint(
                exposure_us,
                [hint_dn.unwrap_or(0.0); 3],
                [read_noise_hint.unwrap_or(0.0); 3],
            ),
        })
    }

    /// Captures and caches `frames` dark frames at `exposure_us`. The caller switches the light
    /// off first.
    pub async fn measure(
        &mut self,
        camera: &mut Camera,
        exposure_us: u32,
        frames: usize,
    ) -> Result<&DarkFrame, MeasureError> {
        // Back to back where the camera overlaps exposures (a dark needs no decision between).
        let shots = camera.capture_n(exposure_us, frames.max(1)).await?;
        let dark = DarkFrame::from_frames(exposure_us, &shots, Instant::now())?;
        self.frames.insert(exposure_us, dark);
        Ok(&self.frames[&exposure_us]) // ok: inserted just above
    }
}
