//! Textures: images looked up at texture coordinates with bilinear filtering and wrap (or
//! clamp) addressing, and patterns computed from the coordinates (Mitsuba's `checkerboard`).
//! PNG and JPEG colour maps are sRGB-encoded and decoded to linear on lookup, data maps
//! (`map_d`, Mitsuba's `raw`) read as they are, their texels kept 8-bit (4 bytes each) in
//! memory; OpenEXR and Radiance `.hdr` images are linear and kept as floats.

use std::sync::LazyLock;

use glam::{Vec3A, Vec4};
use tessera_scene::TextureRef;

/// sRGB-encoded byte → linear value (IEC 61966-2-1).
static SRGB_TO_LINEAR: LazyLock<[f32; 256]> = LazyLock::new(|| {
    let mut t = [0.0f32; 256];
    for (i, v) in t.iter_mut().enumerate() {
        let c = i as f64 / 255.0;
        *v = if c <= 0.04045 {
            c / 12.92
        } else {
            libm::pow((c + 0.055) / 1.055, 2.4)
        } as f32;
    }
    t
});

/// A texture's values.
enum Texels {
    /// 8-bit RGBA, row-major from the image's top row.
    Bytes(Vec<[u8; 4]>),
    /// Linear RGB, row-major from the top row.
    Floats(Vec<[f32; 3]>),
    /// Two colours in a checkerboard of 2 × 2 squares per unit square.
    Checkerboard { color0: Vec3A, color1: Vec3A },
}

pub struct Texture {
    width: u32,
    height: u32,
    texels: Texels,
    /// The image had an alpha channel (a `map_d` then reads alpha; without one, luminance).
    has_alpha: bool,
    srgb: bool,
    scale: [f32; 2],
    offset: [f32; 2],
    clamp: bool,
}

