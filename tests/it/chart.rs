//! Charts: each is a valid PNG of the requested size, not blank, and a plotted point lands at
//! the pixel the chart's axes map gives; the in-plane selection and the Pareto rule on known
//! cases; charts render with no system font (the font is embedded).

use std::path::Path;

use gonio::chart::{self, AxesMap, ChartError, ChartStyle, RoughnessRow, SliceView, TradeoffRow};
use gonio::pose::Pose;
use gonio::sample::Sample;
use gonio_brdf::{Brdf, Material};

fn decode(path: &Path) -> image::RgbImage {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).unwrap().to_rgb8()
}

fn non_white(img: &image::RgbImage) -> usize {
    img.pixels().filter(|p| p.0 != [255, 255, 255]).count()
}

/// Whether a pixel of exactly `color` lies within `r` pixels of `at`.
fn color_near(img: &image::RgbImage, at: (i32, i32), r: i32, color: [u8; 3]) -> bool {
    (-r..=r).any(|dy| {
        (-r..=r).any(|dx| {
            let (x, y) = (at.0 + dx, at.1 + dy);
            x >= 0
                && y >= 0
                && (x as u32) < img.width()
                && (y as u32) < img.height()
                && img.get_pixel(x as u32, y as u32).0 == color
        })
    })
}

/// A 900 × 600 chart with `palette` and `target`.
fn style<'a>(palette: &'a [&'a str], target: Option<f64>) -> ChartStyle<'a> {
    ChartStyle { size: (900, 600), palette, target }
}

fn rgb(c: plotters::style::RGBColor) -> [u8; 3] {
    [c.0, c.1, c.2]
}

fn s(i: u32, p: Pose, f: f64) -> Sample {
    Sample {
        plan_index: i,
        nominal: p,
        measured: p,
        brdf: [f; 3],
        std: [f * 0.05; 3],
        flags: 0,
        rig_time_s: 0.0,
        budget: Default::default(),
    }
}

#[test]
fn tradeoff_chart_is_a_png_of_the_requested_size_with_points_where_the_axes_say() {
    let dir = tempfile::tempdir().unwrap();
    let rows: Vec<TradeoffRow> = [("grid", 1.0), ("rusinkiewicz", 0.6), ("adaptive", 0.4)]
        .iter()
        .flat_map(|&(name, k)| {
            [50u32, 200, 1000].map(|b| TradeoffRow {
                strategy: name.into(),
                budget: b,
                rig_s: f64::from(b) * 3.0 * (1.0 + k),
                error: Some(k * 2.0 / f64::from(b).sqrt()),
            })
        })
        .collect();
    let path = dir.path().join("tradeoff.png");
    let map = chart::tradeoff_chart_styled(&rows, &path, style(&[], None)).unwrap();
    let img = decode(&path);
    assert_eq!(img.dimensions(), (900, 600));
    assert!(non_white(&img) > 5_000, "chart is not blank");
    assert!(map.log_x && map.log_y);
    // Each strategy's points in its colour at the mapped pixel (k-th strategy, k-th colour).
    for (k, name) in ["grid", "rusinkiewicz", "adaptive"].iter().enumerate() {
        for r in rows.iter().filter(|r| r.strategy == *name) {
            let at = map.to_pixel(r.rig_s, r.error.unwrap());
            assert!(
                color_near(&img, at, 2, rgb(chart::series_color(k))),
                "{name} budget {} not drawn at {at:?}",
                r.budget
            );
        }
    }
    // The plot area's top-right corner region holds no data: it is the legend or background,
    // never a series colour.
    assert!(!color_near(&img, (map.px.0 + 5, map.py.0 + 5), 3, rgb(chart::series_color(0))));
    // The default-size entry point.
    let p2 = dir.path().join("t2.png");
    chart::tradeoff_chart(&rows, &p2).unwrap();
    assert_eq!(decode(&p2).dimensions(), chart::STUDY_CHART_SIZE);
}

#[test]
fn pareto_front_on_a_known_set() {
    let row = |s: &str, rig: f64, err: f64| TradeoffRow {
        strategy: s.into(),
        budget: 1,
        rig_s: rig,
        error: Some(err),
    };
    let rows = vec![
        row("a", 10.0, 0.5),      // 0: front (fastest)
        row("a", 20.0, 0.2),      // 1: front
        row("b", 20.0, 0.3),      // 2: dominated by 1 (same time, more error)
        row("b", 40.0, 0.2),      // 3: dominated by 1 (slower, same error)
        row("c", 80.0, 0.05),     // 4: front
        row("c", 90.0, f64::NAN), // 5: not plottable
        row("c", 5.0, 0.9),       // 6: front (fastest of all)
    ];
    assert_eq!(chart::pareto_front(&rows), vec![6, 0, 1, 4]);
    // A failed cell (no error) takes no part, however fast.
    let mut with_failed = rows.clone();
    with_failed.push(TradeoffRow { strategy: "d".into(), budget: 1, rig_s: 1.0, error: None });
    assert_eq!(chart::pareto_front(&with_failed), vec![6, 0, 1, 4]);
}

/// The front by a different algorithm: sort by (rig time, error), sweep keeping the running
/// minimum error; a point is on the front when its error is below everything faster.
fn front_by_sweep(rows: &[TradeoffRow]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].error.is_some()).collect();
    let key = |i: usize| (rows[i].rig_s, rows[i].error.unwrap());
    idx.sort_by(|&a, &b| key(a).partial_cmp(&key(b)).unwrap());
    let mut best = f64::INFINITY;
    let mut out = Vec::new();
    let mut k = 0;
    while k < idx.len() {
        // Rows with the same rig time: only the smallest error (and its exact ties) can count.
        let t = rows[idx[k]].rig_s;
        let group: Vec<usize> =
            idx[k..].iter().copied().take_while(|&i| rows[i].rig_s == t).collect();
        let e_min = rows[group[0]].error.unwrap();
        if e_min < best {
            out.extend(group.iter().copied().filter(|&i| rows[i].error.unwrap() == e_min));
            best = e_min;
        }
        k += group.len();
    }
    out
}

