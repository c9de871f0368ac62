//! Lamp-drift correction from the sentinel series (`store::sentinels`): one pure function,
//! `correct` (per sample the ratio r(t) it is divided by and the residual, 1/sr). Readers get
//! corrected samples (`RunStore::samples()`: value and `std` divided by r); the rows stay as
//! measured (`samples_raw()`). Owns the arithmetic, not when sentinels are taken (`engine`).

use serde::Serialize;

use super::sentinels::Sentinel;
use crate::sample::Sample;

/// The drift correction of one sample: divide its value by `ratio`; `residual` is the
/// standard uncertainty the correction adds to the corrected value, per channel, 1/sr.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Correction {
    pub ratio: [f64; 3],
    pub residual: [f64; 3],
}

impl Correction {
    /// No correction (a run without usable sentinels).
    pub const NONE: Correction = Correction { ratio: [1.0; 3], residual: [0.0; 3] };
}

/// A sentinel the correction uses: unflagged, with a positive finite value in every channel.
fn usable(s: &Sentinel) -> bool {
    s.flags == 0 && s.value.iter().all(|v| v.is_finite() && *v > 0.0)
}

/// Where a sample's time falls in the series (indices into the usable sentinels).
enum Span {
    /// Between two sentinels of one session: interpolated.
    Between(usize, usize),
    /// Before the first or after the last sentinel of its session: held at `at`, extrapolation
    /// error from the slope to `neighbour` (in the same session), if any.
    Hold { at: usize, neighbour: Option<usize> },
}

fn locate(p: &[&Sentinel], t: f64) -> Span {
    let same = |i: usize, j: usize| p[i].session == p[j].session;
    match p.iter().rposition(|s| s.rig_time_s <= t) {
        None => Span::Hold { at: 0, neighbour: (p.len() > 1 && same(0, 1)).then_some(1) },
        Some(a) if a + 1 < p.len() && same(a, a + 1) => Span::Between(a, a + 1),
        Some(a) => Span::Hold { at: a, neighbour: (a > 0 && same(a, a - 1)).then(|| a - 1) },
    }
}

/// Random-walk rate of the ratio, ratio²/s, channel `c`, estimated at interior sentinel `k`
/// from its slope change D = (r₊ − r)/h₂ − (r − r₋)/h₁: E[D²] = q (1/h₁ + 1/h₂) + Var_noise(D)
/// for a walk of rate q, so q̂ = max(0, D² − Var_noise)/(1/h₁ + 1/h₂). A smooth drift of
/// curvature r″ gives q̂ ≈ r″²h³/2: the bridge error below then exceeds the linear
/// interpolation's true error r″h²/8 (conservative). `None` at an end of a session.
fn walk_rate_at(p: &[&Sentinel], k: usize, c: usize) -> Option<f64> {
    if k == 0 || k + 1 >= p.len() || p[k - 1].session != p[k].session {
        return None;
    }
    if p[k + 1].session != p[k].session {
        return None;
    }
    let s0 = p[0].value[c];
    let (a, b, d) = (p[k - 1], p[k], p[k + 1]);
    let (h1, h2) = (b.rig_time_s - a.rig_time_s, d.rig_time_s - b.rig_time_s);
    if h1 <= 0.0 || h2 <= 0.0 {
        return None;
    }
    let r = |s: &Sentinel| s.value[c] / s0;
    let slope_change = (r(d) - r(b)) / h2 - (r(b) - r(a)) / h1;
    let sd = |s: &Sentinel| s.std[c] / s0;
    let noise =
        (sd(d) / h2).powi(2) + (sd(b) * (1.0 / h1 + 1.0 / h2)).powi(2) + (sd(a) / h1).powi(2);
    Some((slope_change.powi(2) - noise).max(0.0) / (1.0 / h1 + 1.0 / h2))
}

/// Mean walk rate over the interior sentinels from `lo − 1` to `hi + 1` (0 when none).
fn walk_rate(p: &[&Sentinel], lo: usize, hi: usize, c: usize) -> f64 {
    let q: Vec<f64> =
        (lo.saturating_sub(1)..=hi + 1).filter_map(|k| walk_rate_at(p, k, c)).collect();
    if q.is_empty() {
        0.0
    } else {
        q.iter().sum::<f64>() / q.len() as f64
    }
}

