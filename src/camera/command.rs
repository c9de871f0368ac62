//! The `command` camera backend: an external program (gphoto2, libcamera-still, a vendor tool)
//! run once per frame without a shell, with a timeout, writing a 16-bit PNG or TIFF that is read
//! back with `image`, converted to RGB, checked against the sensor's full scale and cropped to the
//! configured region of interest. Owns running the program and reading its frame; not the
//! session's temporary directory (`session`), not the radiometry.

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use image::DynamicImage;
use serde::{Deserialize, Serialize};

use super::argv::CommandTemplate;
use super::session::{SessionDir, FILE_PREFIX};
use super::{CameraError, CameraInfo, Frame, Roi};

/// A command camera: its command line and its settings (TOML/JSON). In the rig config both are
/// written in `[camera]` itself (`config::CameraConfig` embeds [`CommandSettings`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandCameraConfig {
    /// Command line with `{exposure_us}` (or `{exposure_s}`) and `{out}` placeholders, split
    /// into words like a shell would, but run without one,
    /// e.g. `libcamera-still --raw -n --shutter {exposure_us} --gain 1 -e png -o {out}`.
    pub command: String,
    /// Everything else about the camera (full scale, region of interest, timeout, …).
    #[serde(flatten)]
    pub settings: CommandSettings,
}

/// The settings of a command camera beside its command line; every one has a default. One
/// type for the camera and the rig config's `[camera]` table, which flattens it.
///
/// Each field is read through a function that names it in its errors: inside a flattened
/// table serde's own messages lose the field's name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CommandSettings {
    /// Seconds one frame may take before the program is killed (beyond the exposure itself).
    #[serde(deserialize_with = "de::timeout_s")]
    pub timeout_s: f64,
    /// Region of interest in the image (pixels); absent = the whole image.
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "de::roi")]
    pub roi: Option<Roi>,
    /// Full-scale value of the written image in DN (65535 for full 16-bit data, 4095 for 12-bit
    /// data stored right-aligned). A pixel above it is an error: the setting is wrong.
    #[serde(deserialize_with = "de::max_dn")]
    pub max_dn: u16,
    /// File extension of `{out}` (`png`, `tif` or `tiff`); some tools pick the format from it.
    #[serde(deserialize_with = "de::extension")]
    pub extension: String,
    /// Known dark level in DN, if any (used until a dark frame is measured).
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "de::dark_hint_dn")]
    pub dark_hint_dn: Option<f64>,
    /// Known read noise in DN, if any (informational).
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "de::read_noise_dn")]
    pub read_noise_dn: Option<f64>,
}

/// Deserializers of `CommandSettings`' fields whose errors name the field.
mod de {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer};

    use super::Roi;

    fn named<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        field: &str,
        d: D,
    ) -> Result<T, D::Error> {
        T::deserialize(d).map_err(|e| D::Error::custom(format!("{field}: {e}")))
    }

    pub fn max_dn<'de, D: Deserializer<'de>>(d: D) -> Result<u16, D::Error> {
        let v: i64 = named("max_dn", d)?;
        u16::try_from(v).map_err(|_| {
            D::Error::custom(format!(
                "max_dn: must be a whole number of DN in 1…65535 (4095 for 12-bit data stored \
                 right-aligned, 65535 for 16-bit), got {v}"
            ))
        })
    }

    pub fn timeout_s<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        named("timeout_s", d)
    }

    pub fn roi<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Roi>, D::Error> {
        named::<D, Roi>("roi", d).map(Some)
    }

    pub fn extension<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
        named("extension", d)
    }

    pub fn dark_hint_dn<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        named::<D, f64>("dark_hint_dn", d).map(Some)
    }

    pub fn read_noise_dn<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        named::<D, f64>("read_noise_dn", d).map(Some)
    }
}

impl Default for CommandSettings {
    fn default() -> Self {
        Self {
            timeout_s: 30.0,
            roi: None,
            max_dn: u16::MAX,
            extension: "png".into(),
            dark_hint_dn: None,
            read_noise_dn: None,
        }
    }
}

