//! The rig config (TOML): plain-data types for the bus, the axes, light, camera, sample and the
//! simulator, loading with errors that name the file, line and field, and validation.
//! Owns the config's shape and its `gonio init` text; converting it into hardware or simulator
//! settings is done by the modules that use it (kinematics, motion, bus, sim_spec).

mod default;
mod locate;
mod types;
mod validate;

use std::fmt;
use std::path::{Path, PathBuf};

pub use default::{default_config_toml, default_config_toml_axes, DEFAULT_AXES};
pub use types::{
    AxisConfig, AxisMode, BusConfig, CameraBackend, CameraConfig, CaptureConfig, Coordinate,
    LightConfig, MeasureConfig, RigConfig, SampleConfig, SentinelEvery, SimConfig, SimNoise,
    DEFAULT_SENTINEL_POSE, MAX_CELLS, SENTINEL_FIRST_REPEATS, SENTINEL_REPEATS,
};
pub use validate::SERVO_BAUD_RATES;

/// What went wrong with a rig config, and where. `Display` gives `origin:line:column: field:
/// message` (the parts that are known).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read rig config {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text is not TOML, or does not have the config's shape (unknown field, wrong type,
    /// missing field, unknown coordinate or mode).
    #[error("{}", Located { origin, line: *line, column: *column, field: field.as_deref(), message })]
    Syntax { origin: String, line: usize, column: usize, field: Option<String>, message: String },
    /// The config parsed but a value is not acceptable (NaN, out of the servo's range, duplicate
    /// ID, inverted limits, …). `field` is the path, e.g. `axis[1].soft_max_deg`.
    #[error("{}", Located { origin, line: line.unwrap_or(0), column: 0, field: Some(field), message })]
    Invalid { origin: String, line: Option<usize>, field: String, message: String },
}

impl ConfigError {
    /// The field path the error is about, when known (`bus.baud`, `axis[0].id`).
    pub fn field(&self) -> Option<&str> {
        match self {
            ConfigError::Io { .. } => None,
            ConfigError::Syntax { field, .. } => field.as_deref(),
            ConfigError::Invalid { field, .. } => Some(field),
        }
    }

    /// The 1-based line of the config the error points at, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            ConfigError::Io { .. } => None,
            ConfigError::Syntax { line, .. } => Some(*line),
            ConfigError::Invalid { line, .. } => *line,
        }
    }
}

/// `origin:line:column: field: message`, leaving out what is unknown (line 0, column 0).
struct Located<'a> {
    origin: &'a str,
    line: usize,
    column: usize,
    field: Option<&'a str>,
    message: &'a str,
}

impl fmt::Display for Located<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.origin)?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
            if self.column > 0 {
                write!(f, ":{}", self.column)?;
            }
        }
        if let Some(field) = self.field {
            write!(f, ": {field}")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl RigConfig {
    /// The config at `path`, or the default (simulated) rig when no path is given — what every
    /// verb with an optional `--config` does.
    pub fn load_or_default(path: Option<&Path>) -> Result<RigConfig, ConfigError> {
        path.map_or_else(|| Ok(Self::default_rig()), Self::load)
    }

    /// Read, parse and validate the config file at `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<RigConfig, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { path: path.to_path_buf(), source })?;
        let mut config = Self::from_toml_str(&text, &path.display().to_string())?;
        config.sim.material = beside(path, &config.sim.material);
        Ok(config)
    }

    /// Parse and validate config text; `origin` names it in errors (a file name, `<default>`).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<RigConfig, ConfigError> {
        let config: RigConfig = toml::from_str(text).map_err(|e| {
            let (line, column, field) = match e.span() {
                Some(span) => {
                    let (line, column) = locate::line_column(text, span.start);
                    (line, column, locate::path_at(text, span.start))
                }
                None => (0, 0, None),
            };
            ConfigError::Syntax {
                origin: origin.to_string(),
                line,
                column,
                field,
                message: e.message().trim().to_string(),
            }
        })?;
        config.validate().map_err(|v| ConfigError::Invalid {
            origin: origin.to_string(),
            line: locate::line_of_path(text, &v.field),
            field: v.field,
            message: v.message,
        })?;
        Ok(config)
    }

    /// The default rig of DESIGN.md §4 (light arm, camera arm, camera turntable, light
    /// controller; bus port `sim`). Equal to parsing [`default_config_toml`].
    pub fn default_rig() -> RigConfig {
        default::default_rig()
    }

    /// The four-axis default: [`RigConfig::default_rig`] with a sample rotation stage
    /// (`sample-stage`, ID 4, `sample_phi`, direct drive, −180°…540°, as the camera
    /// turntable's profile). Equal to parsing [`default_config_toml_axes`]`(4)`.
    pub fn default_rig_four_axes() -> RigConfig {
        default::default_rig_four_axes()
    }

    /// Check every value; the first problem found is returned with its field path.
    pub fn validate(&self) -> Result<(), validate::Invalid> {
        validate::validate(self)
    }

    /// The axis that sets `coordinate`, with its index in `axis` order.
    pub fn axis_for(&self, coordinate: Coordinate) -> Option<(usize, &AxisConfig)> {
        self.axes.iter().enumerate().find(|(_, a)| a.coordinate == coordinate)
    }
}

pub use validate::Invalid;

/// A `[sim] material` that names a file by a relative path means the file beside the config
/// (as paths in config files do), not one in the working directory. Presets and absolute paths
/// are kept as written.
fn beside(config_path: &Path, material: &str) -> String {
    let m = Path::new(material);
    if gonio_brdf::Material::preset(material).is_ok() || m.is_absolute() {
        return material.to_string();
    }
    match config_path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(m).display().to_string(),
        _ => material.to_string(),
    }
}
