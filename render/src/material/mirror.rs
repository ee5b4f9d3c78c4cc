//! Diffuse plus a perfect mirror: `f_r = Kd / π` plus `Ks` times a Dirac reflection. The
//! mirror is chosen with probability proportional to its reflectance; its sample carries the
//! weight `Ks / P` and cannot be found by sampling an emitter.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::diffuse::cosine_hemisphere;
use super::glossy::lobe_probability;

#[derive(Clone, Debug, PartialEq)]
pub struct Mirror {
    pub kd: Vec3A,
    pub ks: Vec3A,
    /// The probability of sampling the mirror.
    pub p_mirror: f32,
}

impl Mirror {
    pub fn new(kd: Vec3A, ks: Vec3A) -> Mirror {
        Mirror {
            kd,
            ks,
            p_mirror: lobe_probability(kd, ks),
        }
    }

    /// The part of `f_r` that is not Dirac: `Kd / π` above the surface.
    #[inline]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        if wo.z <= 0.0 || wi.z <= 0.0 || self.p_mirror >= 1.0 {
            return BsdfValue::ZERO;
        }
        BsdfValue {
            colour: self.kd,
            scale: std::f32::consts::FRAC_1_PI,
        }
    }

    #[inline]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        (1.0 - self.p_mirror) * wi.z * std::f32::consts::FRAC_1_PI
    }

    #[inline]
    pub fn sample(&self, wo: Vec3A, uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        if uc < self.p_mirror {
            return Some(BsdfSample {
                wi: Vec3A::new(-wo.x, -wo.y, wo.z),
                weight: self.ks / self.p_mirror,
                pdf: self.p_mirror,
                delta: true,
            });
        }
        let wi = cosine_hemisphere(u);
        Some(BsdfSample {
            wi,
            weight: self.kd / (1.0 - self.p_mirror),
            pdf: self.pdf(wo, wi),
            delta: false,
        })
    }

    /// Whether it has a part that emitter sampling can find.
    pub fn has_smooth(&self) -> bool {
        self.p_mirror < 1.0
    }
}
