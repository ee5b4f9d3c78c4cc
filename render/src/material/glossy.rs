//! Diffuse plus glossy: `f_r = Kd / π + Ks · D G1 G1 / (4 cosθo cosθi)`, a Lambertian base and
//! a GGX lobe of roughness `α` (from `Ns`) without Fresnel (`Ks` is its reflectance at every
//! angle). With `Kd + Ks ≤ 1` it reflects at most what it receives. One lobe is chosen with
//! probability proportional to its reflectance, the direction sampled from it, and the weight
//! is the whole `f_r cosθ / pdf` with the mixture's pdf.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::diffuse::cosine_hemisphere;
use super::microfacet;

#[derive(Clone, Debug, PartialEq)]
pub struct Glossy {
    pub kd: Vec3A,
    pub ks: Vec3A,
    pub alpha: f32,
    /// The probability of sampling the glossy lobe.
    pub p_glossy: f32,
}

/// The probability of choosing the lobe of reflectance `b` over that of `a`.
#[inline]
pub fn lobe_probability(a: Vec3A, b: Vec3A) -> f32 {
    let (la, lb) = (a.x + a.y + a.z, b.x + b.y + b.z);
    if la + lb > 0.0 { lb / (la + lb) } else { 0.0 }
}

impl Glossy {
    pub fn new(kd: Vec3A, ks: Vec3A, alpha: f32) -> Glossy {
        Glossy {
            kd,
            ks,
            alpha,
            p_glossy: lobe_probability(kd, ks),
        }
    }

    #[inline]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return BsdfValue::ZERO;
        }
        BsdfValue {
            colour: self.kd * std::f32::consts::FRAC_1_PI
                + self.ks * microfacet::reflection(wo, wi, self.alpha),
            scale: 1.0,
        }
    }

    #[inline]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        (1.0 - self.p_glossy) * wi.z * std::f32::consts::FRAC_1_PI
            + self.p_glossy * microfacet::reflection_pdf(wo, wi, self.alpha)
    }

    #[inline]
    pub fn sample(&self, wo: Vec3A, uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        let wi = if uc < self.p_glossy {
            microfacet::sample_reflection(wo, self.alpha, u)?
        } else {
            cosine_hemisphere(u)
        };
        let pdf = self.pdf(wo, wi);
        if !(pdf > 0.0) {
            return None;
        }
        Some(BsdfSample {
            wi,
            weight: self.f(wo, wi).colour * (wi.z / pdf),
            pdf,
            delta: false,
        })
    }
}