impl CommandSettings {
    /// The camera as the measurement sees it under these settings (`backend` names it; the
    /// frame overhead is not known in advance: 0).
    pub fn info(&self, backend: String) -> CameraInfo {
        CameraInfo {
            backend,
            max_dn: self.max_dn,
            dark_hint_dn: self.dark_hint_dn,
            read_noise_dn: self.read_noise_dn,
            frame_overhead_s: 0.0,
            // One program run per frame: it exposes, reads out and writes its file before it
            // exits, and gonio sees neither its shutter nor can start the next frame sooner.
            shutter_known: false,
            overlapped_exposure: false,
        }
    }

    /// Checks every setting's range; a `CameraError::BadConfig` names the field.
    pub fn check(&self) -> Result<(), CameraError> {
        let bad =
            |field, reason: &str| CameraError::BadConfig { field, reason: reason.to_string() };
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= 86_400.0) {
            return Err(bad("timeout_s", "must be a number of seconds in (0, 86400]"));
        }
        if self.max_dn == 0 {
            return Err(bad(
                "max_dn",
                "must be at least 1 (4095 for 12-bit data, 65535 for 16-bit)",
            ));
        }
        if !matches!(self.extension.as_str(), "png" | "tif" | "tiff") {
            return Err(bad("extension", "must be `png`, `tif` or `tiff`"));
        }
        if let Some(roi) = self.roi {
            if roi.w == 0 || roi.h == 0 {
                return Err(bad("roi", "width and height must be at least 1"));
            }
        }
        for (field, v) in
            [("dark_hint_dn", self.dark_hint_dn), ("read_noise_dn", self.read_noise_dn)]
        {
            if v.is_some_and(|v| !(v.is_finite() && v >= 0.0)) {
                return Err(bad(field, "must be a finite number ≥ 0"));
            }
        }
        if self.dark_hint_dn.is_some_and(|d| d >= f64::from(self.max_dn)) {
            return Err(bad("dark_hint_dn", "must be below max_dn (the dark level is an offset)"));
        }
        Ok(())
    }
}

impl CommandCameraConfig {
    /// A config with defaults for everything but the command line.
    pub fn new(command: impl Into<String>) -> Self {
        Self { command: command.into(), settings: CommandSettings::default() }
    }

    /// Checks the command line and every setting; the error names what is wrong.
    pub fn check(&self) -> Result<(), CameraError> {
        self.validate().map(|_| ())
    }

    fn validate(&self) -> Result<CommandTemplate, CameraError> {
        self.settings.check()?;
        CommandTemplate::parse(&self.command).map_err(CameraError::BadCommand)
    }
}

/// A camera that runs a program per frame.
pub struct CommandCamera {
    config: CommandCameraConfig,
    template: CommandTemplate,
    dir: SessionDir,
    frames: u64,
    /// The latest frame (`Camera::last_frame`).
    pub(super) last: super::LastFrame,
}

impl CommandCamera {
    /// Checks the config and creates the session's temporary directory (removed on drop).
    pub fn new(config: CommandCameraConfig) -> Result<Self, CameraError> {
        let template = config.validate()?;
        let dir = SessionDir::create()?;
        Ok(Self { config, template, dir, frames: 0, last: super::LastFrame::default() })
    }

    /// The session's temporary directory where `{out}` files are written.
    pub fn temp_dir(&self) -> &Path {
        &self.dir.path
    }

    /// What the measurement needs to know about the sensor.
    pub fn info(&self) -> CameraInfo {
        self.config.settings.info(self.template.program())
    }

