//! A PNG preview of a film: each pixel's mean, clamped to [0, 1] and encoded as sRGB (the plain
//! display transform: no exposure change, no tone curve), written atomically. The EXR stays
//! the result; the preview is for looking.

use std::path::Path;

use image::ImageEncoder;

use crate::exr::{ExrError, write_atomically};
use crate::film::Film;

/// The sRGB encoding of a linear value in [0, 1] (IEC 61966-2-1), as an 8-bit code.
pub fn srgb8(linear: f64) -> u8 {
    let v = if linear.is_finite() {
        linear.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let encoded = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * libm::pow(v, 1.0 / 2.4) - 0.055
    };
    (encoded * 255.0).round() as u8
}

/// Write `film`'s means to `path` as an 8-bit sRGB PNG.
pub fn write_png(path: &Path, film: &Film) -> Result<(), ExrError> {
    let (w, h) = (film.width, film.height);
    let mut rgb = Vec::with_capacity(w as usize * h as usize * 3);
    for y in 0..h {
        for x in 0..w {
            rgb.extend(film.pixel(x, y).mean().map(srgb8));
        }
    }
    write_atomically(path, |out| {
        image::codecs::png::PngEncoder::new(out)
            .write_image(&rgb, w, h, image::ExtendedColorType::Rgb8)
            .map_err(std::io::Error::other)
    })
    .map_err(|source| ExrError::Io {
        path: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_codes_follow_the_standard_curve() {
        assert_eq!(srgb8(0.0), 0);
        assert_eq!(srgb8(1.0), 255);
        assert_eq!(srgb8(7.0), 255);
        assert_eq!(srgb8(-1.0), 0);
        assert_eq!(srgb8(f64::NAN), 0);
        // Middle grey (18 %) is code 118 in sRGB.
        assert_eq!(srgb8(0.18), 118);
    }
}
