//! PAB-Opto BRDF text files, one per incidence direction, as Radiance's `pabopto2bsdf`
//! (`src/cv/pabopto2bsdf.c`, `init_pabopto_inp`/`add_pabopto_inp`) and RGL's Tekari read them:
//! a `#` header (`sample_name "…"`, `format: theta phi BRDF`, `intheta`, `inphi`, `upphi`,
//! `colorimetry: CIE-Y` or `CIE-XYZ`, `datapoints_in_file`), then rows `θo φo value…` in
//! degrees. Values are linear-sRGB f converted to CIE Y (or XYZ, D65). Owns the writer and
//! its reader; which directions go in is the caller's.

use std::collections::BTreeMap;

/// Linear sRGB (Rec. 709 primaries, D65) to CIE XYZ (IEC 61966-2-1).
const RGB_TO_XYZ: [[f64; 3]; 3] =
    [[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]];

/// Colour columns of a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colorimetry {
    /// One column, CIE Y (the luminance of the linear-sRGB value).
    Y,
    /// Three columns, CIE X Y Z.
    Xyz,
}

/// One incidence direction's file content.
#[derive(Clone, Debug, PartialEq)]
pub struct PabFile {
    pub sample_name: String,
    pub theta_i_deg: f64,
    pub phi_i_deg: f64,
    pub colorimetry: Colorimetry,
    /// (θo, φo in degrees, values: 1 or 3).
    pub rows: Vec<(f64, f64, Vec<f64>)>,
}

/// CIE XYZ of a linear-sRGB value.
pub fn xyz(rgb: [f64; 3]) -> [f64; 3] {
    RGB_TO_XYZ.map(|r| r[0] * rgb[0] + r[1] * rgb[1] + r[2] * rgb[2])
}

/// The file's values for an RGB f.
pub fn values(rgb: [f64; 3], c: Colorimetry) -> Vec<f64> {
    match c {
        Colorimetry::Y => vec![xyz(rgb)[1]],
        Colorimetry::Xyz => xyz(rgb).to_vec(),
    }
}

impl PabFile {
    /// The file's text (values at full round-trip precision).
    pub fn text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("#sample_name \"{}\"\n", self.sample_name.replace(['"', '\n'], " ")));
        s.push_str("#format: theta phi BRDF\n");
        s.push_str(&format!(
            "#intheta {:?}\n#inphi {:?}\n#upphi 0\n",
            self.theta_i_deg, self.phi_i_deg
        ));
        let c = match self.colorimetry {
            Colorimetry::Y => "CIE-Y",
            Colorimetry::Xyz => "CIE-XYZ",
        };
        s.push_str(&format!("#colorimetry: {c}\n#datapoints_in_file: {}\n", self.rows.len()));
        for (t, p, v) in &self.rows {
            let v: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
            s.push_str(&format!("{t:?}\t{p:?}\t{}\n", v.join("\t")));
        }
        s
    }

    /// Parses a file as `pabopto2bsdf` does, stricter: `format: theta phi BRDF`, `intheta` and
    /// `inphi` are required; every row has θo, φo and 1 (CIE-Y) or 3 (CIE-XYZ) numbers. Errors
    /// name the line.
    pub fn parse(text: &str) -> Result<Self, (usize, String)> {
        let mut name = String::new();
        let (mut ti, mut pi, mut fmt, mut colour) = (None, None, false, Colorimetry::Y);
        let mut rows = Vec::new();
        for (k, line) in text.lines().enumerate() {
            let n = k + 1;
            if let Some(h) = line.strip_prefix('#') {
                let h = h.trim();
                let num = |v: &str| v.trim().parse::<f64>().ok().filter(|x| x.is_finite());
                if let Some(v) = h.strip_prefix("sample_name") {
                    name = v.trim().trim_matches('"').to_string();
                } else if let Some(v) = h.strip_prefix("format:") {
                    let v: Vec<&str> = v.split_whitespace().collect();
                    if v.len() != 3
                        || v[0] != "theta"
                        || v[1] != "phi"
                        || !v[2].eq_ignore_ascii_case("BRDF")
                    {
                        return Err((
                            n,
                            format!("format `{}`: expected `theta phi BRDF`", v.join(" ")),
                        ));
                    }
                    fmt = true;
                } else if let Some(v) = h.strip_prefix("intheta") {
                    ti =
                        Some(num(v).ok_or((n, format!("intheta `{}` is not a number", v.trim())))?);
                } else if let Some(v) = h.strip_prefix("inphi") {
                    pi = Some(num(v).ok_or((n, format!("inphi `{}` is not a number", v.trim())))?);
                } else if let Some(v) = h.strip_prefix("colorimetry:") {
                    colour = match v.trim() {
                        c if c.eq_ignore_ascii_case("CIE-Y") => Colorimetry::Y,
                        c if c.eq_ignore_ascii_case("CIE-XYZ") => Colorimetry::Xyz,
                        c => {
                            return Err((
                                n,
                                format!("colorimetry `{c}`: expected CIE-Y or CIE-XYZ"),
                            ))
                        }
                    };
                }
                continue;
            }
            if line.trim().is_empty() {
                continue;
            }
            let want = 2 + if colour == Colorimetry::Y { 1 } else { 3 };
            let v: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse::<f64>).collect();
            match v {
                Ok(v) if v.len() == want && v.iter().all(|x| x.is_finite()) => {
                    rows.push((v[0], v[1], v[2..].to_vec()))
                }
                _ => return Err((n, format!("expected {want} numbers (theta phi value…)"))),
            }
        }
        if !fmt {
            return Err((1, "no `#format: theta phi BRDF` line".into()));
        }
        let (Some(theta_i_deg), Some(phi_i_deg)) = (ti, pi) else {
            return Err((
                1,
                "no `#intheta` / `#inphi` line: the incident direction is unknown".into(),
            ));
        };
        Ok(PabFile { sample_name: name, theta_i_deg, phi_i_deg, colorimetry: colour, rows })
    }
}

