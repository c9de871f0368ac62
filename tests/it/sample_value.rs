//! Which samples carry a BRDF value (`gonio::sample::has_value`, `is_detection`) and that
//! every consumer takes exactly those: a run with a sample of each kind (a plain value,
//! occluded, saturated, under the noise floor, no value, and no value as older files wrote it)
//! binned and resampled into MERL tables, written as ASTM and CSV read back, scored by the
//! coverage study and offered to the fit — each against the subset chosen here by hand. And
//! the resampled table's σ summary where an estimate is 0 ± σ.

use std::collections::BTreeMap;

use glam::DVec3;
use gonio::export::{self, merl_resampled, MerlBinning, Resampling};
use gonio::fit::Observations;
use gonio::pose::Pose;
use gonio::sample::{flags, has_value, is_detection, Sample};
use gonio::store::{RunInfo, RunStore};
use gonio::tradeoff::coverage::{CoverageRow, ZStats};
use gonio_brdf::table::BINS;
use gonio_brdf::{Brdf, Lambert, Material, MeasuredTable};

use crate::resample::{pair_at, uniform};

/// What kind of sample a test sample is (the flags and value it gets).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Value,
    Occluded,
    Saturated,
    UnderNoise,
    NoValue,
    /// No value as files before `flags::NO_VALUE` wrote it: UNDER_NOISE, value and σ 0.
    LegacyNoValue,
}

const KINDS: [Kind; 6] = [
    Kind::Value,
    Kind::Occluded,
    Kind::Saturated,
    Kind::UnderNoise,
    Kind::NoValue,
    Kind::LegacyNoValue,
];

/// A sample of `kind` at `pose` whose value, where it has one, is `f` (σ 2 % of it; an
/// under-noise one 0.001 ± 0.002). The values of samples without one are far off any truth.
fn sample_of(kind: Kind, i: u32, pose: Pose, f: [f64; 3]) -> Sample {
    let (brdf, std, bits) = match kind {
        Kind::Value => (f, f.map(|v| 0.02 * v), flags::FEW_FRAMES * u32::from(i % 2 == 1)),
        Kind::Occluded => ([7.0; 3], [0.1; 3], flags::OCCLUDED),
        Kind::Saturated => ([5.0; 3], [0.1; 3], flags::SATURATED | flags::FEW_FRAMES),
        Kind::UnderNoise => ([0.001, -0.0005, 0.0], [0.002; 3], flags::UNDER_NOISE),
        Kind::NoValue => ([0.0; 3], [0.0; 3], flags::NO_VALUE),
        Kind::LegacyNoValue => ([0.0; 3], [0.0; 3], flags::UNDER_NOISE),
    };
    Sample {
        plan_index: i,
        nominal: pose,
        measured: pose,
        brdf,
        std,
        flags: bits,
        rig_time_s: f64::from(i),
        budget: Default::default(),
    }
}

/// Each kind at its own poses (in-plane, distinct MERL bins), plus, in one bin, a value and a
/// no-value sample together; kind by sample.
fn mixed_run() -> Vec<(Kind, Sample)> {
    let mut out = Vec::new();
    let mut i = 0;
    for (k, &kind) in KINDS.iter().enumerate() {
        for j in 0..3 {
            let pose = Pose::new(10.0 + 7.0 * k as f64, 0.0, 15.0 + 9.0 * j as f64, 180.0);
            let f = [0.1 + 0.01 * f64::from(i), 0.2, 0.3];
            out.push((kind, sample_of(kind, i, pose, f)));
            i += 1;
        }
    }
    // A value and a no-value sample at the same angles: the bin holds the value, not its half.
    let pose = Pose::new(60.0, 0.0, 20.0, 180.0);
    out.push((Kind::Value, sample_of(Kind::Value, i, pose, [0.8, 0.6, 0.4])));
    out.push((Kind::NoValue, sample_of(Kind::NoValue, i + 1, pose, [0.0; 3])));
    out
}

/// The rule, per kind, by hand: which kinds carry a value, and which a detected one.
fn carries_value(kind: Kind) -> bool {
    matches!(kind, Kind::Value | Kind::UnderNoise)
}

fn detected(kind: Kind) -> bool {
    kind == Kind::Value
}