#[test]
fn pareto_front_matches_a_sweep_on_pseudo_random_sets() {
    // A fixed LCG so the sets are reproducible; coarse values so ties in time and error occur.
    let mut state = 12345u64;
    let mut next = |n: u64| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 33) % n
    };
    for _ in 0..200 {
        let rows: Vec<TradeoffRow> = (0..12)
            .map(|_| TradeoffRow {
                strategy: "s".into(),
                budget: 1,
                rig_s: 1.0 + next(8) as f64,
                error: (next(5) != 0).then(|| (1 + next(10)) as f64 / 100.0),
            })
            .collect();
        let mut got = chart::pareto_front(&rows);
        let mut want = front_by_sweep(&rows);
        got.sort_unstable();
        want.sort_unstable();
        assert_eq!(got, want, "{rows:?}");
    }
}

const PALETTE: [&str; 3] = ["grid", "rusinkiewicz", "adaptive"];

fn study_rows(failed: &[&str], absent: &[&str]) -> Vec<TradeoffRow> {
    PALETTE
        .iter()
        .enumerate()
        .filter(|(_, n)| !absent.contains(n))
        .flat_map(|(k, &name)| {
            [50u32, 200, 1000].map(|b| TradeoffRow {
                strategy: name.into(),
                budget: b,
                rig_s: f64::from(b) * (2.0 + k as f64),
                error: (!failed.contains(&name))
                    .then(|| 0.004 * (1.0 + k as f64) / f64::from(b).sqrt()),
            })
        })
        .collect()
}

