//! Export (DESIGN §7): the CSV parses back to the store's values exactly with the exact header;
//! the everything-JSON round-trips; MERL from a fitted material equals a table filled straight
//! from that material; MERL from samples puts each sample in the bin MERL's indexing names.

use std::path::Path;

use gonio::export::{self, MerlBinning, CSV_COLUMNS};
use gonio::pose::Pose;
use gonio::sample::{flags, Sample};
use gonio::store::{RunInfo, RunStore, StoredEvent};
use gonio_brdf::coords::{from_half_diff, HalfDiff};
use gonio_brdf::table::BINS;
use gonio_brdf::{Material, MeasuredTable};
use serde_json::json;

fn sample(i: u32, nominal: Pose, measured: Pose, brdf: [f64; 3]) -> Sample {
    Sample {
        plan_index: i,
        nominal,
        measured,
        brdf,
        std: [brdf[0] * 0.01, 1.0 / 3.0, 2e-17],
        flags: i % 3,
        rig_time_s: 12.345 * f64::from(i) + 0.1,
        budget: Default::default(),
    }
}

/// A run whose values exercise float formatting: thirds, tiny and huge magnitudes, negatives.
fn tricky_run(dir: &Path) -> RunStore {
    let info = RunInfo {
        material_label: "red-plastic, \"lot 7\"".into(),
        config_toml: "[bus]\nport = \"sim\"\nbaud = 1000000\n".into(),
        plan_json: r#"{"strategy":"grid","estimate":{"rig_s":12.5}}"#.into(),
        plan_poses: (0..6).map(|k| Pose::new(10.0 * k as f64, 0.0, 20.0, 180.0)).collect(),
    };
    let store = RunStore::create(dir.join("run.gonio"), &info).unwrap();
    store.set_calibration(&json!({"rig_constant": [0.1, 0.2, 0.30000000000000004]})).unwrap();
    let vals = [
        [1.0 / 3.0, 2.0 / 3.0, 0.1 + 0.2],
        [1e-300, 5e-324, 1.7976931348623157e308],
        [-1.25e-5, 0.0, -0.0],
        [std::f64::consts::PI, std::f64::consts::E, 123_456_789.123_456_79],
    ];
    for (i, v) in vals.iter().enumerate() {
        let i = i as u32;
        let x = f64::from(i);
        let nominal = Pose::new(10.0 * x, 0.0, 20.0, 180.0);
        let measured = Pose::new(10.0 * x + 0.0291 / 3.0, -1e-9, 19.9709, 179.97 + 1.0 / 7.0);
        store.commit_sample(&sample(i, nominal, measured, *v)).unwrap();
    }
    store.log_event("retry", "CRC error on ID 2", &json!({"id": 2})).unwrap();
    store
}

fn f(s: &str) -> f64 {
    s.parse::<f64>().unwrap_or_else(|e| panic!("{s:?}: {e}"))
}