#[test]
fn the_rule_says_which_kind_carries_a_value() {
    for (kind, s) in mixed_run() {
        assert_eq!(s.has_value(), carries_value(kind), "{kind:?}: {s:?}");
        assert_eq!(s.is_detection(), detected(kind), "{kind:?}: {s:?}");
        assert_eq!(has_value(s.flags, s.brdf, s.std), carries_value(kind));
        assert_eq!(is_detection(s.flags, s.brdf, s.std), detected(kind));
    }
    // An under-noise estimate of exactly 0 with its σ is a value; only σ 0 too is none.
    assert!(has_value(flags::UNDER_NOISE, [0.0; 3], [1e-4; 3]));
    assert!(!has_value(flags::UNDER_NOISE, [0.0; 3], [0.0; 3]));
    // The flags that only qualify a value leave it one.
    for bit in [flags::CLIPPED, flags::NONLINEAR, flags::PATCH_MODEL, flags::ANGLE_UNBOUNDED] {
        assert!(is_detection(bit | flags::POSITION_WARNING, [0.1; 3], [0.01; 3]), "{bit}");
    }
}

/// Binned MERL: every bin is the mean of exactly the samples with a value in it (computed here
/// by hand), the bins of the others are −1, and the bin a no-value sample shares with a value
/// holds that value, not its mean with 0.
#[test]
fn merl_bins_hold_exactly_the_samples_with_a_value() {
    let run = mixed_run();
    let samples: Vec<Sample> = run.iter().map(|(_, s)| s.clone()).collect();
    let mut want: BTreeMap<usize, ([f64; 3], u32)> = BTreeMap::new();
    let mut left_out = 0;
    for (kind, s) in &run {
        let idx = MeasuredTable::bin_index_of(s.measured.wi(), s.measured.wo()).unwrap();
        if carries_value(*kind) {
            let e = want.entry(idx).or_insert(([0.0; 3], 0));
            for c in 0..3 {
                e.0[c] += s.brdf[c];
            }
            e.1 += 1;
        } else {
            left_out += 1;
        }
    }
    let (table, fill) = export::merl_from_samples(&samples, MerlBinning::default());
    assert_eq!((fill.samples_used, fill.samples_excluded), (run.len() - left_out, left_out));
    assert_eq!(fill.filled_bins, want.len());
    for idx in 0..BINS {
        match want.get(&idx) {
            Some((sum, n)) => {
                let mean = sum.map(|v| (v / f64::from(*n)).max(0.0));
                let got = table.get_bin(idx).unwrap();
                for c in 0..3 {
                    assert!((got[c] - mean[c]).abs() <= 1e-12 * mean[c].max(1.0), "bin {idx}");
                }
            }
            None => assert_eq!(table.raw_bin(idx), [-1.0; 3], "bin {idx}"),
        }
    }
    let shared = run.last().unwrap().1.measured;
    let got = table.lookup_nearest(shared.wi(), shared.wo()).unwrap();
    assert!((got[0] - 0.8).abs() < 1e-12, "the shared bin holds the value alone: {got:?}");
    // The under-noise estimate's negative channel is clamped, counted.
    assert_eq!(fill.bins_clamped, 3);
}

/// `n` positions spread over a box of bin coordinates (continuous MERL bin coordinates
/// √(θh°·90), θd°, φd°; a seeded generator), at random φh.
fn scattered_poses(lo: [f64; 3], hi: [f64; 3], n: usize, seed: u64) -> Vec<Pose> {
    let mut u = uniform(seed);
    (0..n)
        .map(|_| {
            let q = [0, 1, 2].map(|a| lo[a] + u() * (hi[a] - lo[a]));
            let (wi, wo) = pair_at(q, u() * std::f64::consts::TAU);
            Pose::from_dirs(wi, wo)
        })
        .collect()
}

