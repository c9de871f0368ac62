//! Renderer and exchange formats (issue 16): every `.bsdf` gonio writes is loaded by Mitsuba 3
//! (pip `mitsuba`, `measured`: `scalar_rgb` for RGB files, `scalar_spectral` for spectral ones)
//! at 2,000 random pairs against its material; our reader (a port of Mitsuba's) agrees; each
//! reader reads back what its writer wrote; a fit of a MERL file written from a known material
//! recovers it; malformed files are clear errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use glam::DVec3;
use gonio::export::{self, read_table, rgl, TableFormat};
use gonio::fit::{fit, FitModel, ModelChoice};
use gonio_brdf::{Brdf, Conductor, CookTorrance, Diffuse, FresnelKind, Material, Normalization};
use rand::{Rng, SeedableRng};

/// A fitted-plastic-like material: classic Cook–Torrance, Lambert diffuse, n = 1.5.
fn plastic(m: f64) -> Material {
    CookTorrance {
        kd: [0.45, 0.12, 0.06],
        ks: [0.5; 3],
        roughness: m,
        ior: 1.5,
        normalization: Normalization::Classic,
        diffuse: Diffuse::Lambert,
        fresnel: FresnelKind::Exact,
    }
    .into()
}

fn gold(m: f64) -> Material {
    Conductor {
        ks: [1.0; 3],
        roughness: m,
        eta: [0.14, 0.43, 1.38],
        k: [3.697, 2.455, 1.914],
        normalization: Normalization::Classic,
        fresnel: FresnelKind::Exact,
    }
    .into()
}

/// `n` direction pairs, each direction uniform in solid angle over θ ≤ 85° (the rig's reach).
fn random_pairs(n: usize, seed: u64) -> Vec<(DVec3, DVec3)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let c_min = 85f64.to_radians().cos();
    let mut dir = || {
        let c: f64 = rng.random_range(c_min..1.0);
        let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let s = (1.0 - c * c).sqrt();
        DVec3::new(s * phi.cos(), s * phi.sin(), c)
    };
    (0..n).map(|_| (dir(), dir())).collect()
}

/// Relative RMS error per channel, √(Σ(a − b)²/Σb²), and the worst decile: the 90th
/// percentile and the maximum of |a − b| / rms(b).
fn errors<const N: usize>(got: &[[f64; N]], want: &[[f64; N]]) -> ([f64; N], [f64; N], [f64; N]) {
    let mut rel = [0.0; N];
    let mut p90 = [0.0; N];
    let mut max = [0.0; N];
    for c in 0..N {
        let num: f64 = got.iter().zip(want).map(|(a, b)| (a[c] - b[c]).powi(2)).sum();
        let den: f64 = want.iter().map(|b| b[c] * b[c]).sum();
        rel[c] = (num / den).sqrt();
        let rms = (den / want.len() as f64).sqrt();
        let mut e: Vec<f64> =
            got.iter().zip(want).map(|(a, b)| (a[c] - b[c]).abs() / rms).collect();
        e.sort_by(f64::total_cmp);
        p90[c] = e[e.len() * 9 / 10];
        max[c] = e[e.len() - 1];
    }
    (rel, p90, max)
}

fn paths(p: &[PathBuf]) -> Vec<String> {
    p.iter().map(|p| p.display().to_string()).collect()
}

fn pair_rows(pairs: &[(DVec3, DVec3)]) -> Vec<[f64; 6]> {
    pairs.iter().map(|(a, b)| [a.x, a.y, a.z, b.x, b.y, b.z]).collect()
}

/// Runs `tests/mitsuba/eval_measured.py` on RGB `bsdf` files and `xml` materials at `pairs`:
/// f·cosθo per file. A missing mitsuba fails with the install hint.
fn mitsuba_eval(bsdf: &[PathBuf], xml: &[PathBuf], pairs: &[(DVec3, DVec3)]) -> serde_json::Value {
    mitsuba_run(
        serde_json::json!({"bsdf": paths(bsdf), "xml": paths(xml), "pairs": pair_rows(pairs)}),
    )
}