/// Ratio and its variance (ratio²) at time `t`, channel `c`.
///
/// Between sentinels a and b (w = (t − t_a)/(t_b − t_a)): r = ((1 − w) S_a + w S_b)/S₀. Its
/// variance is the sentinels' noise through ∂r/∂S_a = (1 − w)/S₀, ∂r/∂S_b = w/S₀,
/// ∂r/∂S₀ = −r/S₀ (summed where a or b is the first sentinel itself), plus the Brownian bridge
/// q̂ (t − t_a)(t_b − t)/(t_b − t_a) for what the line misses between them. Outside its
/// session's sentinels the ratio is held at the nearest one, adding (slope · Δt)² + q̂ Δt.
fn ratio_at(p: &[&Sentinel], t: f64, c: usize) -> (f64, f64) {
    let s0 = p[0].value[c];
    let mut grad = vec![0.0; p.len()];
    let (r, extra) = match locate(p, t) {
        Span::Between(a, b) => {
            let (ta, tb) = (p[a].rig_time_s, p[b].rig_time_s);
            let w = if tb > ta { ((t - ta) / (tb - ta)).clamp(0.0, 1.0) } else { 0.0 };
            let s = (1.0 - w) * p[a].value[c] + w * p[b].value[c];
            let r = s / s0;
            grad[a] += (1.0 - w) / s0;
            grad[b] += w / s0;
            grad[0] -= r / s0;
            let bridge =
                if tb > ta { (t - ta).max(0.0) * (tb - t).max(0.0) / (tb - ta) } else { 0.0 };
            (r, walk_rate(p, a, b, c) * bridge)
        }
        Span::Hold { at, neighbour } => {
            let r = p[at].value[c] / s0;
            grad[at] += 1.0 / s0;
            grad[0] -= r / s0;
            let dt = (t - p[at].rig_time_s).abs();
            let slope = neighbour.map_or(0.0, |n| {
                let h = p[at].rig_time_s - p[n].rig_time_s;
                if h == 0.0 {
                    0.0
                } else {
                    (r - p[n].value[c] / s0) / h
                }
            });
            (r, (slope * dt).powi(2) + walk_rate(p, at, at, c) * dt)
        }
    };
    let noise: f64 = grad.iter().zip(p).map(|(g, s)| (g * s.std[c]).powi(2)).sum();
    (r, noise + extra)
}

/// The drift correction of every sample (same order) from the run's sentinel series: the
/// ratio r(t) = S(t)/S₀ per channel at the sample's rig time — S(t) the sentinel value
/// interpolated linearly in rig time between the two sentinels around the sample (of one
/// session), S₀ the run's first sentinel, taken right after calibration (the white's lamp
/// state) — and the residual |f/r| · σ_r/r, σ_r² the
/// variance of `ratio_at` (sentinel noise and interpolation). Flagged sentinels are left out;
/// with no usable sentinel every correction is `Correction::NONE`. A known drift that is
/// linear in time between sentinels is removed exactly. Part of the residual — the first
/// sentinel's own noise — is common to all samples (like the calibration's scale).
pub fn correct(samples: &[Sample], series: &[Sentinel]) -> Vec<Correction> {
    let p: Vec<&Sentinel> = series.iter().filter(|s| usable(s)).collect();
    if p.is_empty() {
        return vec![Correction::NONE; samples.len()];
    }
    samples
        .iter()
        .map(|s| {
            let mut out = Correction::NONE;
            for c in 0..3 {
                let (r, var) = ratio_at(&p, s.rig_time_s, c);
                out.ratio[c] = r;
                out.residual[c] = (s.brdf[c] / r).abs() * var.max(0.0).sqrt() / r;
            }
            out
        })
        .collect()
}

/// `samples` with the correction applied: value, `std` and every part of the budget divided
/// by the ratio per channel, and the residual as the budget's `drift` part (so `std`, the
/// independent part, takes it in). Without usable sentinels the samples come back unchanged,
/// bit for bit.
pub fn apply(mut samples: Vec<Sample>, series: &[Sentinel]) -> Vec<Sample> {
    if !series.iter().any(usable) {
        return samples;
    }
    let corrections = correct(&samples, series);
    for (s, k) in samples.iter_mut().zip(corrections) {
        let divide = |v: &mut [f64; 3]| (0..3).for_each(|c| v[c] /= k.ratio[c]);
        divide(&mut s.brdf);
        divide(&mut s.std);
        let b = &mut s.budget;
        let parts = [&mut b.noise, &mut b.dark, &mut b.calibration, &mut b.angle, &mut b.patch];
        for part in parts.into_iter().chain([&mut b.backlash]) {
            if let Some(v) = part.as_mut() {
                divide(v);
            }
        }
        if b.is_known() {
            b.drift = Some(k.residual);
            s.std = b.independent();
        } else {
            s.std = std::array::from_fn(|c| s.std[c].hypot(k.residual[c]));
        }
    }
    samples
}

impl super::RunStore {
    /// The drift correction of every sample, in `samples()` order (by plan index): what the
    /// samples were divided by and the residual it leaves (the budget's `drift` component).
    pub fn drift_corrections(&self) -> Result<Vec<Correction>, super::StoreError> {
        Ok(correct(&self.samples_raw()?, &self.sentinels()?))
    }
}