    /// Runs the program for one frame of `exposure_us` and reads the image it wrote.
    pub async fn capture(&mut self, exposure_us: u32) -> Result<Frame, CameraError> {
        self.frames += 1;
        let out = self
            .dir
            .path
            .join(format!("{FILE_PREFIX}{:06}.{}", self.frames, self.config.settings.extension));
        // A leftover file would be mistaken for this frame's output.
        let _ = std::fs::remove_file(&out);
        let argv = self.template.render(exposure_us, &out);
        let program = self.template.program();
        let mut cmd = tokio::process::Command::new(&argv[0]); // ok: a template has ≥ 1 word
        cmd.args(&argv[1..])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .kill_on_drop(true);
        // Its own process group, so a timeout also ends what a wrapper script started.
        #[cfg(unix)]
        cmd.process_group(0);
        let child = cmd
            .spawn()
            .map_err(|source| CameraError::Spawn { program: program.clone(), source })?;
        let pid = child.id();
        let limit = Duration::from_secs_f64(self.config.settings.timeout_s)
            + Duration::from_micros(exposure_us.into());
        let output = match tokio::time::timeout(limit, child.wait_with_output()).await {
            // Dropping the future drops the child, and kill_on_drop kills it; the rest of its
            // process group is killed here.
            Err(_) => {
                kill_group(pid);
                return Err(CameraError::Timeout { program, after: limit });
            }
            Ok(Err(source)) => return Err(CameraError::Spawn { program, source }),
            Ok(Ok(output)) => output,
        };
        let tail = output_tail(&output.stderr, &output.stdout);
        if !output.status.success() {
            return Err(CameraError::Failed {
                program,
                status: output.status.to_string(),
                stderr_tail: tail,
            });
        }
        if !out.is_file() {
            return Err(CameraError::MissingOutput { program, path: out, stderr_tail: tail });
        }
        let (roi, max_dn) = (self.config.settings.roi, self.config.settings.max_dn);
        let read = out.clone();
        let frame = tokio::task::spawn_blocking(move || read_frame(&read, roi, max_dn))
            .await
            .map_err(|e| CameraError::Decode {
                path: out.clone(),
                source: image::ImageError::IoError(std::io::Error::other(e.to_string())),
            })?;
        if let Err(e) = std::fs::remove_file(&out) {
            tracing::warn!("could not remove camera frame {}: {e}", out.display());
        }
        frame
    }
}

/// Sends SIGKILL to the process group led by `pid` (our child, started with `process_group(0)`).
fn kill_group(pid: Option<u32>) {
    #[cfg(unix)]
    if let Some(pid) = pid.and_then(|p| i32::try_from(p).ok()).filter(|&p| p > 0) {
        // SAFETY: kill(2) with a negative pid only signals that process group; no memory is touched.
        unsafe {
            libc::kill(-pid, libc::SIGKILL);
        }
    }
    #[cfg(not(unix))]
    let _ = pid;
}

/// The last lines of stderr (or of stdout when stderr is empty), at most ~1 kB, for errors.
fn output_tail(stderr: &[u8], stdout: &[u8]) -> String {
    const MAX: usize = 1000;
    let bytes = if stderr.iter().all(u8::is_ascii_whitespace) { stdout } else { stderr };
    let text = String::from_utf8_lossy(bytes);
    let text = text.trim();
    if text.is_empty() {
        return "(empty)".into();
    }
    match text.char_indices().rev().nth(MAX) {
        Some((cut, _)) => format!("…{}", &text[cut..]),
        None => text.to_string(),
    }
}