/// The script on a job (see its doc string).
fn mitsuba_run(job: serde_json::Value) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mitsuba/eval_measured.py");
    let child = Command::new("python3")
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = child.unwrap_or_else(|e| {
        panic!("python3 is needed to run {}: {e}; install python3 and `python3 -m pip install mitsuba==3.9.1`", script.display())
    });
    // The job is written from a thread while the output is read (neither pipe can fill and
    // stall the other), and a script that exits early (mitsuba missing) leaves a broken pipe
    // here, not a panic that would hide its install hint.
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || {
        use std::io::Write;
        let _ = stdin.write_all(job.to_string().as_bytes());
    });
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "Mitsuba 3 is needed for this test (`python3 -m pip install mitsuba==3.9.1`, as tests/setup.sh \
         does): {} {stderr}",
        out.status
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn values(v: &serde_json::Value, key: &Path, pairs: &[(DVec3, DVec3)]) -> Vec<[f64; 3]> {
    let rows = v[key.display().to_string()].as_array().unwrap();
    rows.iter()
        .zip(pairs)
        .map(|(r, (_, wo))| {
            let r = r.as_array().unwrap();
            [0, 1, 2].map(|c| r[c].as_f64().unwrap() / wo.z)
        })
        .collect()
}

#[test]
fn rgl_files_match_their_material_in_mitsuba() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, Material)> = vec![
        ("plastic-m0.10", plastic(0.10)),
        ("plastic-m0.25", plastic(0.25)),
        ("plastic-m0.40", plastic(0.40)),
        ("gold-m0.20", gold(0.20)),
    ];
    let res = rgl::RglResolution::default();
    let mut files = Vec::new();
    for (name, m) in &cases {
        let path = dir.path().join(format!("{name}.bsdf"));
        let r = export::write_rgl_from_material(m, None, None, res, &path).unwrap();
        assert_eq!(r.bytes as u64, std::fs::metadata(&path).unwrap().len());
        files.push(path);
    }
    let pairs = random_pairs(2000, 16);
    let mitsuba = mitsuba_eval(&files, &[], &pairs);
    println!(
        "Mitsuba {} at {} random pairs (θ ≤ 85°), resolution {res:?}",
        mitsuba["mitsuba_version"],
        pairs.len()
    );
    for ((name, m), path) in cases.iter().zip(&files) {
        let got = values(&mitsuba, path, &pairs);
        let want: Vec<[f64; 3]> = pairs.iter().map(|(a, b)| m.eval(*a, *b)).collect();
        let (rel, p90, max) = errors(&got, &want);
        println!(
            "{name}: relative RMS error R {:.3}% G {:.3}% B {:.3}%; worst decile from \
             |Δ|/rms = {:.4}/{:.4}/{:.4} (p90) to {:.3}/{:.3}/{:.3} (max)",
            100.0 * rel[0],
            100.0 * rel[1],
            100.0 * rel[2],
            p90[0],
            p90[1],
            p90[2],
            max[0],
            max[1],
            max[2]
        );
        for (c, e) in rel.iter().enumerate() {
            assert!(*e < 0.02, "{name} channel {c}: relative RMS {e:.4} ≥ 2 %");
        }
        // Our reader is a port of Mitsuba's evaluation: the two agree far closer than either
        // agrees with the model.
        let ours = rgl::RglBsdf::from_bytes(&std::fs::read(path).unwrap()).unwrap();
        let mine: Vec<[f64; 3]> = pairs.iter().map(|(a, b)| ours.eval(*a, *b)).collect();
        let (rel, _, _) = errors(&mine, &got);
        assert!(rel.iter().all(|&e| e < 1e-3), "{name}: our reader vs Mitsuba {rel:?}");
    }
}

/// The full-φi files of the spectral test: θi slices, N and azimuths (kept small: the file
/// has azimuths + 1 φi slices), and how close (relative RMS) they must evaluate to their
/// material and to the isotropic file of that resolution. The readers interpolate linearly in
/// φi between values at one m, so the error grows as (2π/azimuths)², fastest at grazing ωo.
const FULL_THETA_I: usize = 24;
const FULL_WARP: usize = 64;
const FULL_AZIMUTHS: usize = 24;
const FULL_TOL: f64 = 0.04;

/// The four bands of the spectral comparison (nm): Mitsuba's and pbrt-v4's 360–830 nm split
/// so that each holds one of the uplift's knots or its ends.
const BANDS_NM: [(f64, f64); 4] = [(360.0, 460.0), (460.0, 560.0), (560.0, 660.0), (660.0, 830.0)];

