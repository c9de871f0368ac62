//! Fault injection: what can go wrong on a real bus, configurable and seeded — flipped bits,
//! dropped, truncated and late replies, a half-duplex adapter's echo, an overload on a named
//! axis after N moves — parsed from a compact string (`--faults`) or a config table, and the
//! counters of what was injected. Applying faults to bytes is the bus's job.
//!
//! Grammar of the compact form (items separated by commas, whitespace ignored):
//!
//! ```text
//! SPEC  := "" | "none" | ITEM ("," ITEM)*
//! ITEM  := ("flip" | "drop" | "truncate" | "late") "=" PROB   probability per status packet
//!        | "late_ms=" MS                                       extra delay of a late reply (default 50)
//!        | "echo"                                              echo every instruction byte back
//!        | "overload=" AXIS "@" N                              overload AXIS on its N-th move (N ≥ 1)
//! ```
//!
//! e.g. `flip=0.02,drop=0.02,truncate=0.02,late=0.02,echo,overload=camera_turntable@50`.
//! The four probabilities are exclusive per status packet and must sum to at most 1.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// An overload on one axis.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overload {
    /// The axis name (`AxisSpec::name`).
    pub axis: String,
    /// The overload latches when this axis starts its N-th move (counted from start or from the
    /// last `set_faults`): a Goal Position that sends it somewhere it is not.
    pub after_moves: u32,
}

/// Which faults to inject, and how often.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultSpec {
    /// Probability that one bit of a status packet is flipped.
    pub flip: f64,
    /// Probability that a status packet is not sent.
    pub drop: f64,
    /// Probability that a status packet is cut short.
    pub truncate: f64,
    /// Probability that a status packet arrives `late_ms` late.
    pub late: f64,
    /// Extra delay of a late reply, ms.
    pub late_ms: f64,
    /// Echo every byte the host sends (a half-duplex adapter without echo suppression).
    pub echo: bool,
    pub overload: Option<Overload>,
}

impl Default for FaultSpec {
    fn default() -> Self {
        FaultSpec {
            flip: 0.0,
            drop: 0.0,
            truncate: 0.0,
            late: 0.0,
            late_ms: 50.0,
            echo: false,
            overload: None,
        }
    }
}

/// A bad item in a fault spec.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("fault spec item `{item}`: {reason}")]
pub struct FaultParseError {
    pub item: String,
    pub reason: String,
}

impl FaultSpec {
    /// No faults.
    pub fn none() -> Self {
        Self::default()
    }

    /// True when nothing is injected.
    pub fn is_none(&self) -> bool {
        self.flip + self.drop + self.truncate + self.late == 0.0
            && !self.echo
            && self.overload.is_none()
    }

    fn check(&self) -> Result<(), FaultParseError> {
        let err = |item: &str, reason: &str| {
            Err(FaultParseError { item: item.to_string(), reason: reason.to_string() })
        };
        for (name, p) in [
            ("flip", self.flip),
            ("drop", self.drop),
            ("truncate", self.truncate),
            ("late", self.late),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return err(&format!("{name}={p}"), "probability must be in [0, 1]");
            }
        }
        if self.flip + self.drop + self.truncate + self.late > 1.0 + 1e-12 {
            return err("flip+drop+truncate+late", "the probabilities must sum to at most 1");
        }
        if !(self.late_ms.is_finite() && self.late_ms >= 0.0) {
            return err(&format!("late_ms={}", self.late_ms), "must be a finite number ≥ 0");
        }
        if let Some(o) = &self.overload {
            if o.axis.is_empty() || o.after_moves == 0 {
                return err(
                    &format!("overload={}@{}", o.axis, o.after_moves),
                    "needs AXIS@N, N ≥ 1",
                );
            }
        }
        Ok(())
    }

    /// Checks that the overload names one of `axes`.
    pub fn validate_axes<'a>(
        &self,
        axes: impl IntoIterator<Item = &'a str>,
    ) -> Result<(), SimError> {
        self.check()?;
        if let Some(o) = &self.overload {
            let names: Vec<&str> = axes.into_iter().collect();
            if !names.iter().any(|n| same_axis(n, &o.axis)) {
                return Err(FaultParseError {
                    item: format!("overload={}@{}", o.axis, o.after_moves),
                    reason: format!("no axis named `{}` (axes: {})", o.axis, names.join(", ")),
                }
                .into());
            }
        }
        Ok(())
    }
}

