//! The MERL table resampled to its bin centres (`export::resample`, `gonio export --format merl
//! --merl-resample`) against independent truth: noise-free samples of a known Cook–Torrance
//! material at scattered angles resample to the closed form at the bin centres
//! (`MeasuredTable::filled_from`); a function linear in the regression's coordinates comes back
//! exactly; bins far from every sample stay holes; bad samples are left out; the file is a MERL
//! file whose sidecar says how it was made.

use glam::DVec3;
use gonio::export::resample::phi_d_scale;
use gonio::export::resample::space::{self, BucketGrid};
use gonio::export::{self, merl_resampled, Resampling};
use gonio::pose::Pose;
use gonio::sample::{flags, Sample};
use gonio_brdf::coords::{from_half_diff, HalfDiff};
use gonio_brdf::table::BINS;
use gonio_brdf::{Brdf, Material, MeasuredTable};

/// A seeded uniform generator in [0, 1).
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state =
            state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The direction pair at continuous bin coordinates `q` (√(θh°·90), θd°, φd°) and half-vector
/// azimuth `phi_h` (radians; an isotropic BRDF does not see it).
pub(crate) fn pair_at(q: [f64; 3], phi_h: f64) -> (DVec3, DVec3) {
    from_half_diff(HalfDiff {
        theta_h: (q[0] * q[0] / 90.0).to_radians(),
        phi_h,
        theta_d: q[1].to_radians(),
        phi_d: q[2].to_radians(),
    })
}

/// A measured sample at (ωi, ωo) holding `f` (σ 1 % of it), unflagged.
fn sample_at(i: u32, wi: DVec3, wo: DVec3, f: [f64; 3]) -> Sample {
    let pose = Pose::from_dirs(wi, wo);
    Sample {
        plan_index: i,
        nominal: pose,
        measured: pose,
        brdf: f,
        std: f.map(|v| 0.01 * v),
        flags: 0,
        rig_time_s: 0.0,
        budget: Default::default(),
    }
}

/// The box of bin coordinates the scattered samples fill: θh bins 25–45 (θh 6.9°–22.5°, the
/// glossy lobe's flank), θd 25°–45°, φd 60°–120°.
const LO: [f64; 3] = [25.0, 25.0, 60.0];
const HI: [f64; 3] = [45.0, 45.0, 120.0];

/// `n` noise-free samples of `brdf` spread uniformly over the box, at random φh.
fn scattered(brdf: &dyn Brdf, n: usize, seed: u64) -> Vec<Sample> {
    let mut u = uniform(seed);
    (0..n)
        .map(|i| {
            let q = [0, 1, 2].map(|a| LO[a] + u() * (HI[a] - LO[a]));
            let (wi, wo) = pair_at(q, u() * std::f64::consts::TAU);
            sample_at(i as u32, wi, wo, brdf.eval(wi, wo))
        })
        .collect()
}

/// The bins whose centre lies at least `margin` bins inside the box in the resampler's
/// distance (a φd bin counting `phi_d_scale`).
fn interior(margin: f64) -> Vec<usize> {
    (0..BINS)
        .filter(|&i| {
            let c = space::centre(i);
            let m = [margin, margin, margin / phi_d_scale(c)];
            (0..3).all(|a| c[a] >= LO[a] + m[a] && c[a] <= HI[a] - m[a])
        })
        .collect()
}

/// Largest relative error of `table` against `want` over `bins`, and the bins it left empty.
fn worst(table: &MeasuredTable, want: impl Fn(usize) -> [f64; 3], bins: &[usize]) -> (f64, usize) {
    let mut e = 0.0f64;
    let mut holes = 0;
    for &idx in bins {
        match table.get_bin(idx) {
            None => holes += 1,
            Some(got) => {
                for (g, w) in got.iter().zip(want(idx)) {
                    e = e.max((g - w).abs() / w);
                }
            }
        }
    }
    (e, holes)
}