/// One sentinel as a ratio to the first usable one (what `drift.png` and the report show).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SentinelRatio {
    pub seq: u32,
    pub session: u32,
    pub rig_time_s: f64,
    /// S_k/S₀ per channel and its standard error r·√((σ_k/S_k)² + (σ₀/S₀)²) (0 for S₀ itself).
    pub ratio: [f64; 3],
    pub std: [f64; 3],
    /// False for a flagged sentinel, left out of the correction (its ratio is still shown).
    pub used: bool,
}

/// The series as ratios to its first usable sentinel; empty when none is usable.
pub fn ratios(series: &[Sentinel]) -> Vec<SentinelRatio> {
    let Some(first) = series.iter().find(|s| usable(s)) else { return Vec::new() };
    series
        .iter()
        .map(|s| {
            let mut ratio = [0.0; 3];
            let mut std = [0.0; 3];
            for c in 0..3 {
                ratio[c] = s.value[c] / first.value[c];
                if s.seq != first.seq {
                    let rel = |x: &Sentinel| x.std[c] / x.value[c];
                    std[c] = ratio[c].abs() * rel(s).hypot(rel(first));
                }
            }
            SentinelRatio {
                seq: s.seq,
                session: s.session,
                rig_time_s: s.rig_time_s,
                ratio,
                std,
                used: usable(s),
            }
        })
        .collect()
}

/// Whether a run's drift is corrected: its sentinels and the largest change of their ratio.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DriftStatus {
    /// Sentinels taken, and how many the correction uses.
    pub sentinels: usize,
    pub used: usize,
    /// The ratio farthest from 1 (signed change, e.g. −0.019 = −1.9 %) and its channel.
    pub largest_change: f64,
    pub channel: usize,
}

impl DriftStatus {
    /// The status of `series`.
    pub fn of(series: &[Sentinel]) -> Self {
        let mut out = DriftStatus { sentinels: series.len(), ..Default::default() };
        for r in ratios(series).iter().filter(|r| r.used) {
            out.used += 1;
            for c in 0..3 {
                if (r.ratio[c] - 1.0).abs() > out.largest_change.abs() {
                    out.largest_change = r.ratio[c] - 1.0;
                    out.channel = c;
                }
            }
        }
        out
    }

    /// True when the samples are corrected (two usable sentinels or more).
    pub fn corrected(&self) -> bool {
        self.used >= 2
    }
}