#[test]
fn csv_header_is_exact_and_rows_parse_back_to_the_store_values() {
    let dir = tempfile::tempdir().unwrap();
    let store = tricky_run(dir.path());
    let out = dir.path().join("run.csv");
    let side = export::write_csv(&store, &out).unwrap();
    assert_eq!(side, dir.path().join("run.csv.json"));

    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().next().unwrap(),
        "plan_index,theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,theta_i_meas_deg,phi_i_meas_deg,\
         theta_o_meas_deg,phi_o_meas_deg,brdf_r,brdf_g,brdf_b,std_r,std_g,std_b,flags,\
         std_total_r,std_total_g,std_total_b"
    );
    assert!(!text.lines().any(|l| l.starts_with('#')), "no comment lines");
    assert_eq!(text.lines().count(), 1 + 4, "one header row and one row per measured pose");
    assert_eq!(export::run_csv(&store).unwrap(), text.as_bytes(), "served bytes = file bytes");

    let mut rd = csv::Reader::from_path(&out).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header, CSV_COLUMNS);
    let samples = store.samples().unwrap();
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), samples.len());
    for (row, s) in rows.iter().zip(&samples) {
        assert_eq!(row.len(), 19);
        let got = Sample {
            plan_index: row[0].parse().unwrap(),
            nominal: Pose::new(f(&row[1]), f(&row[2]), f(&row[3]), f(&row[4])),
            measured: Pose::new(f(&row[5]), f(&row[6]), f(&row[7]), f(&row[8])),
            brdf: [f(&row[9]), f(&row[10]), f(&row[11])],
            std: [f(&row[12]), f(&row[13]), f(&row[14])],
            flags: row[15].parse().unwrap(),
            rig_time_s: s.rig_time_s, // not a CSV column
            budget: s.budget,         // the CSV has its total only (std_total_*)
        };
        // Bit-exact, including -0.0 and subnormals.
        let bits = |x: &Sample| {
            let mut v = vec![x.plan_index as u64, x.flags as u64];
            for p in [&x.nominal, &x.measured] {
                v.extend(
                    [p.theta_i_deg, p.phi_i_deg, p.theta_o_deg, p.phi_o_deg].map(f64::to_bits),
                );
            }
            v.extend(x.brdf.iter().chain(&x.std).map(|y| y.to_bits()));
            v
        };
        assert_eq!(bits(&got), bits(s), "row {}", s.plan_index);
    }

    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&side).unwrap()).unwrap();
    assert_eq!(meta["material_label"], "red-plastic, \"lot 7\"");
    assert_eq!(meta["calibration"]["rig_constant"][2], 0.30000000000000004);
    assert_eq!(meta["config"]["bus"]["baud"], 1000000);
    assert_eq!(meta["plan_summary"]["poses"], 6);
    assert_eq!(meta["plan_summary"]["measured"], 4);
    assert_eq!(meta["plan_summary"]["strategy"], "grid");
    assert_eq!(meta["units"]["theta_o_meas_deg"], "deg");
    assert_eq!(meta["units"]["std_b"], "1/sr");
    assert_eq!(meta["gonio_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(meta["columns"], json!(CSV_COLUMNS));
}

#[test]
fn json_export_holds_everything() {
    let dir = tempfile::tempdir().unwrap();
    let store = tricky_run(dir.path());
    let out = dir.path().join("run.json");
    export::write_json(&store, &out).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["format"], export::RUN_JSON_FORMAT);
    let samples: Vec<Sample> = serde_json::from_value(v["samples"].clone()).unwrap();
    assert_eq!(samples, store.samples().unwrap());
    let events: Vec<StoredEvent> = serde_json::from_value(v["events"].clone()).unwrap();
    assert_eq!(events, store.events().unwrap());
    assert_eq!(v["plan"]["estimate"]["rig_s"], 12.5);
    assert_eq!(v["plan_poses"].as_array().unwrap().len(), 6);
    let p5: Pose = serde_json::from_value(v["plan_poses"][5]["pose"].clone()).unwrap();
    assert_eq!(p5, Pose::new(50.0, 0.0, 20.0, 180.0));
    assert_eq!(v["calibration"], store.calibration::<serde_json::Value>().unwrap().unwrap());
    assert_eq!(v["config_toml"], store.info().unwrap().config_toml);
    assert_eq!(v["status"], "created");
}

const RED_FIT: &str = r#"{
  "material": {"model": "cook-torrance", "kd": [0.5, 0.05, 0.04], "ks": [0.5, 0.5, 0.5],
               "roughness": 0.2, "ior": 1.5, "normalization": "classic", "diffuse": "lambert"},
  "fit": {"reduced_chi2": 1.02, "converged": true}
}"#;

#[test]
fn merl_from_fit_equals_the_table_filled_from_that_material() {
    let dir = tempfile::tempdir().unwrap();
    let store = tricky_run(dir.path());
    let fit = dir.path().join("fit.json");
    std::fs::write(&fit, RED_FIT).unwrap();
    // The material as the test reads it, independently of the export path.
    let material = Material::from_json_str(
        r#"{"model": "cook-torrance", "kd": [0.5, 0.05, 0.04], "ks": [0.5, 0.5, 0.5],
            "roughness": 0.2, "ior": 1.5}"#,
    )
    .unwrap();
    let out = dir.path().join("red.binary");
    let m = Material::from_path(&fit).unwrap();
    export::write_merl_from_material(&m, Some(&store), Some(&fit), &out).unwrap();
    assert_eq!(std::fs::metadata(&out).unwrap().len(), 34_992_012);
    let got = MeasuredTable::read_merl_path(&out).unwrap();
    let want = MeasuredTable::filled_from(&material);
    let mut filled = 0;
    for idx in 0..BINS {
        assert_eq!(got.raw_bin(idx), want.raw_bin(idx), "bin {idx}");
        filled += usize::from(got.get_bin(idx).is_some());
    }
    assert!(filled > BINS / 2, "a model fills most bins ({filled})");
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(export::sidecar_path(&out)).unwrap())
            .unwrap();
    assert_eq!(side["merl_source"]["from"], "fit");
    assert_eq!(side["merl_source"]["material"]["roughness"], 0.2);
}