/// Noise-free samples of red-plastic (m 0.2) and the study's glossy plastic (m 0.1) at
/// scattered angles (1.25 a bin): the bins inside the samples' box hold the closed form at
/// their centres (all but at most 1 in 1,000, left empty by the fill rule), within 0.2 % for red-plastic and 1 % for the glossy one (the regression's bias
/// over a bandwidth of about 2.5 bins on the m = 0.1 lobe's steep flank; measured 0.09 % and
/// 0.44 %); binned, the same samples are off by 10–20 %, which is what resampling is for.
#[test]
fn noise_free_samples_resample_to_the_closed_form_at_the_bin_centres() {
    let red = Material::preset("red-plastic").unwrap();
    let glossy = gonio::tradeoff::truth::with_roughness(&red, 0.1).unwrap();
    let bins = interior(4.0);
    for (name, m, tolerance) in [("red-plastic", &red, 2e-3), ("glossy", &glossy, 1e-2)] {
        let samples = scattered(m, 30_000, 11);
        let truth = MeasuredTable::filled_from(m);
        let at = |idx: usize| truth.get_bin(idx).unwrap();
        let (table, fill) = merl_resampled(&samples, Resampling::default());
        let (e, holes) = worst(&table, at, &bins);
        let (binned, _) = export::merl_from_samples(&samples, Default::default());
        let (e_binned, _) = worst(&binned, at, &bins);
        println!(
            "{name}: resampled worst {:.4} % over {} interior bins ({holes} holes), binned worst \
             {:.2} %; {fill:?}",
            100.0 * e,
            bins.len(),
            100.0 * e_binned
        );
        // The fill rule's effective count (≥ 4 of a quadratic's about 9 from 80 neighbours)
        // leaves an odd bin inside a random scatter empty: 1 of 6,144 here.
        assert!(holes * 1000 <= bins.len(), "{name}: {holes} holes");
        assert!(e < tolerance, "{name}: {e}");
        assert!(e_binned > 10.0 * e, "{name}: binned {e_binned}, resampled {e}");
        assert_eq!((fill.samples_used, fill.samples_excluded), (samples.len(), 0));
        // The noise the samples' 1 % σ leaves in an estimate: under it, as it averages.
        assert!(fill.relative_sigma.median < 0.01 && fill.relative_sigma.median > 0.0, "{fill:?}");
    }
}

/// f = exp(a + b·u + c·v + d·w) in the bin coordinates: ln f is linear in the regression's
/// coordinates, so every bin the samples surround holds it exactly (to the solve's rounding
/// and its 10⁻⁹ ridge).
struct ExpLinear;

impl Brdf for ExpLinear {
    fn eval(&self, wi: DVec3, wo: DVec3) -> [f64; 3] {
        let q = space::coords_of(wi, wo).unwrap();
        let l = -1.0 + 0.03 * q[0] - 0.02 * q[1] + 0.01 * q[2];
        [l.exp(), (0.5 * l).exp(), (l - 1.0).exp()]
    }
}

#[test]
fn a_function_linear_in_the_coordinates_comes_back_exactly() {
    let samples = scattered(&ExpLinear, 16_000, 5);
    let (table, _) = merl_resampled(&samples, Resampling::default());
    let want = |idx: usize| {
        let (wi, wo) = pair_at(space::centre(idx), 0.0);
        ExpLinear.eval(wi, wo)
    };
    let bins = interior(4.0);
    let (e, holes) = worst(&table, want, &bins);
    println!("exp-linear: worst {e:.2e} over {} bins", bins.len());
    assert_eq!(holes, 0);
    assert!(e < 1e-7, "{e}");
}