/// Resampled MERL: the table of every sample is the table of the ones with a value alone, bin
/// for bin — samples without one, at the same angles as values, change nothing — and an
/// under-noise sample is used (the table of values flagged UNDER_NOISE is the unflagged one's).
#[test]
fn resampling_uses_exactly_the_samples_with_a_value() {
    let red = Material::preset("red-plastic").unwrap();
    let poses = scattered_poses([25.0, 25.0, 60.0], [45.0, 45.0, 120.0], 2_500, 5);
    let values: Vec<Sample> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| sample_of(Kind::Value, i as u32, *p, red.eval(p.wi(), p.wo())))
        .map(|s| Sample { flags: 0, ..s })
        .collect();
    let mut all = values.clone();
    for (k, s) in values.iter().enumerate().step_by(7) {
        let kind = [Kind::Occluded, Kind::Saturated, Kind::NoValue, Kind::LegacyNoValue][k % 4];
        all.push(sample_of(kind, 10_000 + k as u32, s.measured, s.brdf));
    }
    let (clean, clean_fill) = merl_resampled(&values, Resampling::default());
    let (t, fill) = merl_resampled(&all, Resampling::default());
    assert!(clean_fill.filled_bins > 1_000, "{clean_fill:?}");
    assert_eq!(
        (fill.samples_used, fill.samples_excluded),
        (values.len(), all.len() - values.len())
    );
    assert_eq!(fill.filled_bins, clean_fill.filled_bins);
    for idx in 0..BINS {
        assert_eq!(t.raw_bin(idx), clean.raw_bin(idx), "bin {idx}");
    }
    // The same values flagged UNDER_NOISE (σ > 0: estimates, not holes) make the same table.
    let under: Vec<Sample> =
        values.iter().map(|s| Sample { flags: flags::UNDER_NOISE, ..s.clone() }).collect();
    let (u, under_fill) = merl_resampled(&under, Resampling::default());
    assert_eq!(under_fill.samples_used, values.len());
    for idx in 0..BINS {
        assert_eq!(u.raw_bin(idx), clean.raw_bin(idx), "bin {idx}");
    }
}

/// A run file holding the samples.
fn store_of(dir: &std::path::Path, samples: &[Sample]) -> RunStore {
    let info = RunInfo {
        material_label: "mixed".into(),
        config_toml: String::new(),
        plan_json: "{}".into(),
        plan_poses: samples.iter().map(|s| s.nominal).collect(),
    };
    let store = RunStore::create(dir.join("mixed.gonio"), &info).unwrap();
    for s in samples {
        store.commit_sample(s).unwrap();
    }
    store
}

/// ASTM (no σ in the format) holds exactly the detected values, row for row as the format
/// writes the hand-picked ones; the CSV holds every sample, and read back as a table it gives
/// the detected ones.
#[test]
fn astm_and_the_csv_table_take_the_detected_values() {
    let run = mixed_run();
    let samples: Vec<Sample> = run.iter().map(|(_, s)| s.clone()).collect();
    let dir = tempfile::tempdir().unwrap();
    let store = store_of(dir.path(), &samples);
    let out = dir.path().join("mixed.astm");
    let rows = export::write_astm_from_run(&store, &out).unwrap();
    let picked: Vec<export::astm::AstmRow> = run
        .iter()
        .filter(|(k, _)| detected(*k))
        .map(|(_, s)| export::astm::AstmRow { pose: s.measured, brdf: s.brdf })
        .collect();
    assert_eq!(rows, picked.len());
    let text = std::fs::read_to_string(&out).unwrap();
    let source = format!("gonio {} run", env!("CARGO_PKG_VERSION"));
    assert_eq!(text, export::astm::astm_text(&picked, &source, "mixed"));

    let csv = dir.path().join("mixed.csv");
    export::write_csv(&store, &csv).unwrap();
    let body = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(body.lines().count(), 1 + samples.len(), "the CSV keeps every sample");
    let table = export::read_table(&csv, None).unwrap();
    let mut got: Vec<u64> = table.samples.iter().map(|s| s.brdf[0].to_bits()).collect();
    let mut want: Vec<u64> =
        run.iter().filter(|(k, _)| detected(*k)).map(|(_, s)| s.brdf[0].to_bits()).collect();
    got.sort_unstable();
    want.sort_unstable();
    assert_eq!(got, want);
}

/// The coverage study scores exactly the samples with a value: with values on the truth
/// (z = 0) and the under-noise estimates off it by their own z, the mean z is theirs over
/// the samples with a value, never moved by the far-off values of the others.
#[test]
fn coverage_scores_exactly_the_samples_with_a_value() {
    let truth = Lambert { kd: [0.3, 0.3, 0.3] };
    let f = truth.eval(DVec3::Z, DVec3::Z);
    let run: Vec<(Kind, Sample)> = mixed_run()
        .into_iter()
        .map(|(k, s)| match k {
            Kind::Value => (k, Sample { brdf: f, std: [0.01; 3], ..s }),
            _ => (k, s),
        })
        .collect();
    let samples: Vec<Sample> = run.iter().map(|(_, s)| s.clone()).collect();
    let mut z = ZStats::default();
    z.add(&samples, &truth, Sample::std_total);
    let mut row = CoverageRow::default();
    z.fill(&mut row);
    let with_value = run.iter().filter(|(k, _)| carries_value(*k)).count();
    assert_eq!(row.samples, with_value);
    // By hand: z per channel of each under-noise sample, (v − f)/0.002, and 0 for the values.
    let under = sample_of(Kind::UnderNoise, 0, Pose::new(0.0, 0.0, 0.0, 0.0), f);
    let n_under = run.iter().filter(|(k, _)| *k == Kind::UnderNoise).count() as f64;
    let n = with_value as f64;
    for ((mean_z, v), t) in row.mean_z.iter().zip(under.brdf).zip(f) {
        let zu = (v - t) / 0.002;
        assert!((mean_z - zu * n_under / n).abs() < 1e-9, "{row:?}");
    }
}