/// The pose whose half/difference angles are the given degrees.
fn pose_at(theta_h: f64, theta_d: f64, phi_d: f64) -> Pose {
    let (wi, wo) = from_half_diff(HalfDiff {
        theta_h: theta_h.to_radians(),
        phi_h: 0.7,
        theta_d: theta_d.to_radians(),
        phi_d: phi_d.to_radians(),
    });
    Pose::from_dirs(wi, wo)
}

#[test]
fn merl_from_samples_bins_by_measured_angles_with_reciprocity() {
    // DESIGN §7 indexing, by hand: θh bin ⌊√(θh·90)⌋, θd bin ⌊θd⌋, φd bin ⌊φd mod 180⌋,
    // index = φd + 180·θd + 180·90·θh.
    // θh = 10.5²/90 = 1.225° → bin 10; θd = 40.5° → 40; φd = 60.5° → 60.
    let a_bin = 60 + 180 * 40 + 180 * 90 * 10;
    // θh = 40.5²/90 = 18.225° → bin 40; θd = 20.5° → 20; φd = 200.5° → folded 20.5° → 20.
    let b_bin = 20 + 180 * 20 + 180 * 90 * 40;
    let far = Pose::new(70.0, 0.0, 5.0, 90.0); // nominal: nowhere near, to prove measured is used
    let samples = vec![
        sample(0, far, pose_at(1.225, 40.5, 60.5), [0.2, 0.4, 0.6]),
        // Reciprocal of the first (φd + 180°): same bin, averaged.
        sample(1, far, pose_at(1.225, 40.5, 240.5), [0.4, 0.8, 1.0]),
        // FEW_FRAMES (`sample` gave it SATURATED): a value, binned.
        Sample {
            flags: flags::FEW_FRAMES,
            ..sample(2, far, pose_at(18.225, 20.5, 200.5), [1.5, 2.5, 3.5])
        },
        // Occluded, saturated (a lower bound): no BRDF value, left out.
        Sample { flags: flags::OCCLUDED, ..sample(3, far, pose_at(30.0, 30.5, 90.5), [9.0; 3]) },
        Sample { flags: flags::SATURATED, ..sample(5, far, pose_at(35.0, 30.5, 90.5), [9.0; 3]) },
    ];
    let (table, fill) = export::merl_from_samples(&samples, MerlBinning::default());
    assert_eq!((fill.samples_used, fill.samples_excluded), (3, 2));
    assert_eq!((fill.bins_with_samples, fill.bins_from_neighbours, fill.filled_bins), (2, 0, 2));
    let close = |got: [f64; 3], want: [f64; 3]| {
        for c in 0..3 {
            assert!((got[c] - want[c]).abs() <= 1e-15 * want[c].abs(), "{got:?} vs {want:?}");
        }
    };
    close(table.get_bin(a_bin).unwrap(), [0.3, 0.6, 0.8]);
    close(table.get_bin(b_bin).unwrap(), [1.5, 2.5, 3.5]);
    for idx in 0..BINS {
        if idx != a_bin && idx != b_bin {
            assert_eq!(table.raw_bin(idx), [-1.0; 3], "bin {idx} must be -1");
        }
    }

    // Radius 1: the 26 neighbours of each isolated bin (none at an edge here) get its mean;
    // a bin two steps away stays empty.
    let (t1, fill1) = export::merl_from_samples(&samples, MerlBinning { radius: 1 });
    assert_eq!(fill1.bins_from_neighbours, 2 * 26);
    assert_eq!(t1.filled_bins(), 2 + 2 * 26);
    close(t1.get_bin(a_bin + 1).unwrap(), [0.3, 0.6, 0.8]); // φd bin 61
    close(t1.get_bin(a_bin - 180 * 90).unwrap(), [0.3, 0.6, 0.8]); // θh bin 9
    assert!(t1.get_bin(a_bin + 2).is_none());
}