/// A bin is filled only with samples within the radius of its centre (φd offsets scaled by
/// `phi_d_scale`): every filled bin has one, and bins beyond the box's reach are −1. Far outside the box, a few samples alone
/// (fewer than the regression needs) fill nothing.
#[test]
fn bins_far_from_every_sample_stay_holes() {
    let red = Material::preset("red-plastic").unwrap();
    let mut samples = scattered(&red, 6_000, 3);
    let mut u = uniform(9);
    for i in 0..5 {
        let q = [80.0 + u(), 60.0 + u(), 20.0 + u()];
        let (wi, wo) = pair_at(q, 1.0);
        samples.push(sample_at(10_000 + i, wi, wo, red.eval(wi, wo)));
    }
    let r = Resampling::default();
    let (table, fill) = merl_resampled(&samples, r);
    let points: Vec<[f64; 3]> = samples
        .iter()
        .map(|s| space::coords_of(s.measured.wi(), s.measured.wo()).unwrap())
        .collect();
    let grid = BucketGrid::new(points, 3);
    let mut filled = 0;
    let mut found = Vec::new();
    for idx in (0..BINS).filter(|&i| table.get_bin(i).is_some()) {
        let c = space::centre(idx);
        let scale = [1.0, 1.0, phi_d_scale(c)];
        grid.k_nearest_scaled(c, 1, r.radius_bins, scale, &mut found);
        assert_eq!(found.len(), 1, "bin {idx} at {c:?}: no sample within the radius");
        assert!((0..2).all(|a| c[a] > LO[a] - r.radius_bins && c[a] < HI[a] + r.radius_bins));
        filled += 1;
    }
    assert_eq!(filled, fill.filled_bins);
    assert!(fill.holes_too_few > 0, "{fill:?}");
    // The far bins are holes, the box's middle is not.
    let (wi, wo) = pair_at([80.5, 60.5, 20.5], 0.0);
    assert!(table.lookup_nearest(wi, wo).is_none());
    let (wi, wo) = pair_at([35.5, 35.5, 90.5], 0.0);
    assert!(table.lookup_nearest(wi, wo).is_some());
}

/// Occluded samples (whatever value they hold) and samples whose angles give no half vector
/// (not finite: the same path as ωi = −ωo, which angles in degrees never hit exactly) are
/// left out: the table is the one of the good samples alone.
#[test]
fn bad_samples_are_left_out() {
    let red = Material::preset("red-plastic").unwrap();
    let good = scattered(&red, 3_000, 21);
    let mut all = good.clone();
    for s in good.iter().step_by(10) {
        all.push(Sample { flags: flags::OCCLUDED, brdf: [1e6; 3], ..s.clone() });
    }
    let mut lost = good[7].clone();
    lost.measured.theta_o_deg = f64::NAN;
    all.push(lost);
    let (clean, fill_clean) = merl_resampled(&good, Resampling::default());
    let (t, fill) = merl_resampled(&all, Resampling::default());
    assert_eq!(fill.samples_used, good.len());
    assert_eq!(fill.samples_excluded, all.len() - good.len());
    assert_eq!(fill.filled_bins, fill_clean.filled_bins);
    for idx in 0..BINS {
        assert_eq!(t.raw_bin(idx), clean.raw_bin(idx), "bin {idx}");
    }
}