#[test]
fn a_strategys_colour_is_fixed_by_its_name_in_both_charts() {
    let dir = tempfile::tempdir().unwrap();
    // All three plotted; grid's cells all failed; grid not in the study at all.
    for (case, failed, absent) in [
        ("all", &[][..], &[][..]),
        ("grid-failed", &["grid"][..], &[][..]),
        ("no-grid", &[][..], &["grid"][..]),
    ] {
        let rows = study_rows(failed, absent);
        let path = dir.path().join(format!("{case}.png"));
        let map = chart::tradeoff_chart_styled(&rows, &path, style(&PALETTE, Some(0.05))).unwrap();
        let img = decode(&path);
        for r in rows.iter().filter(|r| r.error.is_some()) {
            let k = PALETTE.iter().position(|p| *p == r.strategy).unwrap();
            let at = map.to_pixel(r.rig_s, r.error.unwrap());
            assert!(
                color_near(&img, at, 2, rgb(chart::series_color(k))),
                "{case}: {r:?} at {at:?}"
            );
        }
        // The roughness chart keys colours the same way.
        let rrows: Vec<RoughnessRow> = rows
            .iter()
            .map(|r| RoughnessRow {
                strategy: r.strategy.clone(),
                roughness: f64::from(r.budget) / 1250.0,
                error: r.error,
            })
            .collect();
        let path = dir.path().join(format!("{case}-m.png"));
        let map =
            chart::roughness_chart_styled(&rrows, &path, style(&PALETTE, Some(0.05))).unwrap();
        let img = decode(&path);
        for r in rrows.iter().filter(|r| r.error.is_some()) {
            let k = PALETTE.iter().position(|p| *p == r.strategy).unwrap();
            let at = map.to_pixel(r.roughness, r.error.unwrap());
            assert!(
                color_near(&img, at, 2, rgb(chart::series_color(k))),
                "{case}: {r:?} at {at:?}"
            );
        }
    }
}

#[test]
fn failed_cells_are_crosses_on_the_top_edge_in_their_strategys_colour() {
    let dir = tempfile::tempdir().unwrap();
    let mut rows = study_rows(&[], &[]);
    rows[4].error = None; // rusinkiewicz, budget 200: failed
    let failed = rows[4].clone();
    let path = dir.path().join("tradeoff.png");
    let map = chart::tradeoff_chart_styled(&rows, &path, style(&PALETTE, None)).unwrap();
    let img = decode(&path);
    let red = rgb(chart::series_color(1));
    let col = map.to_pixel(failed.rig_s, map.y.1).0;
    assert!(color_near(&img, (col, map.py.0 + 10), 4, red), "no cross at column {col}");
    // Nothing red in the top band away from the cross (the other crosses would be there).
    let far = map.to_pixel(rows[0].rig_s, map.y.1).0;
    assert!(!color_near(&img, (far, map.py.0 + 10), 4, red));
    // The y range keeps every plotted point below the band.
    for r in rows.iter().filter(|r| r.error.is_some()) {
        assert!(map.to_pixel(r.rig_s, r.error.unwrap()).1 > map.py.0 + 20, "{r:?}");
    }
    // Every cell failed: still a chart, of crosses only (not "no data").
    let all_failed: Vec<TradeoffRow> =
        rows.iter().cloned().map(|r| TradeoffRow { error: None, ..r }).collect();
    let map =
        chart::tradeoff_chart_styled(&all_failed, &path, style(&PALETTE, Some(0.05))).unwrap();
    let img = decode(&path);
    for r in &all_failed {
        let k = PALETTE.iter().position(|p| *p == r.strategy).unwrap();
        let col = map.to_pixel(r.rig_s, map.y.1).0;
        assert!(color_near(&img, (col, map.py.0 + 10), 4, rgb(chart::series_color(k))), "{r:?}");
    }
    // Failed roughness cells likewise, at their m.
    let rrows = vec![
        RoughnessRow { strategy: "grid".into(), roughness: 0.02, error: None },
        RoughnessRow { strategy: "grid".into(), roughness: 0.1, error: Some(0.01) },
        RoughnessRow { strategy: "grid".into(), roughness: 0.4, error: Some(0.001) },
    ];
    let map = chart::roughness_chart_styled(&rrows, &path, style(&PALETTE, Some(0.05))).unwrap();
    let img = decode(&path);
    let col = map.to_pixel(0.02, map.y.1).0;
    assert!(color_near(&img, (col, map.py.0 + 10), 4, rgb(chart::series_color(0))));
}