/// Four wavelengths per pair (nm), one uniform in each of [`BANDS_NM`].
fn random_wavelengths(n: usize, seed: u64) -> Vec<[f64; 4]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| BANDS_NM.map(|(a, b)| rng.random_range(a..b))).collect()
}

/// Issue 16: every spectral `.bsdf` we write, isotropic at the default resolution and over the
/// full φi range, is loaded by Mitsuba 3 (`scalar_spectral`, the `measured` BSDF, one process
/// for all files) and evaluated at 2,000 random pairs, each at four random wavelengths, against
/// the material's uplifted spectrum (`rgl::spectral::spectrum` of its RGB f). Also: our
/// reader agrees with Mitsuba; the full-φi file evaluates as the isotropic one of its
/// resolution.
#[test]
fn spectral_rgl_files_match_their_material_in_mitsuba() {
    use rgl::{PhiRange, RglLayout, RglOptions, Values};
    let dir = tempfile::tempdir().unwrap();
    let res = rgl::RglResolution::default();
    let iso = RglLayout { phi: PhiRange::Isotropic, values: Values::Spectral };
    let full_res = rgl::RglResolution { theta_i: FULL_THETA_I, warp: FULL_WARP, ndf: 64 };
    let full =
        RglLayout { phi: PhiRange::Full { azimuths: FULL_AZIMUTHS }, values: Values::Spectral };
    let cases: Vec<(&str, Material, RglOptions)> = vec![
        ("plastic-m0.10", plastic(0.10), RglOptions { res, layout: iso }),
        ("plastic-m0.25", plastic(0.25), RglOptions { res, layout: iso }),
        ("plastic-m0.40", plastic(0.40), RglOptions { res, layout: iso }),
        ("gold-m0.20", gold(0.20), RglOptions { res, layout: iso }),
        ("plastic-m0.25-iso-small", plastic(0.25), RglOptions { res: full_res, layout: iso }),
        ("plastic-m0.25-full", plastic(0.25), RglOptions { res: full_res, layout: full }),
        ("gold-m0.20-iso-small", gold(0.20), RglOptions { res: full_res, layout: iso }),
        ("gold-m0.20-full", gold(0.20), RglOptions { res: full_res, layout: full }),
    ];
    let mut files = Vec::new();
    for (name, m, opts) in &cases {
        let path = dir.path().join(format!("{name}.bsdf"));
        let r = export::write_rgl_from_material(m, None, None, *opts, &path).unwrap();
        assert_eq!(r.bytes as u64, std::fs::metadata(&path).unwrap().len());
        files.push(path);
    }
    let pairs = random_pairs(2000, 18);
    let wl = random_wavelengths(pairs.len(), 19);
    let mitsuba = mitsuba_run(serde_json::json!({
        "spectral": paths(&files), "pairs": pair_rows(&pairs), "wavelengths": wl,
    }));
    println!(
        "Mitsuba {} scalar_spectral at {} random pairs (θ ≤ 85°), one wavelength per pair in \
         each band {BANDS_NM:?} nm",
        mitsuba["mitsuba_version"],
        pairs.len()
    );
    let mut by_name = std::collections::HashMap::new();
    for ((name, m, opts), path) in cases.iter().zip(&files) {
        let rows = mitsuba[path.display().to_string()].as_array().unwrap();
        let got: Vec<[f64; 4]> = rows
            .iter()
            .zip(&pairs)
            .map(|(r, (_, wo))| [0, 1, 2, 3].map(|c| r[c].as_f64().unwrap() / wo.z))
            .collect();
        let want: Vec<[f64; 4]> = pairs
            .iter()
            .zip(&wl)
            .map(|((a, b), l)| {
                let f = m.eval(*a, *b);
                l.map(|l| rgl::spectral::spectrum(f, l))
            })
            .collect();
        let (rel, p90, max) = errors(&got, &want);
        let pct = rel.map(|e| format!("{:.3}%", 100.0 * e));
        println!(
            "{name} ({:?}, {:?}): relative RMS error per band {pct:?}; worst decile |Δ|/rms \
             {p90:.4?} (p90) to {max:.3?} (max)",
            opts.res, opts.layout.phi
        );
        let tol = if opts.res == res { 0.02 } else { FULL_TOL };
        for (c, e) in rel.iter().enumerate() {
            assert!(*e < tol, "{name} band {:?}: relative RMS {e:.4} ≥ {tol}", BANDS_NM[c]);
        }
        let ours = rgl::RglBsdf::from_bytes(&std::fs::read(path).unwrap()).unwrap();
        assert!(ours.spectral && ours.isotropic == (opts.layout.phi == PhiRange::Isotropic));
        let mine: Vec<[f64; 4]> = pairs
            .iter()
            .zip(&wl)
            .map(|((a, b), l)| {
                let v = ours.eval_cos_at(*a, *b, &l.map(|l| l as f32));
                [0, 1, 2, 3].map(|c| v[c] / b.z)
            })
            .collect();
        let (rel, _, _) = errors(&mine, &got);
        assert!(rel.iter().all(|&e| e < 1e-3), "{name}: our reader vs Mitsuba {rel:?}");
        by_name.insert(*name, got);
    }
    for m in ["plastic-m0.25", "gold-m0.20"] {
        let (f, i) =
            (&by_name[format!("{m}-full").as_str()], &by_name[format!("{m}-iso-small").as_str()]);
        let (rel, _, _) = errors(f, i);
        println!("{m}: full φi ({FULL_AZIMUTHS} azimuths) against the isotropic file in Mitsuba: {rel:.4?}");
        assert!(rel.iter().all(|&e| e < FULL_TOL), "{m}: full vs isotropic {rel:?}");
    }
}

