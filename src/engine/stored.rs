//! Stored calibrations (`gonio calibrate --out white.json`): the versioned file around a
//! `measure::Calibration`, the fingerprint of the config parts a calibration depends on, and the
//! checks (fingerprint, age) that decide whether a capture may use one instead of measuring.
//! Owns the file format; measuring the white reference is `calibrate`'s.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::config::RigConfig;
use crate::measure::Calibration;

/// The `format` field of a calibration file.
pub const CALIBRATION_FORMAT: &str = "gonio-calibration";
/// The format version this build writes and reads.
pub const CALIBRATION_VERSION: u32 = 1;

/// A calibration file: a white-reference calibration with what it was measured on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Always `gonio-calibration`.
    pub format: String,
    /// The format version (`CALIBRATION_VERSION`).
    pub version: u32,
    /// `CARGO_PKG_VERSION` of the gonio that measured it.
    pub gonio_version: String,
    pub fingerprint: Fingerprint,
    pub calibration: Calibration,
}

/// The config parts a calibration depends on, and a stable hash of them.
///
/// Parts (each the canonical JSON of the config values, keys sorted): `camera` — the whole
/// `[camera]` table (backend, program, distance, exposures and every camera setting);
/// `light` — `[light] intensity` and `distance_mm`; `sample` — `[sample] size_mm` and
/// `white_reference_albedo`. The hash is FNV-1a (64 bit, hex) of `part=json\n` for the parts in
/// name order. Servo axes, bus and `[sim]` are not in it: they do not scale the rig constant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fingerprint {
    pub hash: String,
    pub parts: BTreeMap<String, Value>,
}

/// Why a stored calibration cannot be used. Every message names the file (or `inline`).
#[derive(Debug, thiserror::Error)]
pub enum StoredError {
    #[error("calibration {name}: {why}")]
    Unreadable { name: String, why: String },
    #[error("calibration {name} is format version {found}; this gonio reads version {CALIBRATION_VERSION} — measure it again with `gonio calibrate`")]
    Version { name: String, found: u32 },
    #[error("calibration {name} was measured with another rig config (fingerprint {file} ≠ {config}): {differs} — measure it again with `gonio calibrate`")]
    Fingerprint { name: String, file: String, config: String, differs: String },
    #[error("calibration {name} is {age_h:.1} h old, older than [sample] calibration_max_age_h = {max_h} h — measure it again with `gonio calibrate`")]
    Stale { name: String, age_h: f64, max_h: f64 },
    #[error("calibration {name} is dated {ahead_h:.1} h in the future (the clock of the machine that made it?)")]
    Future { name: String, ahead_h: f64 },
}

/// A calibration file as a capture uses it: the file and the name it was given by.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredCalibration {
    /// The path it was read from, or `inline` (a job's JSON).
    pub name: String,
    pub file: CalibrationFile,
}

/// Clock skew tolerated on a calibration's time stamp before it is "in the future".
const FUTURE_SLACK_S: f64 = 300.0;

impl CalibrationFile {
    /// Wraps `calibration`, measured on `config`.
    pub fn new(calibration: Calibration, config: &RigConfig) -> Self {
        Self {
            format: CALIBRATION_FORMAT.into(),
            version: CALIBRATION_VERSION,
            gonio_version: env!("CARGO_PKG_VERSION").into(),
            fingerprint: Fingerprint::of(config),
            calibration,
        }
    }

    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> String {
        // A struct of numbers, strings and maps always serializes.
        serde_json::to_string_pretty(self)
            .map_or_else(|e| format!("{{\"error\": \"{e}\"}}"), |s| s + "\n")
    }
}

impl Fingerprint {
    /// The fingerprint of `config`.
    pub fn of(config: &RigConfig) -> Self {
        let mut parts = BTreeMap::new();
        parts.insert("camera".to_string(), canonical(serde_json::to_value(&config.camera)));
        parts.insert(
            "light".to_string(),
            serde_json::json!({
                "intensity": config.light.intensity,
                "distance_mm": config.light.distance_mm,
            }),
        );
        parts.insert(
            "sample".to_string(),
            serde_json::json!({
                "size_mm": config.sample.size_mm,
                "white_reference_albedo": config.sample.white_reference_albedo,
            }),
        );
        let hash = hash_parts(&parts);
        Self { hash, parts }
    }

    /// The fields that differ between `self` (a file's) and `other` (the config's), as
    /// `part.field: file X, config Y` (or the parts, when their shape differs).
    fn differences(&self, other: &Fingerprint) -> String {
        let mut out = Vec::new();
        let names: std::collections::BTreeSet<&String> =
            self.parts.keys().chain(other.parts.keys()).collect();
        for part in names {
            let (a, b) = (self.parts.get(part), other.parts.get(part));
            match (a.and_then(Value::as_object), b.and_then(Value::as_object)) {
                (Some(a), Some(b)) => {
                    let keys: std::collections::BTreeSet<&String> =
                        a.keys().chain(b.keys()).collect();
                    for k in keys {
                        let (x, y) = (a.get(k), b.get(k));
                        if x != y {
                            out.push(format!("{part}.{k}: file {}, config {}", show(x), show(y)));
                        }
                    }
                }
                _ if a != b => out.push(format!("[{part}] differs")),
                _ => {}
            }
        }
        if out.is_empty() {
            "the fingerprint's hash does not match its own parts (edited file?)".into()
        } else {
            out.join("; ")
        }
    }
}