/// Reads a 16-bit PNG/TIFF as an RGB frame: gray is replicated to RGB, alpha is dropped, 8-bit
/// and float images are refused (8-bit camera output is almost always gamma-encoded, and a
/// float image has no full scale to saturate against). Checks values against `max_dn` and crops
/// to `roi`.
pub fn read_frame(path: &Path, roi: Option<Roi>, max_dn: u16) -> Result<Frame, CameraError> {
    let decode = |source| CameraError::Decode { path: path.to_path_buf(), source };
    let img = image::ImageReader::open(path)
        .map_err(|e| decode(image::ImageError::IoError(e)))?
        .with_guessed_format()
        .map_err(|e| decode(image::ImageError::IoError(e)))?
        .decode()
        .map_err(decode)?;
    let unsupported = |found: &str, hint| CameraError::UnsupportedPixels {
        path: path.to_path_buf(),
        found: found.to_string(),
        hint,
    };
    const EIGHT_BIT: &str =
        "8-bit output is usually gamma-encoded; set the tool to write 16-bit linear PNG or TIFF";
    let frame: Frame = match img {
        DynamicImage::ImageRgb16(f) => f,
        DynamicImage::ImageRgba16(_)
        | DynamicImage::ImageLuma16(_)
        | DynamicImage::ImageLumaA16(_) => img.to_rgb16(),
        DynamicImage::ImageLuma8(_) => return Err(unsupported("8-bit gray", EIGHT_BIT)),
        DynamicImage::ImageLumaA8(_) => {
            return Err(unsupported("8-bit gray with alpha", EIGHT_BIT))
        }
        DynamicImage::ImageRgb8(_) => return Err(unsupported("8-bit RGB", EIGHT_BIT)),
        DynamicImage::ImageRgba8(_) => return Err(unsupported("8-bit RGBA", EIGHT_BIT)),
        DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) => {
            return Err(unsupported(
                "32-bit float",
                "write 16-bit integer data with a known full scale",
            ))
        }
        other => {
            return Err(unsupported(&format!("{:?}", other.color()), "write 16-bit RGB or gray"))
        }
    };
    super::check_full_scale(&frame, max_dn, &path.display().to_string())?;
    match roi {
        None => Ok(frame),
        Some(roi) => crop(&frame, roi),
    }
}

/// The `roi` part of `frame`, or an error when it does not fit.
pub fn crop(frame: &Frame, roi: Roi) -> Result<Frame, CameraError> {
    let (width, height) = frame.dimensions();
    let fits = u64::from(roi.x) + u64::from(roi.w) <= u64::from(width)
        && u64::from(roi.y) + u64::from(roi.h) <= u64::from(height)
        && roi.w > 0
        && roi.h > 0;
    if !fits {
        return Err(CameraError::RoiOutOfBounds { roi, width, height });
    }
    Ok(image::imageops::crop_imm(frame, roi.x, roi.y, roi.w, roi.h).to_image())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_rejects_bad_fields_by_name() {
        let mut c = CommandCameraConfig::new("cam {exposure_us} {out}");
        c.settings.timeout_s = f64::NAN;
        assert!(matches!(c.validate(), Err(CameraError::BadConfig { field: "timeout_s", .. })));
        let mut c = CommandCameraConfig::new("cam {exposure_us} {out}");
        c.settings.extension = "jpg".into();
        assert!(matches!(c.validate(), Err(CameraError::BadConfig { field: "extension", .. })));
        let c = CommandCameraConfig::new("cam {out}");
        assert!(matches!(c.validate(), Err(CameraError::BadCommand(_))));
        let toml = "command = 'cam {exposure_us} {out}'\nbogus = 1\n";
        let e = toml::from_str::<CommandCameraConfig>(toml).unwrap_err().to_string();
        assert!(e.contains("bogus"), "{e}");
    }

    #[test]
    fn crop_checks_bounds() {
        let f = Frame::from_fn(4, 3, |x, y| image::Rgb([x as u16, y as u16, 7]));
        let c = crop(&f, Roi { x: 1, y: 1, w: 3, h: 2 }).unwrap();
        assert_eq!(c.dimensions(), (3, 2));
        assert_eq!(c.get_pixel(0, 0).0, [1, 1, 7]);
        assert_eq!(c.get_pixel(2, 1).0, [3, 2, 7]);
        let e = crop(&f, Roi { x: 2, y: 0, w: 3, h: 1 }).unwrap_err();
        assert!(e.to_string().contains("outside the 4x3"), "{e}");
    }

    #[test]
    fn tail_keeps_the_end() {
        let long = "x".repeat(5000) + "THE END";
        let t = output_tail(long.as_bytes(), b"");
        assert!(t.ends_with("THE END") && t.chars().count() <= 1002);
        assert_eq!(output_tail(b"  \n", b"from stdout"), "from stdout");
        assert_eq!(output_tail(b"", b""), "(empty)");
    }
}