/// A run-like table of a material at the rig's kind of directions.
fn model_rows(m: &Material, n: usize) -> Vec<(DVec3, DVec3, [f64; 3])> {
    random_pairs(n, 5).into_iter().map(|(a, b)| (a, b, m.eval(a, b))).collect()
}

/// Relative RMS error (R) of a table's samples against a material at their angles.
fn table_error(t: &gonio::export::Table, m: &Material) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for s in &t.samples {
        let f = m.eval(s.measured.wi(), s.measured.wo());
        num += (s.brdf[0] - f[0]).powi(2);
        den += f[0] * f[0];
    }
    (num / den).sqrt()
}

#[test]
fn astm_and_rgl_tables_read_back_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let m = plastic(0.2);
    // ASTM from a material: read back exactly (full-precision text).
    let astm = dir.path().join("t.astm");
    let n = export::write_astm_from_material(&m, None, &astm).unwrap();
    let t = read_table(&astm, None).unwrap();
    assert_eq!((t.format, t.samples.len()), (TableFormat::Astm, n));
    let dirs = export::astm::model_directions();
    for (s, (wi, wo)) in t.samples.iter().zip(&dirs) {
        assert_eq!(s.brdf, m.eval(*wi, *wo), "values are exact");
        assert!((s.measured.wo() - *wo).length() < 1e-12);
    }
    // RGL: the tensor's f32 fields come back bit for bit, and the nodes read as samples hold
    // the model at the node directions (to f32 and the interpolation at exact nodes).
    let bsdf = dir.path().join("t.bsdf");
    let res = rgl::RglResolution { theta_i: 6, warp: 16, ndf: 32 };
    export::write_rgl_from_material(&m, None, None, res, &bsdf).unwrap();
    let bytes = std::fs::read(&bsdf).unwrap();
    let tf = rgl::TensorFile::from_bytes(&bytes).unwrap();
    assert_eq!(tf.to_bytes(), bytes, "reading and writing again is bit-exact");
    let want = rgl::tensor_from_brdf(&m, res, "x").unwrap();
    assert_eq!(tf.get("rgb").unwrap().bytes, want.get("rgb").unwrap().bytes);
    let t = read_table(&bsdf, None).unwrap();
    assert_eq!(t.format, TableFormat::Rgl);
    assert!(t.samples.len() > 6 * 16 * 16 / 2, "{}", t.samples.len());
    let e = table_error(&t, &m);
    assert!(e < 1e-3, "nodes read back {e:.2e}");
    // Spectral, full φi: bit-exact through our reader and writer; its `spectra` are the RGB
    // file's values at the uplift's knots ([B, G, R] per slice); read as a table, the nodes hold
    // the model.
    use rgl::{PhiRange, RglLayout, RglOptions, Values};
    let layout = RglLayout { phi: PhiRange::Full { azimuths: 4 }, values: Values::Spectral };
    let spec = dir.path().join("s.bsdf");
    export::write_rgl_from_material(&m, None, None, RglOptions { res, layout }, &spec).unwrap();
    let bytes = std::fs::read(&spec).unwrap();
    let tf = rgl::TensorFile::from_bytes(&bytes).unwrap();
    assert_eq!(tf.to_bytes(), bytes, "reading and writing again is bit-exact");
    assert!(tf.get("rgb").is_none());
    assert_eq!(tf.get("wavelengths").unwrap().as_f32(), rgl::spectral::WAVELENGTHS_NM);
    assert_eq!(tf.get("phi_i").unwrap().shape, [5]);
    let iso =
        RglOptions { res, layout: RglLayout { values: Values::Spectral, ..Default::default() } };
    let s = rgl::tensor_of_brdf(&m, iso, "x").unwrap();
    let (s, rgb) = (s.get("spectra").unwrap().as_f32(), want.get("rgb").unwrap().as_f32());
    let block = res.warp * res.warp;
    for (k, chunk) in s.chunks(3 * block).enumerate() {
        for c in 0..3 {
            let from = &rgb[(3 * k + 2 - c) * block..(3 * k + 3 - c) * block];
            assert_eq!(&chunk[c * block..(c + 1) * block], from, "slice {k}, wavelength {c}");
        }
    }
    let t = read_table(&spec, None).unwrap();
    assert!(t.samples.len() > 4 * 6 * 16 * 16 / 2, "{}", t.samples.len());
    let e = table_error(&t, &m);
    assert!(e < 1e-3, "spectral nodes read back {e:.2e}");
    let _ = model_rows;
}