#[test]
fn merl_neighbours_wrap_around_phi_d() {
    let far = Pose::new(0.0, 0.0, 0.0, 0.0);
    // φd = 0.5° (bin 0): its φd neighbour across the fold is bin 179.
    let s = [sample(0, far, pose_at(10.5 * 10.5 / 90.0, 30.5, 0.5), [1.0, 1.0, 1.0])];
    let base = 180 * 30 + 180 * 90 * 10;
    let (t, _) = export::merl_from_samples(&s, MerlBinning { radius: 1 });
    assert!(t.get_bin(base).is_some());
    assert!(t.get_bin(base + 179).is_some(), "wraps to φd bin 179");
    assert!(t.get_bin(base + 178).is_none());
}

#[test]
fn merl_file_from_samples_is_a_merl_file_with_its_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    let store = tricky_run(dir.path());
    let out = dir.path().join("run.binary");
    let fill = export::write_merl_from_samples(&store, &out, MerlBinning::default()).unwrap();
    assert_eq!(std::fs::metadata(&out).unwrap().len(), 34_992_012);
    let t = MeasuredTable::read_merl_path(&out).unwrap();
    assert_eq!(t.filled_bins(), fill.filled_bins);
    // Every sample with a value finds one at its measured pose in the file, ≥ 0.
    for s in store.samples().unwrap().into_iter().filter(Sample::has_value) {
        let got = t.lookup_nearest(s.measured.wi(), s.measured.wo()).unwrap();
        assert!(got.iter().all(|v| *v >= 0.0));
    }
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(export::sidecar_path(&out)).unwrap())
            .unwrap();
    assert_eq!(side["merl_source"]["from"], "samples");
    // The negative values are plan index 2's, flagged SATURATED (`sample`): a lower bound, no
    // value, left out; the rest are ≥ 0.
    assert_eq!(side["merl_source"]["fill"]["samples_excluded"], 1);
    assert_eq!(side["merl_source"]["fill"]["bins_clamped"], 0);
}

fn gonio(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gonio")).args(args).output().unwrap()
}

#[test]
fn cli_export_writes_each_format_and_names_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let store = tricky_run(dir.path());
    let run = store.path().display().to_string();
    let p = |name: &str| dir.path().join(name).display().to_string();

    let o = gonio(&["export", &run, "--format", "csv", "--out", &p("out.csv")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(p("out.csv")).unwrap(), export::run_csv(&store).unwrap());
    assert!(Path::new(&p("out.csv.json")).exists());

    let o = gonio(&["export", &run, "--format", "json", "--out", &p("out.json")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p("out.json")).unwrap()).unwrap();
    assert_eq!(v["samples"].as_array().unwrap().len(), 4);

    std::fs::write(p("fit.json"), RED_FIT).unwrap();
    let o = gonio(&[
        "export",
        &run,
        "--format",
        "merl",
        "--from-fit",
        &p("fit.json"),
        "--out",
        &p("fit.binary"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::metadata(p("fit.binary")).unwrap().len(), 34_992_012);

    // Bad input: each error names what is wrong, exit status non-zero.
    let o = gonio(&["export", &p("missing.gonio"), "--format", "csv", "--out", &p("x.csv")]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.gonio"));
    let o = gonio(&[
        "export",
        &run,
        "--format",
        "csv",
        "--from-fit",
        &p("fit.json"),
        "--out",
        &p("x.csv"),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--from-fit"));
    std::fs::write(
        p("bad-fit.json"),
        r#"{"material": {"model": "lambert", "kd": [2.0, 0.1, 0.1]}}"#,
    )
    .unwrap();
    let o = gonio(&[
        "export",
        &run,
        "--format",
        "merl",
        "--from-fit",
        &p("bad-fit.json"),
        "--out",
        &p("y.binary"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad-fit.json") && err.contains("kd"), "{err}");
}
