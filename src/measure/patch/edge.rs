//! The one-cell value where the patch's quadratic does not describe its pixels (a lobe's edge
//! sweeping across the patch at grazing angles near specular): the value at the centre by the
//! narrower surfaces centred on it ([`NARROW`], `cells::local`'s fits with the region as the
//! cell). Owns when the one-cell value falls back and its σ; the fits are `cells::local`'s.

use super::PatchFit;
use crate::measure::budget;
use crate::measure::cells::local::{Edge, Span, Surfaces, ORDER};
use crate::measure::cells::ChannelPixels;

/// The surfaces the one-cell value falls back to, each centred on the region and smaller than
/// it, of falling order (the scales the cells' own fall back to at 4 cells a side, and half the
/// region): the value is the surface's own at the centre, M(0, 0).
pub(in crate::measure) const NARROW: [(Edge, u32); 4] =
    [(Edge::Part(2), ORDER), (Edge::Part(4), ORDER), (Edge::Part(8), 2), (Edge::Pixels(2), 1)];

/// One channel's one-cell value by a narrow surface (DN/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::measure) struct Narrowed {
    /// The value at the region's centre, M(0, 0), and its standard deviation from sensor noise.
    pub rate: f64,
    pub std: f64,
    /// The surface as the budget reads it (`cells::local::Local::patch_fit`): no bias left, its
    /// change at one order lower as the patch part, its slope at the centre for the angle part.
    pub fit: PatchFit,
}

/// The one-cell value of `pixels` on a `roi` of (width, height) where its estimate (noise
/// `std`, patch fit `fit`: the quadratic's centre over the whole region) does not stand — the
/// quartic does not describe the pixels (`PatchFit::misfit`, which flagged the sample
/// PATCH_MODEL): of [`NARROW`], those that describe their pixels and give a positive value, the
/// one of least estimated error (`Surfaces::narrow`: its noise and its change at one order
/// lower, in quadrature), where that error is below the estimate's own (its noise and its bias
/// estimate — the quartic's |Δ| or the budget's patch part, the larger — in quadrature). A
/// narrow surface has fewer pixels: a patch flagged by a wrong noise model (correlated pixels,
/// a noiseless simulation) rather than its shape keeps its estimate. A patch the quartic
/// describes keeps its estimate even where its bias dominates (`budget::patch_dominated`, also
/// PATCH_MODEL): the fit's patch forward model (`fit::patch`) predicts that estimate, bias and
/// all (taking the narrow value there put a two-lobe fit's ks 16σ off).
///
/// Its σ: the surface's own noise at the centre, JᵀG⁻¹J with J = ∂M(0, 0)/∂θ (the region's
/// mean cancels: M(0, 0) is read off the surface), and the subtracted dark level's variance
/// beside it. `None` where the estimate stands, or no narrow surface does (the sample keeps its
/// estimate and its flag).
pub(in crate::measure) fn narrowed(
    pixels: &ChannelPixels,
    roi: (u32, u32),
    std: f64,
    fit: Option<&PatchFit>,
) -> Option<Narrowed> {
    let fit = fit?;
    if !fit.misfit {
        return None;
    }
    let (w, h) = roi;
    if pixels.rate.len() != (w as usize) * (h as usize) || pixels.rate.is_empty() {
        return None;
    }
    let surfaces = Surfaces::new(pixels, roi);
    let mean = pixels.mean();
    let span = Span { x: (0, w), y: (0, h) };
    let l = surfaces.narrow(span, mean, &NARROW)?;
    let narrow_std = l.correction_std.hypot(pixels.level_var.max(0.0).sqrt());
    // The estimate's own error: its noise and its bias as the quartic and the budget see it.
    let own = std.hypot(fit.bias.abs().max(budget::patch_part(fit)));
    if narrow_std.hypot(l.lower_order_change) >= own {
        return None;
    }
    Some(Narrowed {
        rate: mean + l.correction,
        std: narrow_std,
        fit: l.patch_fit(l.lower_order_change),
    })
}