#[test]
fn a_merl_file_of_a_known_material_fits_back_within_one_percent() {
    let dir = tempfile::tempdir().unwrap();
    let truth = Material::preset("red-plastic").unwrap();
    let merl = dir.path().join("red.binary");
    export::write_merl_from_material(&truth, None, None, &merl).unwrap();
    let t = read_table(&merl, Some(3000)).unwrap();
    assert_eq!(t.format, TableFormat::Merl);
    assert!(
        t.samples.len() <= 3000 && t.entries > 1_000_000,
        "{} of {}",
        t.samples.len(),
        t.entries
    );
    let out = fit(&t.samples, ModelChoice::Fixed(FitModel::CookTorrance)).unwrap();
    let Material::CookTorrance(ct) = &out.material else { panic!("{:?}", out.material) };
    let Material::CookTorrance(want) = &truth else { unreachable!() };
    let close = |a: f64, b: f64| ((a - b) / b).abs() < 0.01;
    assert!(close(ct.roughness, want.roughness), "m {} vs {}", ct.roughness, want.roughness);
    assert!(close(ct.ior, want.ior), "n {} vs {}", ct.ior, want.ior);
    assert!(close(ct.ks[0], want.ks[0]), "ks {} vs {}", ct.ks[0], want.ks[0]);
    for c in 0..3 {
        assert!(close(ct.kd[c], want.kd[c]), "kd[{c}] {} vs {}", ct.kd[c], want.kd[c]);
    }
}

