//! The Lambertian BSDF: `f_r = Kd / π` for every pair of directions on the same side of the
//! surface, sampled in proportion to `cosθ` (so the continuation weight `f_r cosθ / pdf` is
//! exactly `Kd`).

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};

#[derive(Clone, Debug, PartialEq)]
pub struct Diffuse {
    /// Reflectance, each channel in [0, 1].
    pub kd: Vec3A,
}

impl Diffuse {
    /// `Kd / π` toward the side of `wo` (local `z > 0`), zero through the surface.
    #[inline]
    pub fn f(&self, _wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wi.z > 0.0 {
            BsdfValue {
                colour: self.kd,
                scale: std::f32::consts::FRAC_1_PI,
            }
        } else {
            BsdfValue::ZERO
        }
    }

    /// A cosine-distributed direction: pdf `cosθ / π` per steradian, weight `Kd`.
    #[inline]
    pub fn sample(&self, _wo: Vec3A, _uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        let wi = cosine_hemisphere(u);
        Some(BsdfSample {
            wi,
            weight: self.kd,
            pdf: wi.z * std::f32::consts::FRAC_1_PI,
            delta: false,
        })
    }

    /// `cosθ / π` per steradian on the side of `wo`, zero through the surface.
    #[inline]
    pub fn pdf(&self, _wo: Vec3A, wi: Vec3A) -> f32 {
        if wi.z > 0.0 {
            wi.z * std::f32::consts::FRAC_1_PI
        } else {
            0.0
        }
    }
}

/// A local direction about +z with density `cosθ / π` per steradian, from `u` in [0,1)²
/// (Shirley–Chiu concentric disk, lifted to the hemisphere: Malley's method).
#[inline]
pub fn cosine_hemisphere(u: (f32, f32)) -> Vec3A {
    let (a, b) = (2.0 * u.0 - 1.0, 2.0 * u.1 - 1.0);
    let (r, phi) = if a == 0.0 && b == 0.0 {
        (0.0, 0.0)
    } else if a.abs() > b.abs() {
        (a, std::f32::consts::FRAC_PI_4 * (b / a))
    } else {
        (
            b,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a / b),
        )
    };
    let (sin_phi, cos_phi) = libm::sincosf(phi);
    let (x, y) = (r * cos_phi, r * sin_phi);
    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
    Vec3A::new(x, y, z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(m: usize) -> impl Iterator<Item = (f32, f32)> {
        (0..m * m).map(move |k| {
            (
                ((k / m) as f32 + 0.5) / m as f32,
                ((k % m) as f32 + 0.5) / m as f32,
            )
        })
    }

    #[test]
    fn cosine_samples_have_the_cosine_density() {
        // E[cosθ] under pdf cosθ/π is 2/3; the directions stay in the hemisphere.
        let m = 256;
        let mut sum = 0.0f64;
        for u in grid(m) {
            let w = cosine_hemisphere(u);
            assert!((w.length() - 1.0).abs() < 1e-5);
            assert!(w.z >= -1e-6);
            sum += w.z as f64;
        }
        let mean = sum / (m * m) as f64;
        assert!((mean - 2.0 / 3.0).abs() < 1e-3, "{mean}");
    }

    #[test]
    fn sample_f_and_pdf_agree_and_are_reciprocal() {
        let d = Diffuse {
            kd: Vec3A::new(0.8, 0.5, 0.2),
        };
        let wo = Vec3A::new(0.3, -0.2, 0.9).normalize();
        for u in grid(32) {
            let s = d.sample(wo, 0.5, u).unwrap();
            assert!((s.pdf - d.pdf(wo, s.wi)).abs() <= 1e-6);
            let f = d.f(wo, s.wi).value();
            let weight = f * s.wi.z / s.pdf;
            assert!((weight - s.weight).abs().max_element() < 1e-4 * s.weight.max_element());
            assert_eq!(d.f(wo, s.wi), d.f(s.wi, wo));
        }
        assert!(d.f(wo, -wo).is_black());
        assert_eq!(d.pdf(wo, -wo), 0.0);
    }
}
