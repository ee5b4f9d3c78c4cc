//! A smooth dielectric interface (glass, water): Fresnel reflection and refraction, total
//! internal reflection. Both lobes are Dirac. `eta` is the relative index of refraction
//! `η_transmitted / η_incident` for the side `wo` is on. Transmitted radiance is scaled by
//! `1 / η²` (radiance, not importance, is transported), and by the filter `Tf` at each crossing.

use glam::Vec3A;

use super::bsdf::BsdfSample;

#[derive(Clone, Debug, PartialEq)]
pub struct Dielectric {
    pub eta: f32,
    pub tf: Vec3A,
}

/// The Fresnel reflectance of unpolarised light arriving at `cos_i` (≥ 0) on an interface of
/// relative index `eta`; 1 under total internal reflection.
#[inline]
pub fn fresnel(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let r_parallel = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perpendicular = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (r_parallel * r_parallel + r_perpendicular * r_perpendicular)
}

impl Dielectric {
    /// Reflect with probability `F`, refract otherwise (`uc` chooses).
    #[inline]
    pub fn sample(&self, wo: Vec3A, uc: f32, _u: (f32, f32)) -> Option<BsdfSample> {
        let cos_i = wo.z;
        let f = fresnel(cos_i, self.eta);
        if uc < f {
            return Some(BsdfSample {
                wi: Vec3A::new(-wo.x, -wo.y, wo.z),
                weight: Vec3A::ONE,
                pdf: f,
                delta: true,
            });
        }
        let sin2_t = (1.0 - cos_i * cos_i) / (self.eta * self.eta);
        let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
        let wi = Vec3A::new(-wo.x / self.eta, -wo.y / self.eta, -cos_t);
        Some(BsdfSample {
            wi,
            weight: self.tf / (self.eta * self.eta),
            pdf: 1.0 - f,
            delta: true,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresnel_at_normal_incidence_and_beyond_the_critical_angle() {
        // ((η − 1) / (η + 1))² at normal incidence.
        assert!((fresnel(1.0, 1.5) - 0.04).abs() < 1e-6);
        assert!((fresnel(1.0, 1.0 / 1.5) - 0.04).abs() < 1e-6);
        assert_eq!(fresnel(0.3, 1.0 / 1.5), 1.0, "total internal reflection");
        assert!((fresnel(0.0, 1.5) - 1.0).abs() < 1e-6, "grazing");
    }

    #[test]
    fn refraction_obeys_snell_and_round_trips() {
        let glass = Dielectric {
            eta: 1.5,
            tf: Vec3A::ONE,
        };
        let wo = Vec3A::new(0.6, 0.0, 0.8);
        let s = glass.sample(wo, 0.999, (0.5, 0.5)).unwrap();
        assert!(s.delta && s.wi.z < 0.0);
        // sinθt = sinθi / η.
        assert!((s.wi.x.hypot(s.wi.y) - 0.6 / 1.5).abs() < 1e-6);
        assert!((s.wi.length() - 1.0).abs() < 1e-6);
        assert!((s.weight.x - 1.0 / 2.25).abs() < 1e-6);
        // Out again through the same interface: back along the incoming direction.
        let inside = Dielectric {
            eta: 1.0 / 1.5,
            tf: Vec3A::ONE,
        };
        let back = inside
            .sample(Vec3A::new(-s.wi.x, -s.wi.y, -s.wi.z), 0.999, (0.5, 0.5))
            .unwrap();
        assert!((back.wi - Vec3A::new(-0.6, 0.0, -0.8)).length() < 1e-5);
        assert!(
            (back.weight.x * s.weight.x - 1.0).abs() < 1e-5,
            "1/η² then η²"
        );
    }
}