/// Groups (pose, f) by incidence direction (θi, φi rounded to 0.001°) into files.
pub fn files_of(
    entries: impl IntoIterator<Item = (crate::pose::Pose, [f64; 3])>,
    sample_name: &str,
    colorimetry: Colorimetry,
) -> Vec<PabFile> {
    let mut by: BTreeMap<(i64, i64), PabFile> = BTreeMap::new();
    for (p, f) in entries {
        let key = ((p.theta_i_deg * 1000.0).round() as i64, (p.phi_i_deg * 1000.0).round() as i64);
        by.entry(key)
            .or_insert_with(|| PabFile {
                sample_name: sample_name.to_string(),
                theta_i_deg: key.0 as f64 / 1000.0,
                phi_i_deg: key.1 as f64 / 1000.0,
                colorimetry,
                rows: Vec::new(),
            })
            .rows
            .push((p.theta_o_deg, p.phi_o_deg, values(f, colorimetry)));
    }
    by.into_values().collect()
}

/// A file name for an incidence direction: `ti030.000_pi000.000.txt`.
pub fn file_name(f: &PabFile) -> String {
    format!("ti{:07.3}_pi{:07.3}.txt", f.theta_i_deg, f.phi_i_deg.rem_euclid(360.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;

    #[test]
    fn round_trip_to_printed_precision() {
        let e = vec![
            (Pose::new(30.0, 0.0, 45.0, 180.0), [0.1, 0.2, 0.3]),
            (Pose::new(30.0, 0.0, 10.0, 90.0), [1.0 / 3.0, 0.0, 2.0]),
            (Pose::new(0.0, 0.0, 10.0, 0.0), [1.0, 1.0, 1.0]),
        ];
        for c in [Colorimetry::Y, Colorimetry::Xyz] {
            let files = files_of(e.clone(), "x", c);
            assert_eq!(files.len(), 2);
            for f in &files {
                assert_eq!(&PabFile::parse(&f.text()).unwrap(), f);
            }
        }
        assert!((xyz([1.0; 3])[1] - 1.0).abs() < 1e-12, "white has Y = 1");
    }

    #[test]
    fn bad_files_name_the_line() {
        let e = PabFile::parse("#format: theta phi BRDF\n#intheta 0\n#inphi 0\n1 2\n").unwrap_err();
        assert_eq!(e.0, 4);
        let e = PabFile::parse("#format: theta phi DSF\n").unwrap_err();
        assert_eq!(e.0, 1);
        assert!(PabFile::parse("#format: theta phi BRDF\n1 2 3\n").is_err());
    }
}