/// `gonio export --format merl --merl-resample`'s writer: a MERL file (the format's exact
/// size, read back bin for bin) and a sidecar saying how it was made and counting the bins;
/// bad parameters are refused naming the parameter.
#[test]
fn the_resampled_file_is_a_merl_file_with_its_account() {
    let red = Material::preset("red-plastic").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let info = gonio::store::RunInfo {
        material_label: "red-plastic".into(),
        config_toml: String::new(),
        plan_json: "{}".into(),
        plan_poses: vec![Pose::new(30.0, 0.0, 30.0, 180.0)],
    };
    let store = gonio::store::RunStore::create(dir.path().join("r.gonio"), &info).unwrap();
    let samples = scattered(&red, 2_000, 4);
    // The pose itself at φi = 0 (an isotropic run); its cells anywhere.
    let at = Pose::new(30.0, 0.0, 30.0, 180.0);
    let pose = Sample { plan_index: 0, nominal: at, measured: at, ..samples[0].clone() };
    let cells: Vec<gonio::measure::cells::CellSample> = samples
        .iter()
        .enumerate()
        .map(|(k, s)| gonio::measure::cells::CellSample {
            cell: k as u32,
            sample: Sample { plan_index: 0, ..s.clone() },
        })
        .collect();
    store.commit_pose(&pose, &cells).unwrap();
    let out = dir.path().join("r.binary");
    let w = export::write_merl_from_run(&store, &out, Resampling::default(), Default::default())
        .unwrap();
    assert_eq!(std::fs::metadata(&out).unwrap().len(), 34_992_012);
    let back = MeasuredTable::read_merl_path(&out).unwrap();
    let (want, _) = merl_resampled(&store.samples().unwrap(), Resampling::default());
    assert_eq!(back.filled_bins(), want.filled_bins());
    let r = w.resampled.unwrap();
    assert_eq!(r.filled_bins, back.filled_bins());
    assert!(r.filled_bins > 0);
    let side: serde_json::Value =
        serde_json::from_slice(&std::fs::read(export::sidecar_path(&out)).unwrap()).unwrap();
    let src = &side["merl_source"];
    assert_eq!(src["method"], "resampled");
    assert_eq!(src["resample_fill"]["filled_bins"], r.filled_bins);
    assert_eq!(src["parameters"]["radius_bins"], Resampling::default().radius_bins);
    assert_eq!(src["edge_reach_bins"], gonio::export::resample::EDGE_REACH_BINS);
    let orders = ["filled_quadratic", "filled_quadratic_edge", "filled_linear", "filled_mean"];
    let by_order: u64 = orders.iter().map(|k| src["resample_fill"][k].as_u64().unwrap()).sum();
    assert_eq!(by_order, r.filled_bins as u64);
    assert!(src["resampling"].as_str().unwrap().contains("centre"));
    let bad = Resampling { radius_bins: -1.0, ..Default::default() };
    let e = export::write_merl_from_run(&store, &out, bad, Default::default()).unwrap_err();
    assert!(e.to_string().contains("radius"), "{e}");
}

/// The bins whose centre lies outside the samples' box by at most `beyond` bins in θh or θd
/// (one coordinate, the others inside the box by a margin of 2 bins, φd scaled): the edge of
/// the samples' reach.
fn just_beyond(beyond: f64) -> Vec<usize> {
    (0..BINS)
        .filter(|&i| {
            let c = space::centre(i);
            let m = [2.0, 2.0, 2.0 / phi_d_scale(c)];
            let inside = |a: usize| c[a] >= LO[a] + m[a] && c[a] <= HI[a] - m[a];
            let out = |a: usize| {
                let d = (LO[a] - c[a]).max(c[a] - HI[a]);
                d > 0.0 && d <= beyond
            };
            inside(2) && ((out(0) && inside(1)) || (out(1) && inside(0)))
        })
        .collect()
}

/// Noise-free samples filling a box: the bins just beyond its faces (centres up to 1.5 bins
/// out, where the quadratic extrapolates one-sided and fails its effective count) are filled
/// by the edge rule (`export::resample`), all but 3 in 100 (those with no sample within the
/// edge reach, 2 bins: 2.2 % measured), and hold the closed form within 2.5 % at the median
/// and 20 % at the 90th percentile (measured 0.96 % / 10.0 % red-plastic, 1.38 % / 17.8 %
/// glossy: deterministic, seeded and noise-free; the worst are past
/// the θh face, where the m = 0.2 lobe falls by half over 1.5 bins and the estimate is held
/// at its neighbours' range). Each order's count is in the account.
#[test]
fn bins_just_beyond_the_samples_edge_are_filled_near_the_truth() {
    let red = Material::preset("red-plastic").unwrap();
    let glossy = gonio::tradeoff::truth::with_roughness(&red, 0.1).unwrap();
    let bins = just_beyond(1.5);
    assert!(bins.len() > 1000, "{}", bins.len());
    for (name, m) in [("red-plastic", &red), ("glossy", &glossy)] {
        let samples = scattered(m, 30_000, 11);
        let truth = MeasuredTable::filled_from(m);
        let (table, fill) = merl_resampled(&samples, Resampling::default());
        let mut errors: Vec<f64> = bins
            .iter()
            .filter_map(|&idx| {
                let (got, want) = (table.get_bin(idx)?, truth.get_bin(idx)?);
                Some((0..3).map(|c| (got[c] - want[c]).abs() / want[c]).fold(0.0, f64::max))
            })
            .collect();
        errors.sort_by(f64::total_cmp);
        let holes = bins.len() - errors.len();
        let at = |q: f64| errors[((errors.len() - 1) as f64 * q) as usize];
        println!(
            "{name}: {} bins just beyond the box, {holes} holes, error median {:.2} % p90 {:.2} % \
             max {:.2} %; {fill:?}",
            bins.len(),
            100.0 * at(0.5),
            100.0 * at(0.9),
            100.0 * at(1.0)
        );
        assert!(holes * 100 <= 3 * bins.len(), "{name}: {holes} holes of {}", bins.len());
        assert!(at(0.5) < 0.025 && at(0.9) < 0.20, "{name}: {} {}", at(0.5), at(0.9));
        assert!(fill.filled_quadratic_edge + fill.filled_linear > 0, "{fill:?}");
        let orders = fill.filled_quadratic
            + fill.filled_quadratic_edge
            + fill.filled_linear
            + fill.filled_mean;
        assert_eq!(orders, fill.filled_bins, "{fill:?}");
        assert!(fill.relative_sigma.max < 1.0, "{fill:?}");
    }
}