impl std::fmt::Display for DriftStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.corrected() {
            write!(
                f,
                "corrected by {} sentinels (largest ratio change {:+.2} % in {})",
                self.used,
                100.0 * self.largest_change,
                ["R", "G", "B"][self.channel]
            )?;
            if self.used < self.sentinels {
                write!(f, "; {} flagged sentinels left out", self.sentinels - self.used)?;
            }
            Ok(())
        } else if self.sentinels == 0 {
            f.write_str("uncorrected: the run has no sentinel poses ([capture] sentinel_every)")
        } else {
            write!(
                f,
                "uncorrected: {} sentinels, {} usable (two are needed)",
                self.sentinels, self.used
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use rand::{Rng, SeedableRng};

    const P: Pose = Pose { theta_i_deg: 40.0, phi_i_deg: 0.0, theta_o_deg: 20.0, phi_o_deg: 0.0 };

    fn sentinel(seq: u32, session: u32, t: f64, value: [f64; 3], std: [f64; 3]) -> Sentinel {
        Sentinel {
            seq,
            session,
            rig_time_s: t,
            after_poses: 0,
            nominal: P,
            measured: P,
            value,
            std,
            flags: 0,
        }
    }

    fn sample(t: f64, f: [f64; 3]) -> Sample {
        Sample {
            plan_index: 0,
            nominal: P,
            measured: P,
            brdf: f,
            std: [1e-3; 3],
            flags: 0,
            rig_time_s: t,
            budget: Default::default(),
        }
    }

    #[test]
    fn a_known_linear_drift_is_removed_exactly() {
        // Lamp L(t) = 1 + α t per channel; sentinel value S·L(t), samples f·L(t), noiseless.
        let alpha = [2e-2 / 3600.0, -1e-2 / 3600.0, 5e-3 / 3600.0];
        let lamp = |t: f64| [1.0 + alpha[0] * t, 1.0 + alpha[1] * t, 1.0 + alpha[2] * t];
        let series: Vec<Sentinel> = (0..6)
            .map(|k| {
                let t = 10.0 + 400.0 * k as f64 + 7.0 * (k * k) as f64; // uneven spacing
                let l = lamp(t);
                sentinel(k, 0, t, [0.2 * l[0], 0.1 * l[1], 0.05 * l[2]], [0.0; 3])
            })
            .collect();
        let truth = [0.3, 0.2, 0.1];
        let l0 = lamp(10.0);
        let samples: Vec<Sample> = [15.0, 333.3, 800.0, 1500.0, 2100.0]
            .iter()
            .map(|&t| {
                let l = lamp(t);
                sample(
                    t,
                    [truth[0] * l[0] / l0[0], truth[1] * l[1] / l0[1], truth[2] * l[2] / l0[2]],
                )
            })
            .collect();
        let corrected = apply(samples.clone(), &series);
        for (s, k) in corrected.iter().zip(correct(&samples, &series)) {
            for (c, t) in truth.iter().enumerate() {
                assert!((s.brdf[c] - t).abs() < 1e-14 * t, "{s:?}");
                assert!(k.residual[c] < 1e-14 * t, "a straight line, no noise: {k:?}");
            }
        }
    }

    #[test]
    fn without_usable_sentinels_nothing_changes() {
        let samples = vec![sample(5.0, [0.1, 0.2, 0.3])];
        assert_eq!(apply(samples.clone(), &[]), samples);
        assert_eq!(correct(&samples, &[]), vec![Correction::NONE]);
        let mut flagged = sentinel(0, 0, 1.0, [0.2; 3], [0.0; 3]);
        flagged.flags = crate::sample::flags::SATURATED;
        assert_eq!(apply(samples.clone(), &[flagged.clone()]), samples);
        let status = DriftStatus::of(&[flagged]);
        assert!(!status.corrected() && status.to_string().contains("0 usable"), "{status}");
        assert!(DriftStatus::of(&[]).to_string().contains("uncorrected"));
    }

    #[test]
    fn sessions_are_not_interpolated_across() {
        // Session 0 ends at ratio 1.02 (t = 100); session 1 starts at 0.95 (t = 200).
        let series = vec![
            sentinel(0, 0, 0.0, [1.0; 3], [0.0; 3]),
            sentinel(1, 0, 100.0, [1.02; 3], [0.0; 3]),
            sentinel(2, 1, 200.0, [0.95; 3], [0.0; 3]),
            sentinel(3, 1, 300.0, [0.95; 3], [0.0; 3]),
        ];
        let k = correct(&[sample(150.0, [1.0; 3]), sample(250.0, [1.0; 3])], &series);
        // Held at session 0's last ratio, extrapolating its slope into the residual.
        assert!((k[0].ratio[0] - 1.02).abs() < 1e-15);
        let slope = 0.02 / 100.0;
        assert!((k[0].residual[0] - (1.0 / 1.02) * slope * 50.0 / 1.02).abs() < 1e-12);
        assert!((k[1].ratio[1] - 0.95).abs() < 1e-15);
        let status = DriftStatus::of(&series);
        assert!((status.largest_change + 0.05).abs() < 1e-12 && status.corrected(), "{status:?}");
        assert!(status.to_string().contains("-5.00 %"), "{status}");
    }

    #[test]
    fn the_residual_covers_the_error_of_noisy_sentinels_on_a_random_walk() {
        // Truth: lamp = 1 + walk (0.3 %/√h), sentinels every 10 min with 0.1 % noise; the
        // corrected value's error over many runs, normalized by its residual, has spread ≈ 1
        // (conservative: ≤ 1.15) and stays within 3 for ≥ 99 %.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut normal = move || {
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        // σ_w in ratio per √s: 0.3 % per √h.
        let (sigma_w, noise) = (0.003 / 60.0, 1e-3);
        let (mut z2, mut n, mut within) = (0.0, 0usize, 0usize);
        for _ in 0..300 {
            let mut lamp = vec![1.0];
            for _ in 0..60 {
                let next = lamp[lamp.len() - 1] + sigma_w * 60f64.sqrt() * normal();
                lamp.push(next);
            }
            // lamp[j] at t = j·60 s; sentinels at every 10th point.
            let series: Vec<Sentinel> = (0..=6)
                .map(|k| {
                    let v = lamp[k * 10] * (1.0 + noise * normal());
                    sentinel(k as u32, 0, (k * 10) as f64 * 60.0, [v; 3], [noise * v; 3])
                })
                .collect();
            let samples: Vec<Sample> = (1..60)
                .filter(|j| j % 10 != 0)
                .map(|j| sample(j as f64 * 60.0, [lamp[j] / lamp[0]; 3]))
                .collect();
            for (s, k) in samples.iter().zip(correct(&samples, &series)) {
                let z = (s.brdf[0] / k.ratio[0] - 1.0) / k.residual[0];
                z2 += z * z;
                n += 1;
                within += usize::from(z.abs() <= 3.0);
            }
        }
        let spread = (z2 / n as f64).sqrt();
        let share = within as f64 / n as f64;
        eprintln!("walk + noise: spread {spread:.3}, within 3σ {:.2} %", 100.0 * share);
        assert!(spread <= 1.15 && spread > 0.5, "spread {spread}");
        assert!(share >= 0.99, "within 3σ {share}");
    }
}