fn show(v: Option<&Value>) -> String {
    v.map_or_else(|| "(absent)".into(), Value::to_string)
}

/// A value with every object's keys in sorted order (serde_json's map may keep insertion
/// order), so its text is canonical. An unserializable value becomes its error text.
fn canonical(v: Result<Value, serde_json::Error>) -> Value {
    fn sort(v: Value) -> Value {
        match v {
            Value::Object(m) => {
                let sorted: BTreeMap<String, Value> =
                    m.into_iter().map(|(k, v)| (k, sort(v))).collect();
                Value::Object(sorted.into_iter().collect())
            }
            Value::Array(a) => Value::Array(a.into_iter().map(sort).collect()),
            v => v,
        }
    }
    v.map_or_else(|e| Value::String(e.to_string()), sort)
}

/// FNV-1a 64 of `name=json\n` per part in name order, as 16 hex digits.
fn hash_parts(parts: &BTreeMap<String, Value>) -> String {
    let mut text = String::new();
    for (name, v) in parts {
        text += &format!("{name}={}\n", canonical(Ok(v.clone())));
    }
    format!("{:016x}", fnv1a64(text.as_bytes()))
}

/// FNV-1a, 64 bit.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

impl StoredCalibration {
    /// Reads a calibration file (format and version checked; not yet against a config).
    pub fn load(path: &Path) -> Result<Self, StoredError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| StoredError::Unreadable { name: name.clone(), why: e.to_string() })?;
        let v: Value = serde_json::from_str(&text).map_err(|e| StoredError::Unreadable {
            name: name.clone(),
            why: format!("not JSON: {e}"),
        })?;
        Self::from_value(name, v)
    }

    /// A calibration given as a JSON document, named `name` in errors.
    pub fn from_value(name: String, v: Value) -> Result<Self, StoredError> {
        let unreadable = |why: String| StoredError::Unreadable { name: name.clone(), why };
        match v.get("format").and_then(Value::as_str) {
            Some(CALIBRATION_FORMAT) => {}
            other => {
                return Err(unreadable(format!(
                    "`format` is {other:?}, not {CALIBRATION_FORMAT:?} (a file from `gonio calibrate --out`)"
                )))
            }
        }
        match v.get("version").and_then(Value::as_u64) {
            Some(n) if n == u64::from(CALIBRATION_VERSION) => {}
            Some(n) => {
                return Err(StoredError::Version { name, found: n.min(u32::MAX as u64) as u32 })
            }
            None => return Err(unreadable("`version` is missing or not a number".into())),
        }
        let file: CalibrationFile =
            serde_json::from_value(v).map_err(|e| unreadable(e.to_string()))?;
        Ok(Self { name, file })
    }

    /// Refuses the calibration for `config` when its fingerprint differs (naming the fields) or
    /// it is older than `[sample] calibration_max_age_h` at `now_unix_s`.
    pub fn check(&self, config: &RigConfig, now_unix_s: f64) -> Result<(), StoredError> {
        let here = Fingerprint::of(config);
        let theirs = &self.file.fingerprint;
        if theirs.hash != here.hash || hash_parts(&theirs.parts) != theirs.hash {
            return Err(StoredError::Fingerprint {
                name: self.name.clone(),
                file: theirs.hash.clone(),
                config: here.hash.clone(),
                differs: theirs.differences(&here),
            });
        }
        let age_s = now_unix_s - self.file.calibration.when_unix_s;
        let max_h = config.sample.calibration_max_age_h;
        if age_s < -FUTURE_SLACK_S {
            return Err(StoredError::Future { name: self.name.clone(), ahead_h: -age_s / 3600.0 });
        }
        if !age_s.is_finite() || age_s / 3600.0 > max_h {
            return Err(StoredError::Stale {
                name: self.name.clone(),
                age_h: age_s / 3600.0,
                max_h,
            });
        }
        Ok(())
    }

    /// What the run records about it (event log, export sidecar).
    pub fn reference(&self) -> Value {
        serde_json::json!({
            "kind": "stored",
            "name": self.name,
            "fingerprint": self.file.fingerprint.hash,
            "when_unix_s": self.file.calibration.when_unix_s,
            "format_version": self.file.version,
        })
    }
}

/// Seconds since the Unix epoch now (0 before it).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingerprint_is_stable_and_names_what_differs() {
        let a = RigConfig::default_rig();
        assert_eq!(Fingerprint::of(&a), Fingerprint::of(&a.clone()));
        assert_eq!(Fingerprint::of(&a).hash.len(), 16);
        let mut b = a.clone();
        b.axes[0].settle_ms += 5.0; // not a part: same fingerprint
        b.sim.seed += 1;
        assert_eq!(Fingerprint::of(&a), Fingerprint::of(&b));
        b.camera.distance_mm += 1.0;
        let (fa, fb) = (Fingerprint::of(&a), Fingerprint::of(&b));
        assert_ne!(fa.hash, fb.hash);
        let d = fa.differences(&fb);
        assert!(d.contains("camera.distance_mm") && !d.contains("light"), "{d}");
    }

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // From the FNV reference test suite (Fowler, Noll, Vo).
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