impl Texture {
    /// Decode an image file's bytes for the texture map `r`.
    pub fn decode(bytes: &[u8], r: &TextureRef) -> Result<Texture, String> {
        if let Some(tessera_scene::Pattern::Checkerboard { color0, color1 }) = r.pattern {
            return Ok(Texture {
                width: 1,
                height: 1,
                texels: Texels::Checkerboard { color0, color1 },
                has_alpha: false,
                srgb: false,
                scale: r.scale,
                offset: r.offset,
                clamp: r.clamp,
            });
        }
        if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) || bytes.starts_with(b"#?") {
            let map = crate::radiance_map::decode(bytes, tessera_scene::MAX_TEXTURE_SIDE as usize)?;
            return Ok(Texture {
                width: map.width as u32,
                height: map.height as u32,
                texels: Texels::Floats(map.texels),
                has_alpha: false,
                srgb: false,
                scale: r.scale,
                offset: r.offset,
                clamp: r.clamp,
            });
        }
        let image = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())?
            .decode()
            .map_err(|e| e.to_string())?;
        let has_alpha = image.color().has_alpha();
        let rgba = image.into_rgba8();
        let (width, height) = rgba.dimensions();
        let texels = Texels::Bytes(rgba.pixels().map(|p| p.0).collect());
        Ok(Texture {
            width,
            height,
            texels,
            has_alpha,
            srgb: r.srgb,
            scale: r.scale,
            offset: r.offset,
            clamp: r.clamp,
        })
    }

    /// A texture from texels (row-major from the top), for tests.
    pub fn from_texels(width: u32, height: u32, texels: Vec<[u8; 4]>, srgb: bool) -> Texture {
        assert_eq!(texels.len(), (width * height) as usize);
        Texture {
            width,
            height,
            texels: Texels::Bytes(texels),
            has_alpha: true,
            srgb,
            scale: [1.0, 1.0],
            offset: [0.0, 0.0],
            clamp: false,
        }
    }

    #[inline]
    fn texel(&self, x: i64, y: i64) -> Vec4 {
        let (w, h) = (self.width as i64, self.height as i64);
        let (x, y) = if self.clamp {
            (x.clamp(0, w - 1), y.clamp(0, h - 1))
        } else {
            (x.rem_euclid(w), y.rem_euclid(h))
        };
        let i = (y * w + x) as usize;
        let t = match &self.texels {
            Texels::Bytes(t) => t[i],
            Texels::Floats(f) => return Vec4::new(f[i][0], f[i][1], f[i][2], 1.0),
            Texels::Checkerboard { .. } => unreachable!("a pattern has no texels"),
        };
        if self.srgb {
            let lut = &*SRGB_TO_LINEAR;
            Vec4::new(
                lut[t[0] as usize],
                lut[t[1] as usize],
                lut[t[2] as usize],
                t[3] as f32 / 255.0,
            )
        } else {
            Vec4::new(t[0] as f32, t[1] as f32, t[2] as f32, t[3] as f32) / 255.0
        }
    }

    /// The bilinearly filtered value at `uv` (v up: v = 0 is the image's bottom row), linear.
    pub fn lookup(&self, uv: [f32; 2]) -> Vec4 {
        let u = uv[0] * self.scale[0] + self.offset[0];
        let v = uv[1] * self.scale[1] + self.offset[1];
        if let Texels::Checkerboard { color0, color1 } = self.texels {
            // Mitsuba's `checkerboard` in its coordinates (v flipped).
            let (mu, mv) = (u - u.floor() > 0.5, (1.0 - v) - (1.0 - v).floor() > 0.5);
            let c = if mu == mv { color0 } else { color1 };
            return c.extend(1.0);
        }
        let (u, v) = if self.clamp {
            (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0))
        } else {
            (u, v)
        };
        // Texel centres sit at (i + ½) / size.
        let x = u as f64 * self.width as f64 - 0.5;
        let y = (1.0 - v as f64) * self.height as f64 - 0.5;
        if !(x.is_finite() && y.is_finite()) {
            return self.texel(0, 0);
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        // Far outside [0, 1] the wrap keeps only the fraction that matters.
        let (x0, y0) = (
            (x0 % (self.width as f64 * 1024.0)) as i64,
            (y0 % (self.height as f64 * 1024.0)) as i64,
        );
        let a = self.texel(x0, y0).lerp(self.texel(x0 + 1, y0), fx);
        let b = self.texel(x0, y0 + 1).lerp(self.texel(x0 + 1, y0 + 1), fx);
        a.lerp(b, fy)
    }

    /// The colour at `uv`.
    #[inline]
    pub fn rgb(&self, uv: [f32; 2]) -> Vec3A {
        Vec3A::from(self.lookup(uv).truncate())
    }

    /// The opacity at `uv`: the alpha channel, or with none the mean of the channels.
    #[inline]
    pub fn opacity(&self, uv: [f32; 2]) -> f32 {
        let t = self.lookup(uv);
        if self.has_alpha {
            t.w
        } else {
            (t.x + t.y + t.z) / 3.0
        }
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups_decode_srgb_filter_bilinearly_and_wrap() {
        // 2x1: black on the left, white on the right.
        let t = Texture::from_texels(2, 1, vec![[0, 0, 0, 255], [255, 255, 255, 0]], true);
        assert_eq!(t.rgb([0.25, 0.5]), Vec3A::ZERO);
        assert_eq!(t.rgb([0.75, 0.5]), Vec3A::ONE);
        // Half way between the texel centres, and the wrap around the edge.
        assert!((t.rgb([0.5, 0.5]).x - 0.5).abs() < 1e-6);
        assert!((t.rgb([1.0, 0.5]).x - 0.5).abs() < 1e-6);
        assert_eq!(t.rgb([1.25, 7.0]), Vec3A::ZERO, "tiling outside [0, 1]");
        assert_eq!(t.rgb([-0.25, 0.0]), Vec3A::ONE);
        assert!((t.opacity([0.75, 0.5])).abs() < 1e-6);
        // sRGB 128 is linear 0.2158.
        let g = Texture::from_texels(1, 1, vec![[128, 128, 128, 255]], true);
        assert!((g.rgb([0.3, 0.3]).x - 0.21586).abs() < 1e-4);
        let data = Texture::from_texels(1, 1, vec![[128, 128, 128, 255]], false);
        assert!((data.rgb([0.3, 0.3]).x - 128.0 / 255.0).abs() < 1e-6);
        // Mitsuba's checkerboard: colour 0 on [0, ½)² and [½, 1)² of its (u, 1 − v).
        let r = TextureRef {
            file: String::new(),
            line: 1,
            srgb: false,
            scale: [1.0, 1.0],
            offset: [0.0, 0.0],
            clamp: false,
            ignored_options: Vec::new(),
            pattern: Some(tessera_scene::Pattern::Checkerboard {
                color0: Vec3A::splat(0.4),
                color1: Vec3A::splat(0.2),
            }),
        };
        let c = Texture::decode(&[], &r).unwrap();
        assert_eq!(c.rgb([0.1, 0.9]), Vec3A::splat(0.4), "Mitsuba (0.1, 0.1)");
        assert_eq!(c.rgb([0.6, 0.9]), Vec3A::splat(0.2), "Mitsuba (0.6, 0.1)");
        assert_eq!(c.rgb([0.1, 0.4]), Vec3A::splat(0.2), "Mitsuba (0.1, 0.6)");
        assert_eq!(c.rgb([0.6, 0.4]), Vec3A::splat(0.4), "Mitsuba (0.6, 0.6)");
        assert_eq!(c.rgb([1.1, 0.9]), Vec3A::splat(0.4), "Mitsuba (1.1, 0.1)");
        // v = 0 is the bottom row.
        let rows = Texture::from_texels(1, 2, vec![[255, 0, 0, 255], [0, 0, 255, 255]], false);
        assert_eq!(rows.rgb([0.5, 0.25]), Vec3A::new(0.0, 0.0, 1.0));
        assert_eq!(rows.rgb([0.5, 0.75]), Vec3A::new(1.0, 0.0, 0.0));
    }
}