#[test]
fn roughness_chart_renders_each_strategy() {
    let dir = tempfile::tempdir().unwrap();
    let ms = [0.02, 0.05, 0.1, 0.2, 0.4, 0.8];
    let rows: Vec<RoughnessRow> = ["grid", "adaptive"]
        .iter()
        .enumerate()
        .flat_map(|(k, name)| {
            ms.map(|m| RoughnessRow {
                strategy: name.to_string(),
                roughness: m,
                error: Some(0.01 / m * (k as f64 + 1.0)),
            })
        })
        .collect();
    let path = dir.path().join("roughness.png");
    let map = chart::roughness_chart_styled(
        &rows,
        &path,
        ChartStyle { size: (800, 500), ..ChartStyle::default() },
    )
    .unwrap();
    let img = decode(&path);
    assert_eq!(img.dimensions(), (800, 500));
    for (k, r) in rows.iter().enumerate() {
        let at = map.to_pixel(r.roughness, r.error.unwrap());
        assert!(
            color_near(&img, at, 2, rgb(chart::series_color(k / ms.len()))),
            "row {k} at {at:?}"
        );
    }
}

fn in_plane_run() -> Vec<Sample> {
    let lambert = Material::from_toml_str("model = \"lambert\"\nkd = [0.5, 0.5, 0.5]\n").unwrap();
    let mut out = Vec::new();
    for (j, ti) in [0.0, 30.0, 60.0].into_iter().enumerate() {
        for k in 0..12 {
            let to = 5.0 * k as f64 + 2.5;
            for phi_o in [0.0, 180.0] {
                let p = Pose::new(ti, 0.0, to, phi_o);
                let f = lambert.eval(p.wi(), p.wo())[0] * (1.0 + 0.1 * j as f64);
                out.push(s(out.len() as u32, p, f));
            }
        }
    }
    out
}

#[test]
fn in_plane_slices_select_and_sign_by_geometry() {
    let p = |ti, pi, to, po| s(0, Pose::new(ti, pi, to, po), 1.0);
    let samples = vec![
        p(30.0, 0.0, 40.0, 180.0), // specular side → +40
        p(30.0, 0.0, 20.0, 0.0),   // light side → −20
        p(30.0, 0.0, 20.0, 90.0),  // out of plane → dropped
        p(-30.0, 0.0, 10.0, 0.0),  // light at far side (φ 180): camera at φ 0 is across → +10
        p(30.0, 0.0, 0.0, 77.0),   // camera on the normal: in plane, θo 0
        p(45.0, 0.0, 10.0, 180.0), // a slice of one point → dropped
    ];
    let slices = chart::in_plane_slices(&samples, 6);
    assert_eq!(slices.len(), 1);
    assert_eq!(slices[0].theta_i_deg, 30.0);
    let xs: Vec<f64> =
        slices[0].points.iter().map(|q| (q.theta_o_signed_deg * 1e9).round() / 1e9).collect();
    assert_eq!(xs, vec![-20.0, 0.0, 10.0, 40.0]);
}

#[test]
fn slices_chart_draws_points_and_the_fitted_curve_where_the_axes_say() {
    let dir = tempfile::tempdir().unwrap();
    // One slice (θi = 30°), so its curve is the only one drawn.
    let samples: Vec<Sample> =
        in_plane_run().into_iter().filter(|q| q.nominal.theta_i_deg == 30.0).collect();
    let fit = Material::from_toml_str("model = \"lambert\"\nkd = [0.5, 0.5, 0.5]\n").unwrap();
    let path = dir.path().join("slices.png");
    let map: AxesMap =
        chart::slices_chart(&samples, Some(&fit), &path, (700, 500), SliceView::Log).unwrap();
    let img = decode(&path);
    assert_eq!(img.dimensions(), (700, 500));
    assert!(!map.log_x && map.log_y);
    // A measured point at θo = +42.5° on the specular side.
    let f0 = samples.iter().find(|q| q.nominal.theta_o_deg == 42.5).unwrap().brdf[0];
    assert!(color_near(&img, map.to_pixel(42.5, f0), 2, rgb(chart::series_color(0))));
    // The Lambert fit is flat at 0.5/π: at θo = −80° (no sample there) the curve is drawn.
    assert!(color_near(
        &img,
        map.to_pixel(-80.0, 0.5 / std::f64::consts::PI),
        2,
        rgb(chart::series_color(0))
    ));
}