/// The fit takes the detected values and counts the rest by reason.
#[test]
fn the_fit_takes_the_detected_values_and_counts_the_rest() {
    let run = mixed_run();
    let samples: Vec<Sample> = run.iter().map(|(_, s)| s.clone()).collect();
    let o = Observations::from_samples(&samples);
    let count = |kind: Kind| run.iter().filter(|(k, _)| *k == kind).count();
    assert_eq!(o.len(), count(Kind::Value));
    let e = &o.excluded;
    assert_eq!(e.occluded, count(Kind::Occluded));
    assert_eq!(e.saturated, count(Kind::Saturated));
    assert_eq!(e.under_noise, count(Kind::UnderNoise));
    assert_eq!(e.no_value, count(Kind::NoValue) + count(Kind::LegacyNoValue));
    assert_eq!(e.invalid, 0);
}

/// Where the samples are 0 ± σ the resampled estimate is 0 with an absolute σ of at most a
/// sample's (σ·√Σlᵢ² = σ/√effective), and the summary counts those bins as not resolved from
/// zero instead of giving a relative σ (which is σ/0); the bins of a positive lobe far from
/// them keep exactly their own relative σ.
#[test]
fn the_sigma_summary_keeps_estimates_near_zero_apart() {
    const SIGMA: f64 = 0.01;
    let zero: Vec<Sample> = scattered_poses([52.0, 5.0, 60.0], [66.0, 15.0, 120.0], 1_500, 9)
        .into_iter()
        .enumerate()
        .map(|(i, p)| Sample {
            std: [SIGMA; 3],
            flags: flags::UNDER_NOISE,
            ..sample_of(Kind::Value, i as u32, p, [0.0; 3])
        })
        .collect();
    let (t, fill) = merl_resampled(&zero, Resampling::default());
    assert!(fill.filled_bins > 200, "{fill:?}");
    assert_eq!(fill.bins_not_resolved, fill.filled_bins, "{fill:?}");
    assert_eq!(fill.relative_sigma, Default::default(), "no bin resolved: {fill:?}");
    let s = fill.not_resolved_sigma;
    assert!(s.max <= SIGMA * (1.0 + 1e-9), "{fill:?}");
    let eff = fill.effective_samples;
    assert!(s.p10 >= SIGMA / eff.max.sqrt() * (1.0 - 1e-9), "{fill:?}");
    assert!(s.p10 > 0.0 && s.p10 <= s.median && s.median <= s.p90, "{fill:?}");
    for idx in 0..BINS {
        if let Some(v) = t.get_bin(idx) {
            assert_eq!(v, [0.0; 3], "bin {idx}");
        }
    }

    let red = Material::preset("red-plastic").unwrap();
    let lobe: Vec<Sample> = scattered_poses([25.0, 25.0, 60.0], [45.0, 45.0, 120.0], 2_500, 5)
        .into_iter()
        .enumerate()
        .map(|(i, p)| Sample {
            flags: 0,
            ..sample_of(Kind::Value, 5_000 + i as u32, p, red.eval(p.wi(), p.wo()))
        })
        .collect();
    let (_, lobe_fill) = merl_resampled(&lobe, Resampling::default());
    assert!(lobe_fill.relative_sigma.max > 0.0, "{lobe_fill:?}");
    let both: Vec<Sample> = zero.iter().chain(&lobe).cloned().collect();
    let (_, both_fill) = merl_resampled(&both, Resampling::default());
    assert_eq!(both_fill.filled_bins, fill.filled_bins + lobe_fill.filled_bins);
    assert_eq!(both_fill.bins_not_resolved, fill.bins_not_resolved + lobe_fill.bins_not_resolved);
    assert_eq!(both_fill.relative_sigma, lobe_fill.relative_sigma);
    if lobe_fill.bins_not_resolved == 0 {
        assert_eq!(both_fill.not_resolved_sigma, fill.not_resolved_sigma);
    }
}