/// Axis names match with `-` and `_` taken as the same (`camera_turntable` = `camera-turntable`).
pub fn same_axis(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .all(|(x, y)| x == y || (x == b'-' || x == b'_') && (y == b'-' || y == b'_'))
}

impl FromStr for FaultSpec {
    type Err = FaultParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut spec = FaultSpec::default();
        let s = s.trim();
        if s.is_empty() || s == "none" {
            return Ok(spec);
        }
        for raw in s.split(',') {
            let item = raw.trim();
            let err =
                |reason: &str| FaultParseError { item: item.to_string(), reason: reason.into() };
            let (key, value) = match item.split_once('=') {
                Some((k, v)) => (k.trim(), Some(v.trim())),
                None => (item, None),
            };
            let number = |v: Option<&str>| -> Result<f64, FaultParseError> {
                let v = v.ok_or_else(|| err("needs a value (KEY=VALUE)"))?;
                v.parse::<f64>().map_err(|_| err("the value is not a number"))
            };
            match key {
                "flip" => spec.flip = number(value)?,
                "drop" => spec.drop = number(value)?,
                "truncate" => spec.truncate = number(value)?,
                "late" => spec.late = number(value)?,
                "late_ms" => spec.late_ms = number(value)?,
                "echo" => {
                    if value.is_some() {
                        return Err(err("`echo` takes no value"));
                    }
                    spec.echo = true;
                }
                "overload" => {
                    let v = value.ok_or_else(|| err("needs AXIS@N"))?;
                    let (axis, n) = v.split_once('@').ok_or_else(|| err("needs AXIS@N"))?;
                    let after_moves =
                        n.trim().parse::<u32>().map_err(|_| err("N must be a whole number ≥ 1"))?;
                    spec.overload = Some(Overload { axis: axis.trim().to_string(), after_moves });
                }
                "" => return Err(err("empty item")),
                _ => {
                    return Err(err(
                        "unknown fault kind; expected flip, drop, truncate, late, late_ms, echo, overload",
                    ))
                }
            }
            // Per-item range check so the error names this item.
            let mut one = FaultSpec { late_ms: spec.late_ms, ..FaultSpec::default() };
            match key {
                "flip" => one.flip = spec.flip,
                "drop" => one.drop = spec.drop,
                "truncate" => one.truncate = spec.truncate,
                "late" => one.late = spec.late,
                "overload" => one.overload = spec.overload.clone(),
                _ => {}
            }
            one.check()
                .map_err(|e| FaultParseError { item: item.to_string(), reason: e.reason })?;
        }
        spec.check()?;
        Ok(spec)
    }
}

impl fmt::Display for FaultSpec {
    /// The compact form (parses back to the same spec).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut items = Vec::new();
        for (name, p) in [
            ("flip", self.flip),
            ("drop", self.drop),
            ("truncate", self.truncate),
            ("late", self.late),
        ] {
            if p > 0.0 {
                items.push(format!("{name}={p}"));
            }
        }
        if self.late > 0.0 || self.late_ms != FaultSpec::default().late_ms {
            items.push(format!("late_ms={}", self.late_ms));
        }
        if self.echo {
            items.push("echo".into());
        }
        if let Some(o) = &self.overload {
            items.push(format!("overload={}@{}", o.axis, o.after_moves));
        }
        if items.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&items.join(","))
        }
    }
}

/// The table form in a config (every key optional).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Table {
    #[serde(default)]
    flip: f64,
    #[serde(default)]
    drop: f64,
    #[serde(default)]
    truncate: f64,
    #[serde(default)]
    late: f64,
    #[serde(default = "default_late_ms")]
    late_ms: f64,
    #[serde(default)]
    echo: bool,
    #[serde(default)]
    overload: Option<Overload>,
}

fn default_late_ms() -> f64 {
    50.0
}

