//! A thin dielectric slab (a window pane), as Mitsuba 3's `src/bsdfs/thindielectric.cpp`
//! (`ThinDielectric`): light is reflected with the slab's total reflectance
//! `R' = R + T² R / (1 − R²) = 2R / (1 + R)` (`R` the Fresnel reflectance of one face at
//! `|cosθo|`, the internal reflections summed), scaled by `Ks`, and the rest `1 − R'` passes
//! straight through (`wi = −wo`, no refraction offset, no `1/η²`: the slab's two faces undo
//! each other), scaled by `Tf`. Both are Dirac lobes: `sample` chooses reflection when
//! `uc ≤ R'` and returns the lobe's probability as its pdf and weight `Ks` or `Tf`; `f` and
//! `pdf` are zero. The same from both sides (Mitsuba uses `eta` whatever the side).

use glam::Vec3A;

use super::bsdf::{BsdfSample, BsdfValue};
use super::fresnel::{fresnel_dielectric, mirror};

#[derive(Clone, Debug, PartialEq)]
pub struct ThinDielectric {
    pub eta: f32,
    /// `specular_reflectance`.
    pub ks: Vec3A,
    /// `specular_transmittance`.
    pub tf: Vec3A,
}

impl ThinDielectric {
    #[inline]
    pub fn f(&self, _wo: Vec3A, _wi: Vec3A) -> BsdfValue {
        BsdfValue::ZERO
    }

    #[inline]
    pub fn pdf(&self, _wo: Vec3A, _wi: Vec3A) -> f32 {
        0.0
    }

    /// The slab's reflectance `R'` at `cos_o`.
    #[inline]
    pub fn reflectance(&self, cos_o: f32) -> f32 {
        let r = fresnel_dielectric(cos_o.abs(), self.eta).0;
        r * 2.0 / (1.0 + r)
    }

    #[inline]
    pub fn sample(&self, wo: Vec3A, uc: f32, _u: (f32, f32)) -> Option<BsdfSample> {
        let r = self.reflectance(wo.z);
        Some(if uc <= r {
            BsdfSample {
                wi: mirror(wo),
                weight: self.ks,
                pdf: r,
                delta: true,
            }
        } else {
            BsdfSample {
                wi: -wo,
                weight: self.tf,
                pdf: 1.0 - r,
                delta: true,
            }
        })
    }
}

#[cfg(test)]
// Mitsuba's vectors as it prints them.
#[allow(clippy::excessive_precision, clippy::approx_constant)]
mod tests {
    use super::*;

    #[test]
    fn mitsuba_vectors() {
        let pane = ThinDielectric {
            eta: 1.5046 / 1.000277,
            ks: Vec3A::ONE,
            tf: Vec3A::ONE,
        };
        // (wo, uc, wi, pdf); the back side (Mitsuba's wi.z < 0) mirrored: the same numbers.
        for (wo, uc, wi, pdf) in [
            (
                [0.5, 0.0, 0.8660254],
                0.01,
                [-0.5, 0.0, 0.8660254],
                0.08073905,
            ),
            (
                [0.5, 0.0, 0.8660254],
                0.5,
                [-0.5, 0.0, -0.8660254],
                0.919261,
            ),
            (
                [0.8365163, 0.4829629, 0.258819],
                0.1,
                [-0.8365163, -0.4829629, 0.258819],
                0.4049023,
            ),
        ] {
            let s = pane.sample(Vec3A::from(wo), uc, (0.5, 0.5)).unwrap();
            assert!(s.delta && (s.wi - Vec3A::from(wi)).length() < 1e-6);
            assert!((s.pdf - pdf).abs() < 1e-4 * pdf, "{} vs {pdf}", s.pdf);
            assert_eq!(s.weight, Vec3A::ONE);
        }
    }

    #[test]
    fn a_white_pane_conserves_energy_and_passes_light_straight() {
        // Ks = Tf = 1: every sample carries weight 1 (white furnace), and the share
        // transmitted is 1 − R' exactly (fixed 10⁴-point uc grid, tolerance 1e-3).
        let pane = ThinDielectric {
            eta: 1.5,
            ks: Vec3A::ONE,
            tf: Vec3A::ONE,
        };
        let wo = Vec3A::new(0.6, 0.0, 0.8);
        let n = 10_000;
        let through = (0..n)
            .filter(|k| {
                let s = pane
                    .sample(wo, (*k as f32 + 0.5) / n as f32, (0.5, 0.5))
                    .unwrap();
                assert_eq!(s.weight, Vec3A::ONE);
                s.wi == -wo
            })
            .count();
        let t = 1.0 - pane.reflectance(0.8);
        assert!((through as f32 / n as f32 - t).abs() < 1e-3);
        assert!(pane.f(wo, -wo).is_black() && pane.pdf(wo, -wo) == 0.0);
    }
}