/// A seeded standard normal (Box–Muller).
fn normal(seed: u64) -> impl FnMut() -> f64 {
    let mut u = uniform(seed);
    move || {
        let (a, b) = (u().max(1e-300), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// Noisy samples (5 % Gaussian, σ said) in the box, sparse enough that the edge bins'
/// polynomials extrapolate through noise: every filled bin's value, per channel, lies within
/// the span of its neighbours' values (the 80 nearest within the radius, as the rule finds
/// them) widened by 3 σ — the refused estimates counted — and the σ summary holds no absurd
/// value (under 100 %: a bin's σ is noise, and for a lower order its bias, not an
/// extrapolation's blow-up). Bins whose nearest sample is farther than the edge reach and
/// one bin more are holes.
#[test]
fn no_estimate_lies_outside_its_neighbours_range() {
    let red = Material::preset("red-plastic").unwrap();
    let mut g = normal(17);
    let samples: Vec<Sample> = scattered(&red, 4_000, 23)
        .into_iter()
        .map(|s| {
            let brdf = s.brdf.map(|v| v * (1.0 + 0.05 * g()));
            Sample { brdf, std: s.brdf.map(|v| 0.01 * v), ..s }
        })
        .collect();
    let r = Resampling::default();
    let (table, fill) = merl_resampled(&samples, r);
    println!("{fill:?}");
    let points: Vec<[f64; 3]> = samples
        .iter()
        .map(|s| space::coords_of(s.measured.wi(), s.measured.wo()).unwrap())
        .collect();
    let grid = BucketGrid::new(points, 3);
    let mut found = Vec::new();
    let mut far_filled = 0;
    for idx in (0..BINS).filter(|&i| table.get_bin(i).is_some()) {
        let got = table.get_bin(idx).unwrap();
        let c = space::centre(idx);
        let scale = [1.0, 1.0, phi_d_scale(c)];
        grid.k_nearest_scaled(c, r.neighbours, r.radius_bins, scale, &mut found);
        for (ch, &v) in got.iter().enumerate() {
            let (lo, hi) = found.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &(_, id)| {
                let s = &samples[id as usize];
                (lo.min(s.brdf[ch] - 3.0 * s.std[ch]), hi.max(s.brdf[ch] + 3.0 * s.std[ch]))
            });
            // 1e-12: the round trip through ln f.
            assert!(
                v >= lo * (1.0 - 1e-12) && v <= hi * (1.0 + 1e-12),
                "bin {idx} channel {ch}: {v} outside [{lo}, {hi}]"
            );
        }
        far_filled +=
            usize::from(found[0].0.sqrt() > gonio::export::resample::EDGE_REACH_BINS + 1.0);
    }
    assert!(fill.out_of_range_quadratic + fill.out_of_range_linear > 0, "{fill:?}");
    assert!(fill.relative_sigma.max < 1.0, "{fill:?}");
    assert_eq!(far_filled, 0);
}