#[test]
fn malformed_tables_are_errors_that_say_where() {
    let dir = tempfile::tempdir().unwrap();
    let m = plastic(0.3);
    let res = rgl::RglResolution { theta_i: 3, warp: 8, ndf: 8 };
    let good = rgl::tensor_from_brdf(&m, res, "x").unwrap();
    let bytes = good.to_bytes();
    // Truncated tensor file: the error names the byte offset and says truncated.
    let p = dir.path().join("cut.bsdf");
    std::fs::write(&p, &bytes[..bytes.len() - 100]).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("byte ") && e.contains("truncated") && e.contains("rgb"), "{e}");
    // Wrong dtype: `ndf` as f64.
    let mut t = good.clone();
    let f = t.get("ndf").unwrap().clone();
    let as64: Vec<u8> = f.as_f32().iter().flat_map(|v| f64::from(*v).to_le_bytes()).collect();
    t.insert(
        "ndf",
        rgl::Field { dtype: rgl::Dtype::Float64, shape: f.shape, bytes: as64, offset: 0 },
    );
    let p = dir.path().join("f64.bsdf");
    std::fs::write(&p, t.to_bytes()).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("`ndf` is Float64; expected Float32") && e.contains("byte "), "{e}");
    // Unknown dtype code.
    let mut raw = bytes.clone();
    let at = 18 + 2 + "description".len() + 2;
    assert_eq!(raw[at], 1, "description is u8");
    raw[at] = 42;
    let p = dir.path().join("dtype.bsdf");
    std::fs::write(&p, &raw).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains(&format!("byte {at}")) && e.contains("unknown dtype 42"), "{e}");
    // Spectral files: `wavelengths` of the wrong shape, or not increasing.
    let spectral = rgl::RglOptions {
        res,
        layout: rgl::RglLayout { values: rgl::Values::Spectral, ..Default::default() },
    };
    let good = rgl::tensor_of_brdf(&m, spectral, "x").unwrap();
    let mut t = good.clone();
    t.insert("wavelengths", rgl::Field::f32(&[4], &[400.0, 500.0, 600.0, 700.0]));
    let p = dir.path().join("wl4.bsdf");
    std::fs::write(&p, t.to_bytes()).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("byte ")
            && e.contains("`spectra` has 3 channels")
            && e.contains("`wavelengths` has shape [4]"),
        "{e}"
    );
    let mut t = good.clone();
    t.insert("wavelengths", rgl::Field::f32(&[3], &[600.0, 500.0, 700.0]));
    let p = dir.path().join("wl-order.bsdf");
    std::fs::write(&p, t.to_bytes()).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("byte ") && e.contains("`wavelengths` must increase"), "{e}");
    let mut t = good.clone();
    t.insert("wavelengths", rgl::Field::f32(&[1, 3], &[425.0, 540.0, 675.0]));
    let p = dir.path().join("wl-rank.bsdf");
    std::fs::write(&p, t.to_bytes()).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("`wavelengths` has shape [1, 3]; expected 1 axes"), "{e}");
    // Bad ASTM header: VARS without the angle columns.
    let p = dir.path().join("bad.astm");
    std::fs::write(&p, "SOURCE x\nNUM_POINTS 1\nVARS theta_i,R,G,B\n0,1,1,1\n").unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("ASTM") && e.contains("line 3") && e.contains("expected"), "{e}");
    // A MERL file of the wrong size.
    let p = dir.path().join("short.binary");
    let mut merl = Vec::new();
    for h in [90i32, 90, 180] {
        merl.extend_from_slice(&h.to_le_bytes());
    }
    merl.extend_from_slice(&[0u8; 800]);
    std::fs::write(&p, &merl).unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("MERL") && e.contains("812 bytes") && e.contains("34992012"), "{e}");
    // Not a table at all.
    let p = dir.path().join("notes.txt");
    std::fs::write(&p, "hello\n").unwrap();
    let e = read_table(&p, None).unwrap_err().to_string();
    assert!(e.contains("not a table"), "{e}");
}

#[test]
fn mitsuba_xml_matches_its_refitted_model_in_mitsuba() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, Material)> = vec![
        ("plastic-m0.10", plastic(0.10)),
        ("plastic-m0.40", plastic(0.40)),
        ("gold-m0.20", gold(0.20)),
    ];
    let mut files = Vec::new();
    let mut models = Vec::new();
    for (name, m) in &cases {
        let path = dir.path().join(format!("{name}.xml"));
        let misfit = export::write_mitsuba_xml(m, &path).unwrap();
        let (model, again) = export::mitsuba_xml::refit(m).unwrap();
        assert_eq!(misfit, again);
        println!(
            "{name}: Mitsuba model refitted with relative RMS misfit {:.2}% to the material",
            100.0 * misfit
        );
        files.push(path);
        models.push(model);
    }
    let pairs = random_pairs(2000, 17);
    let mitsuba = mitsuba_eval(&[], &files, &pairs);
    for (((name, _), path), model) in cases.iter().zip(&files).zip(&models) {
        let got = values(&mitsuba, path, &pairs);
        let want: Vec<[f64; 3]> = pairs.iter().map(|(a, b)| model.eval(*a, *b)).collect();
        let (rel, p90, max) = errors(&got, &want);
        println!(
            "{name} XML: relative RMS error R {:.3}% G {:.3}% B {:.3}%; worst decile |Δ|/rms \
             {:.4}/{:.4}/{:.4} (p90) to {:.3}/{:.3}/{:.3} (max)",
            100.0 * rel[0],
            100.0 * rel[1],
            100.0 * rel[2],
            p90[0],
            p90[1],
            p90[2],
            max[0],
            max[1],
            max[2]
        );
        for (c, e) in rel.iter().enumerate() {
            assert!(*e < 0.02, "{name} channel {c}: relative RMS {e:.4} ≥ 2 %");
        }
    }
}