#[test]
fn run_charts_write_all_three_with_a_fit_and_skip_residuals_without() {
    let dir = tempfile::tempdir().unwrap();
    let samples = in_plane_run();
    let fit = Material::from_toml_str("model = \"lambert\"\nkd = [0.5, 0.5, 0.5]\n").unwrap();
    let made = chart::run_charts(&samples, &[], Some(&fit), dir.path()).unwrap();
    let names: Vec<String> = made
        .written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["slices.png", "polar.png", "residuals.png"]);
    for p in &made.written {
        let img = decode(p);
        assert_eq!(img.dimensions(), chart::RUN_CHART_SIZE);
        assert!(non_white(&img) > 2_000, "{} is blank", p.display());
    }
    let d2 = dir.path().join("nofit");
    let made = chart::run_charts(&samples, &[], None, &d2).unwrap();
    assert_eq!(made.written.len(), 2);
    assert_eq!(made.skipped[0].0, "residuals");
}

#[test]
fn residuals_are_normalized_by_the_standard_error() {
    let fit = Material::from_toml_str("model = \"lambert\"\nkd = [0.5, 0.5, 0.5]\n").unwrap();
    let p = Pose::new(30.0, 0.0, 30.0, 180.0); // specular: θh = 0
    let truth = 0.5 / std::f64::consts::PI;
    let sm = Sample {
        brdf: [truth + 0.02, truth, truth - 0.01],
        std: [0.01, 0.01, 0.0],
        ..s(0, p, 0.0)
    };
    let r = chart::residuals(&[sm], &fit);
    assert_eq!(r.len(), 2, "σ = 0 channel left out");
    assert!(r[0].0.abs() < 1e-6, "θh = 0 at the specular pose");
    assert!((r[0].2 - 2.0).abs() < 1e-9 && r[1].2.abs() < 1e-9);
}

#[test]
fn bad_sizes_and_empty_data_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.png");
    let rows = [TradeoffRow { strategy: "grid".into(), budget: 1, rig_s: 1.0, error: Some(0.1) }];
    assert!(matches!(
        chart::tradeoff_chart_styled(
            &rows,
            &path,
            ChartStyle { size: (10, 10), ..ChartStyle::default() }
        ),
        Err(ChartError::Size { .. })
    ));
    assert!(matches!(chart::tradeoff_chart(&[], &path), Err(ChartError::NoData { .. })));
    let off_plane = vec![
        s(0, Pose::new(30.0, 0.0, 30.0, 90.0), 1.0),
        s(1, Pose::new(30.0, 0.0, 40.0, 90.0), 1.0),
    ];
    let e = chart::slices_chart(&off_plane, None, &path, (600, 400), SliceView::Log).unwrap_err();
    assert!(matches!(e, ChartError::NoData { .. }) && e.to_string().contains("x.png"), "{e}");
    assert!(!path.exists());
}

#[test]
fn cli_chart_draws_a_stored_run_with_its_fit() {
    use gonio::store::{RunInfo, RunStore};
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run.gonio");
    let info = RunInfo {
        material_label: "grey".into(),
        config_toml: String::new(),
        plan_json: "{}".into(),
        plan_poses: vec![],
    };
    let store = RunStore::create(&run, &info).unwrap();
    for smp in in_plane_run() {
        store.commit_sample(&smp).unwrap();
    }
    let fit = dir.path().join("fit.json");
    std::fs::write(&fit, r#"{"material": {"model": "lambert", "kd": [0.5, 0.5, 0.5]}, "fit": {}}"#)
        .unwrap();
    let out = dir.path().join("charts");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .arg("chart")
        .arg(&run)
        .arg("--fit")
        .arg(&fit)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["slices.png", "polar.png", "residuals.png"] {
        assert_eq!(decode(&out.join(name)).dimensions(), chart::RUN_CHART_SIZE, "{name}");
    }
    // A missing fit file is named.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .arg("chart")
        .arg(&run)
        .arg("--fit")
        .arg(dir.path().join("nofit.json"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nofit.json"));
}
