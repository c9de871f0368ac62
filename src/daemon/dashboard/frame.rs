//! The last camera frame's region of interest as a small PNG for the page
//! (`GET /v1/frame.png`): linear DN scaled to 8 bits for display (brightest → 255), pixels the
//! measurement calls saturated (a channel at `BracketPolicy::saturation_fraction` of `max_dn`
//! or more) painted magenta, shrunk to at most [`MAX_SIDE`] pixels. Owns the display mapping
//! only; frames are the camera's, the saturation rule `measure`'s.

use std::io::Cursor;

use axum::extract::State;
use axum::http::{header, HeaderName, StatusCode};
use axum::response::{IntoResponse, Response};
use image::{Rgb, RgbImage};

use super::Dash;
use crate::camera::Frame;
use crate::daemon::api::ApiError;
use crate::measure::BracketPolicy;

/// Longest side of the picture, pixels.
pub const MAX_SIDE: u32 = 256;
/// The colour of saturated pixels.
pub const SATURATED: Rgb<u8> = Rgb([255, 0, 255]);

/// The display picture of `frame` and how many of its pixels are saturated.
pub fn picture(frame: &Frame, max_dn: u16) -> (RgbImage, usize) {
    let sat_dn = BracketPolicy::default().saturation_fraction * f64::from(max_dn);
    let (w, h) = frame.dimensions();
    let step = w.max(h).div_ceil(MAX_SIDE).max(1);
    let (pw, ph) = (w.div_ceil(step), h.div_ceil(step));
    // Linear, the brightest pixel at 255 (a dim region of interest stays visible).
    let brightest = frame.as_raw().iter().copied().max().unwrap_or(0).max(1);
    let scale = 255.0 / f64::from(brightest);
    let saturated = frame.pixels().filter(|p| p.0.iter().any(|&v| f64::from(v) >= sat_dn)).count();
    let img = RgbImage::from_fn(pw, ph, |x, y| {
        let p = frame.get_pixel((x * step).min(w - 1), (y * step).min(h - 1));
        if p.0.iter().any(|&v| f64::from(v) >= sat_dn) {
            return SATURATED;
        }
        Rgb(p.0.map(|v| (f64::from(v) * scale).round().clamp(0.0, 255.0) as u8))
    });
    (img, saturated)
}

/// `GET /v1/frame.png`: 404 until the camera has taken a frame.
pub async fn frame_png(State(d): State<Dash>) -> Result<Response, ApiError> {
    let Some(taken) = d.app.backend.last_frame() else {
        return Err(ApiError::new(StatusCode::NOT_FOUND, "the camera has taken no frame yet"));
    };
    let (img, saturated) = picture(&taken.frame, taken.max_dn);
    let mut png = Vec::new();
    img.write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    let headers: [(HeaderName, String); 3] = [
        (header::CONTENT_TYPE, "image/png".into()),
        (HeaderName::from_static("x-frame-number"), taken.number.to_string()),
        (HeaderName::from_static("x-saturated-pixels"), saturated.to_string()),
    ];
    Ok((headers, png).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturated_pixels_are_magenta_and_the_rest_scale_linearly() {
        let max = 4000u16;
        let mut f = Frame::from_pixel(600, 300, image::Rgb([1000, 2000, 0]));
        // A saturated block (one channel at the full scale) at the top left.
        for y in 0..10 {
            for x in 0..10 {
                f.put_pixel(x, y, image::Rgb([max, 0, 0]));
            }
        }
        let (img, saturated) = picture(&f, max);
        assert_eq!(saturated, 100);
        assert!(img.width() <= MAX_SIDE && img.height() <= MAX_SIDE, "{:?}", img.dimensions());
        assert_eq!(img.dimensions(), (200, 100), "600×300 shrunk by 3");
        assert_eq!(*img.get_pixel(0, 0), SATURATED);
        // 1000 and 2000 DN of the brightest 4000 are a quarter and a half of 255.
        assert_eq!(img.get_pixel(100, 50).0, [64, 128, 0]);
        // Without the saturated block the brightest value (2000 DN) is 255.
        let dim = Frame::from_pixel(40, 20, image::Rgb([1000, 2000, 0]));
        let (img, saturated) = picture(&dim, max);
        assert_eq!((saturated, img.dimensions()), (0, (40, 20)));
        assert_eq!(img.get_pixel(3, 3).0, [128, 255, 0]);
    }
}
