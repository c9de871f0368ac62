//! The study's ground truth side: which model family to fit for a truth material, the truth
//! copied at another roughness (the failure sweep), and each fitted parameter's error against
//! the truth's. Fitting is `fit`'s; the BRDF error on the validation set is `accuracy`'s.

use gonio_brdf::{Material, Normalization};

use crate::fit::{FitModel, ModelChoice};

/// The fit model of the truth's family: Lambert → lambert; dielectric Cook–Torrance → classic
/// or Walter as the truth is normalized (Walter with a Fresnel-weighted diffuse → its -fd form); a conductor → cook-torrance-conductor (or its Walter
/// form), which holds ks at 1.
pub fn model_for(truth: &Material) -> ModelChoice {
    ModelChoice::Fixed(match truth {
        Material::Lambert(_) => FitModel::Lambert,
        Material::CookTorrance(c) if c.normalization == Normalization::Walter => match c.diffuse {
            gonio_brdf::Diffuse::FresnelWeighted => FitModel::CookTorranceWalterFd,
            gonio_brdf::Diffuse::Lambert => FitModel::CookTorranceWalter,
        },
        Material::Conductor(c) if c.normalization == Normalization::Walter => {
            FitModel::CookTorranceConductorWalter
        }
        Material::Conductor(_) => FitModel::CookTorranceConductor,
        Material::CookTorrance(_) => FitModel::CookTorrance,
        Material::Sum(_) => FitModel::CookTorrance2,
        Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => FitModel::CookTorranceAniso,
    })
}

/// The truth with Beckmann m replaced by `roughness`; `None` for a model without roughness.
pub fn with_roughness(truth: &Material, roughness: f64) -> Option<Material> {
    let mut m = truth.clone();
    match &mut m {
        Material::Lambert(_) | Material::Sum(_) => return None,
        Material::CookTorranceAniso(_) | Material::ConductorAniso(_) => return None,
        Material::CookTorrance(c) => c.roughness = roughness,
        Material::Conductor(c) => c.roughness = roughness,
    }
    Some(m)
}

/// Relative error of each fitted parameter against the truth, |fit − truth| / truth; `None`
/// where the pair has no counterpart (e.g. ks of a Lambert fit).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParamErrors {
    /// Largest over the three channels.
    pub kd: Option<f64>,
    /// Largest over the channels, the fitted ks expressed in the truth's normalization
    /// (f_classic(ks) = f_walter(4 ks)).
    pub ks: Option<f64>,
    /// Beckmann m.
    pub m: Option<f64>,
    /// Index of refraction n.
    pub n: Option<f64>,
}

fn rel(fit: f64, truth: f64) -> Option<f64> {
    (truth != 0.0 && fit.is_finite()).then(|| ((fit - truth) / truth).abs())
}

fn rel3(fit: &[f64; 3], truth: &[f64; 3]) -> Option<f64> {
    (0..3).filter_map(|c| rel(fit[c], truth[c])).reduce(f64::max)
}

/// ks in the classic normalization (the Walter form with ks equals the classic one with ks/4).
fn ks_classic(ks: &[f64; 3], n: Normalization) -> [f64; 3] {
    match n {
        Normalization::Classic => *ks,
        Normalization::Walter => ks.map(|k| k / 4.0),
    }
}

/// Each fitted parameter's relative error against the truth's.
pub fn param_errors(fitted: &Material, truth: &Material) -> ParamErrors {
    use Material as M;
    match (fitted, truth) {
        (M::Lambert(f), M::Lambert(t)) => {
            ParamErrors { kd: rel3(&f.kd, &t.kd), ..Default::default() }
        }
        (M::Lambert(f), M::CookTorrance(t)) => {
            ParamErrors { kd: rel3(&f.kd, &t.kd), ..Default::default() }
        }
        (M::CookTorrance(f), M::Lambert(t)) => {
            ParamErrors { kd: rel3(&f.kd, &t.kd), ..Default::default() }
        }
        (M::CookTorrance(f), M::CookTorrance(t)) => {
            let fk = ks_classic(&f.ks, f.normalization);
            let tk = ks_classic(&t.ks, t.normalization);
            ParamErrors {
                kd: rel3(&f.kd, &t.kd),
                ks: rel3(&fk, &tk),
                m: rel(f.roughness, t.roughness),
                n: rel(f.ior, t.ior),
            }
        }
        (M::CookTorrance(f), M::Conductor(t)) => {
            ParamErrors { m: rel(f.roughness, t.roughness), ..Default::default() }
        }
        (M::Conductor(f), M::Conductor(t)) => ParamErrors {
            ks: rel3(&ks_classic(&f.ks, f.normalization), &ks_classic(&t.ks, t.normalization)),
            m: rel(f.roughness, t.roughness),
            ..Default::default()
        },
        (M::Conductor(f), M::CookTorrance(t)) => {
            ParamErrors { m: rel(f.roughness, t.roughness), ..Default::default() }
        }
        (M::Lambert(_), M::Conductor(_)) | (M::Conductor(_), M::Lambert(_)) => {
            ParamErrors::default()
        }
        // A sum of lobes has no one (ks, m) to compare.
        (M::Sum(_), _) | (_, M::Sum(_)) => ParamErrors::default(),
        // Anisotropic: no one m (the tradeoff study has no anisotropy sweep yet).
        (M::CookTorranceAniso(_) | M::ConductorAniso(_), _)
        | (_, M::CookTorranceAniso(_) | M::ConductorAniso(_)) => ParamErrors::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_material_has_no_parameter_error_against_itself() {
        let t = Material::preset("red-plastic").unwrap();
        let e = param_errors(&t, &t);
        assert_eq!(e, ParamErrors { kd: Some(0.0), ks: Some(0.0), m: Some(0.0), n: Some(0.0) });
    }

    #[test]
    fn errors_are_relative_and_ks_is_compared_in_one_normalization() {
        let t = Material::preset("red-plastic").unwrap(); // kd (0.5, 0.05, 0.04), ks 0.5, m 0.2
        let Material::CookTorrance(mut f) = t.clone() else { panic!() };
        f.kd[1] = 0.055; // +10 % in green
        f.roughness = 0.21; // +5 %
        f.ks = [2.0; 3]; // Walter 2.0 = classic 0.5
        f.normalization = Normalization::Walter;
        let e = param_errors(&Material::CookTorrance(f), &t);
        assert!((e.kd.unwrap() - 0.1).abs() < 1e-12, "{e:?}");
        assert!((e.m.unwrap() - 0.05).abs() < 1e-12, "{e:?}");
        assert!(e.ks.unwrap().abs() < 1e-12, "{e:?}");
        assert_eq!(e.n, Some(0.0));
    }

    #[test]
    fn roughness_copies_keep_everything_else() {
        let t = Material::preset("red-plastic").unwrap();
        let c = with_roughness(&t, 0.02).unwrap();
        let e = param_errors(&c, &t);
        assert!((e.m.unwrap() - 0.9).abs() < 1e-12);
        assert_eq!((e.kd, e.ks, e.n), (Some(0.0), Some(0.0), Some(0.0)));
        assert!(with_roughness(&Material::preset("grey-card").unwrap(), 0.1).is_none());
    }
}
