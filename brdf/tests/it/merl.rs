//! MERL tables: write a table filled from a material, read it back bin for bin, the exact file
//! size, bins landing where MERL's reference code (BRDFRead.cpp, transliterated independently in
//! Python for the golden indices below) puts them, typed errors for bad files, and lookups.

use glam::DVec3;
use gonio_brdf::coords::{from_half_diff, spherical_to_vec, to_half_diff, HalfDiff};
use gonio_brdf::merl::FILE_BYTES;
use gonio_brdf::table::{BINS, SCALE};
use gonio_brdf::*;

fn red_plastic() -> Material {
    Material::preset("red-plastic").unwrap()
}

#[test]
fn write_read_every_bin_equal_and_exact_size() {
    let m = red_plastic();
    let table = MeasuredTable::filled_from(&m);
    let mut bytes = Vec::new();
    table.write_merl(&mut bytes).unwrap();
    assert_eq!(bytes.len(), 34_992_012);
    assert_eq!(FILE_BYTES, 34_992_012);
    assert_eq!(&bytes[..12], &[90, 0, 0, 0, 90, 0, 0, 0, 180, 0, 0, 0]);
    let back = MeasuredTable::from_merl_bytes(&bytes, "memory").unwrap();
    let mut filled = 0;
    for idx in 0..BINS {
        assert_eq!(back.raw_bin(idx).map(f64::to_bits), table.raw_bin(idx).map(f64::to_bits));
        assert_eq!(back.get_bin(idx), table.get_bin(idx));
        filled += back.get_bin(idx).is_some() as usize;
    }
    assert!(back == table);
    // Above-horizon bins hold f at the bin centre (within the scale's rounding).
    assert!(filled > BINS / 2, "{filled}");
    for idx in (0..BINS).step_by(997) {
        let (theta_h, theta_d, phi_d) = MeasuredTable::bin_center(idx);
        let (wi, wo) = from_half_diff(HalfDiff { theta_h, phi_h: 0.0, theta_d, phi_d });
        match table.get_bin(idx) {
            Some(f) => {
                let want = m.eval(wi, wo);
                for ch in 0..3 {
                    assert!((f[ch] - want[ch]).abs() <= 1e-15 * want[ch].abs() + 1e-300);
                }
            }
            None => assert!(wi.z <= HORIZON_COS || wo.z <= HORIZON_COS, "bin {idx} lost data"),
        }
    }
    // And on disk.
    let path = std::env::temp_dir().join(format!("gonio-brdf-merl-{}.binary", std::process::id()));
    table.write_merl_path(&path).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 34_992_012);
    let from_disk = MeasuredTable::read_merl_path(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert!(from_disk == table);
}

#[test]
fn layout_scales_and_no_data_in_the_file() {
    let mut t = MeasuredTable::empty();
    let idx = 90 + 180 * 30 + 180 * 90 * 63;
    t.set_bin(idx, [1.0, 2.0, 3.0]).unwrap();
    let mut bytes = Vec::new();
    t.write_merl(&mut bytes).unwrap();
    let at = |i: usize| f64::from_le_bytes(bytes[12 + 8 * i..20 + 8 * i].try_into().unwrap());
    // R block, then G, then B; stored value = f / scale.
    assert_eq!(at(idx), 1.0 * 1500.0);
    assert!((at(BINS + idx) - 2.0 * 1500.0 / 1.15).abs() < 1e-9);
    assert!((at(2 * BINS + idx) - 3.0 * 1500.0 / 1.66).abs() < 1e-9);
    assert_eq!(at(idx + 1), -1.0);
    assert_eq!(at(BINS), -1.0);
    assert_eq!(SCALE, [1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0]);
    let back = MeasuredTable::from_merl_bytes(&bytes, "memory").unwrap();
    let f = back.get_bin(idx).unwrap();
    assert!((f[0] - 1.0).abs() < 1e-15 && (f[1] - 2.0).abs() < 1e-15 && (f[2] - 3.0).abs() < 1e-15);
    assert_eq!(back.get_bin(idx + 1), None);
    assert_eq!(back.filled_bins(), 1);
}

