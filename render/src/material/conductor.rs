//! A smooth conductor (a polished metal), as Mitsuba 3's `src/bsdfs/conductor.cpp`
//! (`SmoothConductor`): a Dirac reflection about the normal, weighted by the exact Fresnel
//! reflectance of the complex index of refraction `eta + i k` (per RGB channel) times the
//! specular reflectance `Ks`. It estimates `L(wo) = Ks F(cosθo) L(mirror(wo))`; `sample` returns
//! that direction with probability 1 (`delta`), `f` and `pdf` (of the non-Dirac part) are zero.
//! One-sided: the material returns a black BSDF on the back.

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::fresnel::{fresnel_conductor, mirror};

#[derive(Clone, Debug, PartialEq)]
pub struct Conductor {
    /// Real part of the complex index of refraction, per channel (relative to the outside).
    pub eta: Vec3A,
    /// Imaginary part (absorption), per channel.
    pub k: Vec3A,
    /// `specular_reflectance`.
    pub ks: Vec3A,
}

impl Conductor {
    /// Zero: the whole BSDF is a Dirac lobe.
    #[inline]
    pub fn f(&self, _wo: Vec3A, _wi: Vec3A) -> BsdfValue {
        BsdfValue::ZERO
    }

    /// Zero: there is no non-Dirac part.
    #[inline]
    pub fn pdf(&self, _wo: Vec3A, _wi: Vec3A) -> f32 {
        0.0
    }

    /// The mirror direction, probability 1, weight `Ks F(cosθo)` (the cosine and the Dirac's
    /// `1 / cosθ` cancel).
    #[inline]
    pub fn sample(&self, wo: Vec3A, _uc: f32, _u: (f32, f32)) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        Some(BsdfSample {
            wi: mirror(wo),
            weight: self.ks * fresnel_conductor(wo.z, self.eta, self.k),
            pdf: 1.0,
            delta: true,
        })
    }
}

#[cfg(test)]
// Mitsuba's vectors as it prints them.
#[allow(clippy::excessive_precision, clippy::approx_constant)]
mod tests {
    use super::*;
    use crate::material::vectors::close;

    fn sph(theta: f32, phi: f32) -> Vec3A {
        let (t, p) = (theta.to_radians(), phi.to_radians());
        Vec3A::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    }

    /// Mitsuba 3.9.1's RGB `Au` (research 34 §3a).
    pub const AU_ETA: Vec3A = Vec3A::new(0.143036, 0.375307, 1.442045);
    pub const AU_K: Vec3A = Vec3A::new(3.982997, 2.385556, 1.603359);

    #[test]
    fn the_default_conductor_is_a_perfect_mirror_white_furnace() {
        // Mitsuba's material "none": eta 0, k 1, Ks 1 reflects everything at every angle.
        let c = Conductor {
            eta: Vec3A::ZERO,
            k: Vec3A::ONE,
            ks: Vec3A::ONE,
        };
        for theta in [0.0f32, 30.0, 60.0, 85.0, 89.9] {
            let wo = sph(theta, 40.0);
            let s = c.sample(wo, 0.5, (0.5, 0.5)).unwrap();
            assert!(s.delta && s.pdf == 1.0);
            assert!(
                (s.weight - Vec3A::ONE).abs().max_element() < 1e-6,
                "{theta}"
            );
            assert!((s.wi - Vec3A::new(-wo.x, -wo.y, wo.z)).length() < 1e-7);
        }
        assert!(
            c.sample(Vec3A::new(0.5, 0.0, -0.866), 0.5, (0.5, 0.5))
                .is_none()
        );
        assert!(c.f(Vec3A::Z, Vec3A::Z).is_black() && c.pdf(Vec3A::Z, Vec3A::Z) == 0.0);
    }

    #[test]
    fn mitsuba_vectors() {
        // research 34 §3, conductor Au and eta/k rgb + specular_reflectance.
        let au = Conductor {
            eta: AU_ETA,
            k: AU_K,
            ks: Vec3A::ONE,
        };
        for (wo, weight) in [
            (Vec3A::Z, Vec3A::new(0.9666793, 0.8020099, 0.3241215)),
            (
                Vec3A::new(0.5, 0.0, 0.8660254),
                Vec3A::new(0.9664171, 0.8016297, 0.3261774),
            ),
            (
                Vec3A::new(0.8365163, 0.4829629, 0.258819),
                Vec3A::new(0.9592609, 0.8411434, 0.495785),
            ),
        ] {
            let s = au.sample(wo, 0.5, (0.5, 0.5)).unwrap();
            assert!(close(s.weight, weight, 1e-4), "{} vs {weight}", s.weight);
        }
        let c = Conductor {
            eta: Vec3A::new(0.2, 0.9, 1.1),
            k: Vec3A::new(3.9, 2.45, 2.14),
            ks: Vec3A::new(1.0, 0.8, 0.6),
        };
        let s = c
            .sample(Vec3A::new(5.302876e-17, 0.8660254, 0.5), 0.5, (0.5, 0.5))
            .unwrap();
        assert!(close(
            s.weight,
            Vec3A::new(0.9458826, 0.5052776, 0.3191623),
            1e-4
        ));
        assert!((s.wi - Vec3A::new(-5.302876e-17, -0.8660254, 0.5)).length() < 1e-6);
    }
}