impl<'de> Deserialize<'de> for FaultSpec {
    /// Either the compact string or a table with the same keys (errors keep serde's detail).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = FaultSpec;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a fault spec string like \"drop=0.02,echo\" or a table")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<FaultSpec, E> {
                s.parse().map_err(E::custom)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, m: A) -> Result<FaultSpec, A::Error> {
                let t = Table::deserialize(serde::de::value::MapAccessDeserializer::new(m))?;
                let spec = FaultSpec {
                    flip: t.flip,
                    drop: t.drop,
                    truncate: t.truncate,
                    late: t.late,
                    late_ms: t.late_ms,
                    echo: t.echo,
                    overload: t.overload,
                };
                spec.check().map_err(serde::de::Error::custom)?;
                Ok(spec)
            }
        }
        d.deserialize_any(V)
    }
}

/// What the simulator saw and injected since start (monotonic counters).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SimStats {
    /// Instruction packets decoded on the bus (any ID).
    pub instructions: u64,
    /// Status packets the devices produced (before faults).
    pub replies: u64,
    /// Packets rejected by the devices' decoder (CRC, length, …).
    pub bad_packets: u64,
    /// Instructions dropped by the byte-gap rule (> 1.5 ms between bytes).
    pub gap_drops: u64,
    /// Status packets with one bit flipped.
    pub flipped: u64,
    /// Status packets not sent.
    pub dropped: u64,
    /// Status packets cut short.
    pub truncated: u64,
    /// Status packets sent late.
    pub late: u64,
    /// Instruction packets echoed back.
    pub echoed: u64,
    /// Overloads latched.
    pub overloads: u64,
}

impl SimStats {
    /// Faults injected into status packets (flipped + dropped + truncated + late).
    pub fn reply_faults(&self) -> u64 {
        self.flipped + self.dropped + self.truncated + self.late
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compact_form_parses_and_round_trips() {
        let s = "flip=0.02, drop=0.02,truncate=0.02,late=0.02,echo,overload=camera_turntable@50";
        let f: FaultSpec = s.parse().unwrap();
        assert_eq!((f.flip, f.drop, f.truncate, f.late, f.echo), (0.02, 0.02, 0.02, 0.02, true));
        assert_eq!(f.overload, Some(Overload { axis: "camera_turntable".into(), after_moves: 50 }));
        assert_eq!(f.to_string().parse::<FaultSpec>().unwrap(), f);
        assert!("none".parse::<FaultSpec>().unwrap().is_none());
        assert!("".parse::<FaultSpec>().unwrap().is_none());
    }

    #[test]
    fn errors_name_the_bad_item() {
        for (s, item) in [
            ("flip=0.1,drop=2", "drop=2"),
            ("flip=x", "flip=x"),
            ("echo,wobble=3", "wobble=3"),
            ("overload=light_arm", "overload=light_arm"),
            ("overload=light_arm@0", "overload=light_arm@0"),
            ("late", "late"),
            ("echo=1", "echo=1"),
        ] {
            let e = s.parse::<FaultSpec>().unwrap_err();
            assert_eq!(e.item, item, "{s}: {e}");
            assert!(e.to_string().contains(item));
        }
        let e = "flip=0.6,drop=0.6".parse::<FaultSpec>().unwrap_err();
        assert!(e.reason.contains("sum"), "{e}");
    }

    #[test]
    fn deserializes_from_string_or_table() {
        #[derive(Deserialize)]
        struct C {
            faults: FaultSpec,
        }
        let a: C = toml::from_str(r#"faults = "drop=0.1,echo""#).unwrap();
        assert_eq!((a.faults.drop, a.faults.echo), (0.1, true));
        let b: C = toml::from_str(
            "[faults]\nflip = 0.05\noverload = { axis = \"light_arm\", after_moves = 3 }\n",
        )
        .unwrap();
        assert_eq!(b.faults.flip, 0.05);
        assert_eq!(b.faults.overload.unwrap().after_moves, 3);
        assert!(toml::from_str::<C>("[faults]\nflipp = 0.05\n").is_err());
        let e = toml::from_str::<C>(r#"faults = "drop=7""#).err().unwrap().to_string();
        assert!(e.contains("drop=7"), "{e}");
    }
}