/// `gonio export --from-fit` needs no run; `gonio fit` takes the `.bsdf` (and an ASTM file) as
/// data and recovers the material it was written from.
#[test]
fn cli_writes_from_a_fit_and_fits_tables_back() {
    let dir = tempfile::tempdir().unwrap();
    let truth = plastic(0.3);
    let fit_in = dir.path().join("m.json");
    std::fs::write(
        &fit_in,
        serde_json::to_string(&serde_json::json!({"material": truth})).unwrap(),
    )
    .unwrap();
    let gonio = env!("CARGO_BIN_EXE_gonio");
    for (format, file) in [("rgl", "x.bsdf"), ("astm", "x.astm")] {
        let out = dir.path().join(file);
        let o = Command::new(gonio)
            .args(["export", "--from-fit"])
            .arg(&fit_in)
            .args(["--format", format, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let fitted = dir.path().join(format!("{format}-fit.json"));
        let o = Command::new(gonio)
            .arg("fit")
            .arg(&out)
            .args(["--model", "cook-torrance", "--max-samples", "4000", "--out"])
            .arg(&fitted)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let Material::CookTorrance(ct) = Material::from_path(&fitted).unwrap() else { panic!() };
        let Material::CookTorrance(want) = &truth else { unreachable!() };
        let close = |a: f64, b: f64, tol: f64| ((a - b) / b).abs() < tol;
        assert!(close(ct.roughness, want.roughness, 0.01), "{format}: m {}", ct.roughness);
        assert!(close(ct.ks[0], want.ks[0], 0.02), "{format}: ks {}", ct.ks[0]);
        assert!(close(ct.kd[0], want.kd[0], 0.02), "{format}: kd {}", ct.kd[0]);
    }
    // --spectral --rgl-azimuths: the spectral, full-φi file (pbrt-v4's kind), its sidecar
    // saying so; a φi range readers would take as isotropic is refused.
    let out = dir.path().join("s.bsdf");
    let rgl_args = ["--format", "rgl", "--spectral", "--rgl-theta-i", "4", "--rgl-warp", "8"];
    let o = Command::new(gonio)
        .args(["export", "--from-fit"])
        .arg(&fit_in)
        .args(rgl_args)
        .args(["--rgl-azimuths", "4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = rgl::RglBsdf::from_bytes(&std::fs::read(&out).unwrap()).unwrap();
    assert!(b.spectral && !b.isotropic && b.phi_i.len() == 5 && b.theta_i.len() == 4);
    let side: serde_json::Value =
        serde_json::from_slice(&std::fs::read(export::sidecar_path(&out)).unwrap()).unwrap();
    let layout = &side["rgl_source"]["layout"];
    assert_eq!(
        (layout["values"].as_str(), layout["phi"]["azimuths"].as_u64()),
        (Some("spectral"), Some(4))
    );
    let o = Command::new(gonio)
        .args(["export", "--from-fit"])
        .arg(&fit_in)
        .args(rgl_args)
        .args(["--rgl-azimuths", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--rgl-azimuths") && e.contains("isotropic"), "{e}");
    // A run is needed for exports from samples.
    let o = Command::new(gonio)
        .args(["export", "--format", "csv", "--out"])
        .arg(dir.path().join("x.csv"))
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("RUN"));
}

/// The `.bsdf` of samples taken at a plan's poses (noise-free, at the nominal angles), on the
/// grid of `fit` (the coarse fit that planned it), against the truth: relative RMS error at
/// 2,000 random pairs within the rig's reach (θ ≤ 75°, ωi and ωo at least 15° apart: nodes
/// beyond it are the fit's in every plan), and the nodes that took a sample.
fn bsdf_error_from_plan(
    truth: &Material,
    fit: &Material,
    poses: &[gonio::pose::Pose],
    res: rgl::RglResolution,
) -> (f64, usize, usize) {
    let samples: Vec<gonio::sample::Sample> = poses
        .iter()
        .enumerate()
        .map(|(k, p)| gonio::sample::Sample {
            plan_index: k as u32,
            nominal: *p,
            measured: *p,
            brdf: truth.eval(p.wi(), p.wo()),
            std: [1e-3; 3],
            flags: 0,
            rig_time_s: 0.0,
            budget: Default::default(),
        })
        .collect();
    let grid = rgl::grid_of(fit, res).unwrap();
    let mut r = rgl::Resampler::new(&samples, fit, 2.0);
    let t = rgl::tensor_from_values(&grid, "study", |n| r.value(n));
    let b = rgl::RglBsdf::from_tensor(&t).unwrap();
    let reach = 75f64.to_radians().cos();
    let pairs: Vec<(DVec3, DVec3)> = random_pairs(6000, 9)
        .into_iter()
        .filter(|(a, c)| a.z >= reach && c.z >= reach && a.dot(*c) <= 15f64.to_radians().cos())
        .take(2000)
        .collect();
    assert_eq!(pairs.len(), 2000);
    let got: Vec<[f64; 3]> = pairs.iter().map(|(a, c)| b.eval(*a, *c)).collect();
    let want: Vec<[f64; 3]> = pairs.iter().map(|(a, c)| truth.eval(*a, *c)).collect();
    let (rel, _, _) = errors(&got, &want);
    (rel[0], r.fill.nodes_from_samples, r.fill.nodes_from_fit)
}

/// Issue 16 point 2: an `rgl` plan puts every pose on a node of the `.bsdf` grid, so the file
/// holds measurements everywhere; a grid plan leaves nodes to the (imperfect) fit. Reported:
/// poses and `.bsdf` error of each; checked: the rgl plan's file beats the grid plans with as
/// many poses or more.
#[test]
fn an_rgl_plan_needs_fewer_poses_than_a_grid_for_the_same_bsdf_error() {
    use gonio::plan::{GridSpec, Planner, RglSpec, StrategySpec};
    let truth = plastic(0.2);
    // A coarse fit, off by the amounts a short first pass leaves.
    let Material::CookTorrance(t) = &truth else { unreachable!() };
    let fit: Material = CookTorrance {
        roughness: t.roughness * 1.15,
        ks: t.ks.map(|k| k * 0.85),
        kd: t.kd.map(|k| k * 1.1),
        ..t.clone()
    }
    .into();
    let planner = Planner::new(&gonio::config::RigConfig::default_rig());
    let res = rgl::RglResolution { theta_i: 8, warp: 24, ndf: 64 };
    let spec = StrategySpec::Rgl(RglSpec { material: fit.clone(), theta_i: 8, warp: 24 });
    let plan = planner.plan(&spec).unwrap();
    let (rgl_err, from_samples, from_fit) = bsdf_error_from_plan(&truth, &fit, &plan.poses, res);
    println!("rgl plan: {} poses, .bsdf relative RMS error {:.3}% ({from_samples} nodes measured, {from_fit} from the fit)", plan.poses.len(), 100.0 * rgl_err);
    let only_fit = bsdf_error_from_plan(&truth, &fit, &[], res).0;
    println!("no samples (the coarse fit alone): {:.3}%", 100.0 * only_fit);
    for step in [10.0, 7.5] {
        let g = StrategySpec::Grid(GridSpec {
            theta_i_step_deg: step,
            theta_o_step_deg: step,
            phi_d_step_deg: step,
            ..GridSpec::default()
        });
        let gp = planner.plan(&g).unwrap();
        let (e, s, f) = bsdf_error_from_plan(&truth, &fit, &gp.poses, res);
        println!("grid plan {step}°: {} poses, .bsdf relative RMS error {:.3}% ({s} nodes measured, {f} from the fit)", gp.poses.len(), 100.0 * e);
        if gp.poses.len() >= plan.poses.len() {
            assert!(rgl_err < e, "rgl {rgl_err} vs grid {step}° {e}");
        }
    }
    assert!(
        rgl_err < 0.5 * only_fit,
        "measuring the nodes beats the coarse fit: {rgl_err} vs {only_fit}"
    );
}