#[test]
fn known_bins_by_merl_rules() {
    let d = f64::to_radians;
    assert_eq!(MeasuredTable::bin_index(0.0, 0.0, 0.0), 0);
    // θh 45° → ⌊√(45·90)⌋ = 63; θd 30.5° → 30; φd 90.5° → 90.
    assert_eq!(MeasuredTable::bin_index(d(45.0), d(30.5), d(90.5)), 90 + 180 * 30 + 16200 * 63);
    // φd folded by reciprocity: 190.5° → 10, −9.5° (350.5°) → 170.
    assert_eq!(MeasuredTable::bin_index(d(45.0), d(30.5), d(190.5)), 10 + 180 * 30 + 16200 * 63);
    assert_eq!(MeasuredTable::bin_index(d(45.0), d(30.5), d(350.5)), 170 + 180 * 30 + 16200 * 63);
    assert_eq!(MeasuredTable::bin_index(d(45.0), d(30.5), d(-9.5)), 170 + 180 * 30 + 16200 * 63);
    // Clamps at the top: θh = θd = 90°, φd just under 180°.
    assert_eq!(MeasuredTable::bin_index(d(90.0), d(90.0), d(179.99)), BINS - 1);
    // θh bins are √-spaced: 1° is bin ⌊√90⌋ = 9, 0.01° is bin 0, 0.02° is bin 1.
    assert_eq!(MeasuredTable::bin_index(d(1.0), 0.0, 0.0) / 16200, 9);
    assert_eq!(MeasuredTable::bin_index(d(0.01), 0.0, 0.0) / 16200, 0);
    assert_eq!(MeasuredTable::bin_index(d(0.02), 0.0, 0.0) / 16200, 1);
    for idx in [0, 1, 179, 180, 16199, 16200, 1026090, BINS - 1] {
        let (h, t, p) = MeasuredTable::bin_center(idx);
        assert_eq!(MeasuredTable::bin_index(h, t, p), idx, "centre of bin {idx}");
    }
}

#[test]
fn direction_pairs_land_where_merl_reference_code_puts_them() {
    // (θi, φi, θo, φo) in degrees → index from MERL's std_coords_to_half_diff_coords and
    // theta_half_index/theta_diff_index/phi_diff_index (cases ≥ 0.01 bin from any edge).
    let golden = [
        (45.0, 20.0, 10.0, 300.0, 749185),
        (28.821, 54.306, 57.933, 26.077, 991409),
        (47.693, 131.648, 5.162, 182.677, 765530),
        (3.337, 156.112, 6.217, 32.657, 243848),
        (37.782, 297.667, 11.018, 80.366, 587497),
        (55.842, 341.175, 51.362, 142.805, 544060),
        (86.887, 16.77, 76.404, 104.259, 1368637),
        (12.839, 42.405, 27.455, 293.805, 553810),
        (16.085, 209.376, 56.863, 134.063, 863608),
        (48.749, 22.604, 5.305, 74.145, 781730),
        (60.556, 153.933, 27.959, 210.802, 976456),
        (40.333, 107.916, 70.7, 251.638, 803033),
        (21.725, 206.793, 46.742, 315.049, 750290),
    ];
    let d = f64::to_radians;
    for (ti, pi, to, po, want) in golden {
        let (wi, wo) = (spherical_to_vec(d(ti), d(pi)), spherical_to_vec(d(to), d(po)));
        assert_eq!(MeasuredTable::bin_index_of(wi, wo), Some(want), "{ti} {pi} {to} {po}");
        // Reciprocity: the swapped pair lands in the same bin.
        assert_eq!(MeasuredTable::bin_index_of(wo, wi), Some(want));
    }
}

#[test]
fn bad_files_are_typed_errors() {
    let mut bytes = Vec::new();
    MeasuredTable::empty().write_merl(&mut bytes).unwrap();
    let short = &bytes[..bytes.len() - 8];
    match MeasuredTable::from_merl_bytes(short, "short.binary") {
        Err(TableError::WrongSize { expected, found, .. }) => {
            assert_eq!((expected, found), (34_992_012, 34_992_004));
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        MeasuredTable::from_merl_bytes(&bytes[..5], "x"),
        Err(TableError::WrongSize { .. })
    ));
    let mut bad = bytes.clone();
    bad[8..12].copy_from_slice(&360i32.to_le_bytes());
    let e = MeasuredTable::from_merl_bytes(&bad, "bad.binary").unwrap_err();
    assert!(matches!(e, TableError::BadHeader { found: [90, 90, 360], .. }), "{e}");
    assert!(e.to_string().contains("bad.binary") && e.to_string().contains("[90, 90, 360]"));
    let e = MeasuredTable::read_merl_path("/nonexistent/x.binary").unwrap_err();
    assert!(matches!(e, TableError::Io { .. }));
}

#[test]
fn set_get_clear_and_invalid_values() {
    let mut t = MeasuredTable::empty();
    assert_eq!(t.filled_bins(), 0);
    t.set_bin(5, [0.1, 0.2, 0.3]).unwrap();
    let f = t.get_bin(5).unwrap();
    assert!((f[1] - 0.2).abs() < 1e-16);
    t.clear_bin(5);
    assert_eq!(t.get_bin(5), None);
    assert!(matches!(
        t.set_bin(5, [0.1, -0.2, 0.3]),
        Err(TableError::InvalidValue { channel: 1, .. })
    ));
    assert!(matches!(t.set_bin(5, [f64::NAN, 0.2, 0.3]), Err(TableError::InvalidValue { .. })));
    assert!(matches!(t.set_bin(BINS, [0.1; 3]), Err(TableError::IndexOutOfRange { .. })));
    assert_eq!(t.get_bin(BINS), None);
}

/// A test BRDF linear in θd and φd (each in degrees) — interpolation must reproduce it.
struct Linear;
impl Brdf for Linear {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let hd = to_half_diff(wi, wo).unwrap();
        let td = hd.theta_d.to_degrees();
        let pd = hd.phi_d.rem_euclid(std::f64::consts::PI).to_degrees();
        [1.0 + td, 2.0 + 0.01 * pd, 3.0]
    }
}

#[test]
fn nearest_and_interpolated_lookups() {
    let t = MeasuredTable::filled_from(&Linear);
    let d = f64::to_radians;
    // Between bin centres (θd 20.5°…21.5°, φd 40.5°…41.5°), away from the θh axis and horizon.
    let hd = HalfDiff { theta_h: d(10.3), phi_h: 0.7, theta_d: d(21.2), phi_d: d(41.3) };
    let (wi, wo) = from_half_diff(hd);
    let near = t.lookup_nearest(wi, wo).unwrap();
    assert!((near[0] - 22.5).abs() < 1e-12 && (near[1] - 2.415).abs() < 1e-12, "{near:?}");
    let lin = t.lookup_interpolated(wi, wo).unwrap();
    assert!(
        (lin[0] - 22.2).abs() < 1e-9
            && (lin[1] - 2.413).abs() < 1e-9
            && (lin[2] - 3.0).abs() < 1e-12,
        "{lin:?}"
    );
    // φd wraps at 180° (reciprocity): 179.9° sits between the centres 179.5° and 0.5°.
    let (wi, wo) = from_half_diff(HalfDiff { phi_d: d(179.9), ..hd });
    let lin = t.lookup_interpolated(wi, wo).unwrap();
    let want = 2.0 + 0.01 * (0.6 * 179.5 + 0.4 * 0.5);
    assert!((lin[1] - want).abs() < 1e-9, "{lin:?} vs {want}");
    // The Brdf impl is the nearest lookup, 0 below the horizon.
    assert_eq!(t.eval(wi, wo), t.lookup_nearest(wi, wo).unwrap());
    assert_eq!(t.eval(spherical_to_vec(0.3, 0.0), spherical_to_vec(2.0, 1.0)), [0.0; 3]);
    // An empty table has nothing to look up.
    assert_eq!(MeasuredTable::empty().lookup_interpolated(wi, wo), None);
}

#[test]
fn a_lambert_table_is_constant() {
    let m = Material::preset("white-reference").unwrap();
    let t = MeasuredTable::filled_from(&m);
    let want = 0.99 / std::f64::consts::PI;
    for (ti, to, po) in [(10.0, 20.0, 30.0), (45.0, 60.0, 200.0), (70.0, 5.0, 90.0)] {
        let (wi, wo) = (
            spherical_to_vec(f64::to_radians(ti), 0.0),
            spherical_to_vec(f64::to_radians(to), f64::to_radians(po)),
        );
        let n = t.lookup_nearest(wi, wo).unwrap();
        let l = t.lookup_interpolated(wi, wo).unwrap();
        assert!((n[0] - want).abs() < 1e-15 && (l[2] - want).abs() < 1e-14);
    }
}
