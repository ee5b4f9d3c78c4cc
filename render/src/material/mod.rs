//! Materials: what a surface does to light. A [`Material`] gives, at a surface point, a
//! [`Bsdf`] (the reflectance `f_r`, its textures looked up there), an emitted radiance and an
//! opacity. Every BSDF answers three questions in a local shading frame (z along the shading
//! normal, turned to the side of `wo`, so `wo.z ≥ 0`; see [`Frame`]):
//! - [`Bsdf::f`]: `f_r(wo, wi)` (its Dirac lobes excepted);
//! - [`Bsdf::sample`]: a direction `wi` with its density per steradian (or, for a Dirac lobe,
//!   its probability) and the continuation weight `f_r |cosθ| / pdf`;
//! - [`Bsdf::pdf`]: the density per steradian with which `sample` returns `wi`.
//!
//! A model lives in a module of its own (`diffuse.rs`, `glossy.rs`, `mirror.rs`,
//! `dielectric.rs`, and Mitsuba 3's models: `conductor.rs`, `rough_conductor.rs`, `plastic.rs`,
//! `rough_plastic.rs`, `rough_dielectric.rs`, `thin_dielectric.rs`); [`Bsdf`] is the one place
//! that dispatches among them.
//!
//! Mitsuba's `eval` returns `f_r cosθ` and names the directions the other way round (its `wi`
//! is our `wo`, towards the camera); the models here return `f_r` alone.

mod bsdf;
mod conductor;
mod dielectric;
mod diffuse;
pub mod fresnel;
mod glossy;
pub mod microfacet;
mod mirror;
mod plastic;
mod rough_conductor;
mod rough_dielectric;
mod rough_plastic;
mod thin_dielectric;
#[cfg(test)]
mod vectors;

use glam::Vec3A;
use tessera_scene::{MaterialDesc, SurfaceModel};

pub use bsdf::{BsdfSample, BsdfValue, Frame, orthonormal_basis};
pub use conductor::Conductor;
pub use dielectric::{Dielectric, fresnel};
pub use diffuse::{Diffuse, cosine_hemisphere};
pub use glossy::Glossy;
pub use microfacet::Microfacet;
pub use mirror::Mirror;
pub use plastic::Plastic;
pub use rough_conductor::RoughConductor;
pub use rough_dielectric::RoughDielectric;
pub use rough_plastic::{RoughPlastic, RoughPlasticTable};
pub use thin_dielectric::ThinDielectric;

use crate::texture::Texture;

/// The reflectance models tessera renders, at one surface point (borrowing its material's
/// precomputed tables).
#[derive(Clone, Debug, PartialEq)]
pub enum Bsdf<'a> {
    /// Lambertian reflection, `f_r = Kd / π` (two-sided).
    Diffuse(Diffuse),
    /// Lambertian plus a GGX lobe.
    Glossy(Glossy),
    /// Lambertian plus a perfect mirror.
    Mirror(Mirror),
    /// A smooth dielectric interface.
    Dielectric(Dielectric),
    /// A smooth conductor: a Dirac reflection of Fresnel reflectance `F(eta + i k)` (Mitsuba's
    /// `conductor`).
    Conductor(Conductor),
    /// A microfacet conductor (Mitsuba's `roughconductor`).
    RoughConductor(RoughConductor),
    /// A diffuse base under a smooth dielectric coating (Mitsuba's `plastic`).
    Plastic(Plastic),
    /// A diffuse base under a rough coating (Mitsuba's `roughplastic`).
    RoughPlastic(RoughPlastic<'a>),
    /// Microfacet reflection and refraction (Mitsuba's `roughdielectric`).
    RoughDielectric(RoughDielectric),
    /// A thin slab: Dirac reflection and straight-through transmission (Mitsuba's
    /// `thindielectric`).
    ThinDielectric(ThinDielectric),
}

// The dispatch (`f`, `sample`, `pdf`) is always inlined into the path loop, and the heavier
// models (the rough ones, plastic) keep theirs out of line: the loop of a scene of simple
// materials stays small enough to be compiled as one function, with nothing of the models it
// does not use. (As models were added, the dispatch had stopped being inlined: the Cornell
// box's Sobol samples/s was 10 % lower.)
impl Bsdf<'_> {
    /// `f_r(wo, wi)` for local directions (`wo.z ≥ 0`), Dirac lobes excepted.
    #[inline(always)]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        match self {
            Bsdf::Diffuse(d) => d.f(wo, wi),
            Bsdf::Glossy(g) => g.f(wo, wi),
            Bsdf::Mirror(m) => m.f(wo, wi),
            Bsdf::Dielectric(_) => BsdfValue::ZERO,
            Bsdf::Conductor(c) => c.f(wo, wi),
            Bsdf::RoughConductor(c) => c.f(wo, wi),
            Bsdf::Plastic(p) => p.f(wo, wi),
            Bsdf::RoughPlastic(p) => p.f(wo, wi),
            Bsdf::RoughDielectric(d) => d.f(wo, wi),
            Bsdf::ThinDielectric(d) => d.f(wo, wi),
        }
    }

    /// A direction `wi` for local `wo` from `uc` in [0, 1) (which lobe) and `u` in [0, 1)²
    /// (where in it), or `None` if the sample is lost (its weight would be zero).
    #[cfg_attr(not(feature = "profile-split"), inline(always))]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn sample(&self, wo: Vec3A, uc: f32, u: (f32, f32)) -> Option<BsdfSample> {
        match self {
            Bsdf::Diffuse(d) => d.sample(wo, uc, u),
            Bsdf::Glossy(g) => g.sample(wo, uc, u),
            Bsdf::Mirror(m) => m.sample(wo, uc, u),
            Bsdf::Dielectric(d) => d.sample(wo, uc, u),
            Bsdf::Conductor(c) => c.sample(wo, uc, u),
            Bsdf::RoughConductor(c) => c.sample(wo, uc, u),
            Bsdf::Plastic(p) => p.sample(wo, uc, u),
            Bsdf::RoughPlastic(p) => p.sample(wo, uc, u),
            Bsdf::RoughDielectric(d) => d.sample(wo, uc, u),
            Bsdf::ThinDielectric(d) => d.sample(wo, uc, u),
        }
    }

    /// The density per steradian with which [`sample`](Self::sample) returns `wi` for `wo`
    /// through its non-Dirac lobes.
    #[inline(always)]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        match self {
            Bsdf::Diffuse(d) => d.pdf(wo, wi),
            Bsdf::Glossy(g) => g.pdf(wo, wi),
            Bsdf::Mirror(m) => m.pdf(wo, wi),
            Bsdf::Dielectric(_) => 0.0,
            Bsdf::Conductor(c) => c.pdf(wo, wi),
            Bsdf::RoughConductor(c) => c.pdf(wo, wi),
            Bsdf::Plastic(p) => p.pdf(wo, wi),
            Bsdf::RoughPlastic(p) => p.pdf(wo, wi),
            Bsdf::RoughDielectric(d) => d.pdf(wo, wi),
            Bsdf::ThinDielectric(d) => d.pdf(wo, wi),
        }
    }

    /// Whether [`sample`](Self::sample) reads its one-dimensional number `uc` (to choose a
    /// lobe, or reflection against refraction). A Lambertian BSDF has one lobe and does not.
    #[inline]
    pub fn chooses_a_lobe(&self) -> bool {
        !matches!(
            self,
            Bsdf::Diffuse(_) | Bsdf::Conductor(_) | Bsdf::RoughConductor(_)
        )
    }

    /// Whether the BSDF reflects no light at all (a path ends there).
    #[inline]
    pub fn is_black(&self) -> bool {
        match self {
            Bsdf::Diffuse(d) => d.kd.max_element() <= 0.0,
            Bsdf::Glossy(g) => g.kd.max_element() <= 0.0 && g.ks.max_element() <= 0.0,
            Bsdf::Mirror(m) => m.kd.max_element() <= 0.0 && m.ks.max_element() <= 0.0,
            Bsdf::Dielectric(_) => false,
            Bsdf::Conductor(c) => c.ks.max_element() <= 0.0,
            Bsdf::RoughConductor(c) => c.ks.max_element() <= 0.0,
            Bsdf::Plastic(p) => p.diffuse.max_element() <= 0.0 && p.ks.max_element() <= 0.0,
            Bsdf::RoughPlastic(p) => p.diffuse.max_element() <= 0.0 && p.ks.max_element() <= 0.0,
            Bsdf::RoughDielectric(d) => d.ks.max_element() <= 0.0 && d.tf.max_element() <= 0.0,
            Bsdf::ThinDielectric(d) => d.ks.max_element() <= 0.0 && d.tf.max_element() <= 0.0,
        }
    }

    /// Whether it has a part that is not Dirac, which sampling an emitter can find.
    #[inline]
    pub fn has_smooth(&self) -> bool {
        match self {
            Bsdf::Diffuse(_)
            | Bsdf::Glossy(_)
            | Bsdf::RoughConductor(_)
            | Bsdf::Plastic(_)
            | Bsdf::RoughPlastic(_)
            | Bsdf::RoughDielectric(_) => true,
            Bsdf::Mirror(m) => m.has_smooth(),
            Bsdf::Dielectric(_) | Bsdf::Conductor(_) | Bsdf::ThinDielectric(_) => false,
        }
    }
}

/// A colour parameter: a constant, or a texture's colour at the point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Param {
    Constant(Vec3A),
    /// An index into the scene's textures.
    Texture(u32),
}

impl Param {
    #[inline]
    fn at(self, textures: &[Texture], uv: Option<[f32; 2]>) -> Vec3A {
        match (self, uv) {
            (Param::Constant(c), _) => c,
            (Param::Texture(t), Some(uv)) => textures[t as usize].rgb(uv),
            // A face with no texture coordinates sees the texture's corner.
            (Param::Texture(t), None) => textures[t as usize].rgb([0.0, 0.0]),
        }
    }
}

/// How a material reflects, with its parameters (constants or textures).
#[derive(Clone, Debug, PartialEq)]
pub enum Surface {
    Diffuse {
        kd: Param,
    },
    Glossy {
        kd: Param,
        ks: Param,
        alpha: f32,
    },
    Mirror {
        kd: Param,
        ks: Param,
    },
    Dielectric {
        eta: f32,
        tf: Vec3A,
    },
    /// Mitsuba's `conductor` (`distribution: None`) or `roughconductor`.
    Conductor {
        eta: Vec3A,
        k: Vec3A,
        ks: Param,
        distribution: Option<Microfacet>,
    },
    /// Mitsuba's `plastic` (`rough: None`) or `roughplastic` (its distribution and its
    /// tables, computed once when the material is built).
    Plastic {
        kd: Param,
        ks: Param,
        eta: f32,
        nonlinear: bool,
        rough: Option<(Microfacet, Box<RoughPlasticTable>)>,
    },
    /// Mitsuba's `roughdielectric` (`eta` inside the front face).
    RoughDielectric {
        eta: f32,
        ks: Param,
        tf: Vec3A,
        distribution: Microfacet,
    },
    /// Mitsuba's `thindielectric`.
    ThinDielectric {
        eta: f32,
        ks: Param,
        tf: Vec3A,
    },
}

/// A surface's material: how it reflects, what it emits, how opaque it is.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub surface: Surface,
    /// Whether the back side reflects as the front does. A one-sided material (Mitsuba's
    /// BSDFs without `twosided`) gives a black BSDF on the back; the dielectric models are
    /// two-sided whatever this says.
    pub two_sided: bool,
    /// Emitted radiance `Le`, uniform and one-sided (the side of the counter-clockwise
    /// geometric normal).
    pub emission: Vec3A,
    /// The chance that a ray meeting it stops there, and the texture that multiplies it
    /// (`None` for an opaque material).
    pub cutout: Option<(f32, Option<u32>)>,
}

impl Material {
    /// The material a description asks for; `texture` turns a texture reference into an
    /// index into the scene's textures.
    pub fn from_desc(
        d: &MaterialDesc,
        texture: &mut dyn FnMut(&tessera_scene::TextureRef) -> u32,
    ) -> Material {
        let mut param = |c: Vec3A, map: &Option<tessera_scene::TextureRef>| match map {
            Some(t) => Param::Texture(texture(t)),
            None => Param::Constant(c),
        };
        let surface = match d.model {
            SurfaceModel::Diffuse => Surface::Diffuse {
                kd: param(d.kd, &d.map_kd),
            },
            SurfaceModel::Glossy { alpha } => Surface::Glossy {
                kd: param(d.kd, &d.map_kd),
                ks: param(d.ks, &d.map_ks),
                alpha,
            },
            SurfaceModel::Mirror => Surface::Mirror {
                kd: param(d.kd, &d.map_kd),
                ks: param(d.ks, &d.map_ks),
            },
            SurfaceModel::Dielectric { eta } => Surface::Dielectric { eta, tf: d.tf },
            SurfaceModel::Conductor { eta, k, roughness } => Surface::Conductor {
                eta,
                k,
                ks: param(d.ks, &d.map_ks),
                distribution: roughness.map(Microfacet::new),
            },
            SurfaceModel::Plastic {
                eta,
                nonlinear,
                roughness,
            } => Surface::Plastic {
                kd: param(d.kd, &d.map_kd),
                ks: param(d.ks, &d.map_ks),
                eta,
                nonlinear,
                rough: roughness.map(|r| {
                    let distribution = Microfacet::new(r);
                    // Mitsuba's roughplastic is isotropic; an anisotropic coating's tables use
                    // the geometric mean of its roughnesses.
                    let alpha = (distribution.alpha_u * distribution.alpha_v).sqrt();
                    let iso = Microfacet::isotropic(r.distribution, alpha);
                    (distribution, Box::new(RoughPlasticTable::new(&iso, eta)))
                }),
            },
            SurfaceModel::RoughDielectric { eta, roughness } => Surface::RoughDielectric {
                eta,
                ks: param(d.ks, &d.map_ks),
                tf: d.tf,
                distribution: Microfacet::new(roughness),
            },
            SurfaceModel::ThinDielectric { eta } => Surface::ThinDielectric {
                eta,
                ks: param(d.ks, &d.map_ks),
                tf: d.tf,
            },
        };
        let cutout = d
            .has_cutout()
            .then(|| (d.opacity, d.map_d.as_ref().map(&mut *texture)));
        Material {
            name: d.name.clone(),
            surface,
            two_sided: d.two_sided,
            emission: d.ke,
            cutout,
        }
    }

    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }

    /// The BSDF at a point with texture coordinates `uv`, seen from the `front` side (that of
    /// the counter-clockwise normal) or from the back.
    #[inline]
    pub fn bsdf(&self, textures: &[Texture], uv: Option<[f32; 2]>, front: bool) -> Bsdf<'_> {
        let dielectric = matches!(
            self.surface,
            Surface::Dielectric { .. }
                | Surface::RoughDielectric { .. }
                | Surface::ThinDielectric { .. }
        );
        if !front && !self.two_sided && !dielectric {
            // The back of a one-sided BSDF reflects nothing (Mitsuba's `FrontSide` only).
            return Bsdf::Diffuse(Diffuse { kd: Vec3A::ZERO });
        }
        match &self.surface {
            Surface::Diffuse { kd } => Bsdf::Diffuse(Diffuse {
                kd: kd.at(textures, uv),
            }),
            Surface::Glossy { kd, ks, alpha } => {
                let (kd, ks) = conserve(kd.at(textures, uv), ks.at(textures, uv));
                Bsdf::Glossy(Glossy::new(kd, ks, *alpha))
            }
            Surface::Mirror { kd, ks } => {
                let (kd, ks) = conserve(kd.at(textures, uv), ks.at(textures, uv));
                Bsdf::Mirror(Mirror::new(kd, ks))
            }
            Surface::Dielectric { eta, tf } => Bsdf::Dielectric(Dielectric {
                eta: if front { *eta } else { 1.0 / *eta },
                tf: *tf,
            }),
            Surface::Conductor {
                eta,
                k,
                ks,
                distribution,
            } => {
                let ks = ks.at(textures, uv);
                match distribution {
                    None => Bsdf::Conductor(Conductor {
                        eta: *eta,
                        k: *k,
                        ks,
                    }),
                    Some(distribution) => Bsdf::RoughConductor(RoughConductor {
                        eta: *eta,
                        k: *k,
                        ks,
                        distribution: *distribution,
                    }),
                }
            }
            Surface::Plastic {
                kd,
                ks,
                eta,
                nonlinear,
                rough,
            } => {
                let (kd, ks) = (kd.at(textures, uv), ks.at(textures, uv));
                match rough {
                    None => Bsdf::Plastic(Plastic::new(kd, ks, *eta, *nonlinear)),
                    Some((distribution, table)) => Bsdf::RoughPlastic(RoughPlastic::new(
                        kd,
                        ks,
                        *eta,
                        *nonlinear,
                        *distribution,
                        table,
                    )),
                }
            }
            Surface::RoughDielectric {
                eta,
                ks,
                tf,
                distribution,
            } => Bsdf::RoughDielectric(RoughDielectric {
                eta: if front { *eta } else { 1.0 / *eta },
                ks: ks.at(textures, uv),
                tf: *tf,
                distribution: *distribution,
            }),
            // The same from both sides, as Mitsuba's (its Fresnel term takes |cosθ| and eta).
            Surface::ThinDielectric { eta, ks, tf } => Bsdf::ThinDielectric(ThinDielectric {
                eta: *eta,
                ks: ks.at(textures, uv),
                tf: *tf,
            }),
        }
    }

    /// Its opacity at `uv` (1 for an opaque material).
    #[inline]
    pub fn opacity(&self, textures: &[Texture], uv: Option<[f32; 2]>) -> f32 {
        match self.cutout {
            None => 1.0,
            Some((o, None)) => o,
            Some((o, Some(t))) => o * textures[t as usize].opacity(uv.unwrap_or([0.0, 0.0])),
        }
    }

    /// `Kd` if the material is Lambertian and untextured (the reference integrator renders
    /// only these; a test oracle, behind the `testing` feature).
    #[cfg(any(test, feature = "testing"))]
    pub fn lambertian_kd(&self) -> Option<Vec3A> {
        match (&self.surface, &self.cutout) {
            (
                Surface::Diffuse {
                    kd: Param::Constant(kd),
                },
                None,
            ) => Some(*kd),
            _ => None,
        }
    }
}

/// `Kd + Ks` at most 1 in every channel (a texture may break it where a constant cannot).
#[inline]
fn conserve(kd: Vec3A, ks: Vec3A) -> (Vec3A, Vec3A) {
    let total = (kd + ks).max_element();
    if total > 1.0 {
        (kd / total, ks / total)
    } else {
        (kd, ks)
    }
}

#[cfg(test)]
// Mitsuba's vectors as it prints them.
#[allow(clippy::excessive_precision, clippy::approx_constant)]
mod tests {
    use super::*;
    use tessera_scene::{MicrofacetDistribution, Roughness};

    /// Directions on a midpoint grid of the sphere, with the solid angle each stands for.
    fn sphere_grid(n: usize) -> Vec<(Vec3A, f64)> {
        let mut out = Vec::new();
        for i in 0..n {
            for j in 0..2 * n {
                let z = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                let phi = (j as f64 + 0.5) / (2 * n) as f64 * std::f64::consts::TAU;
                let s = (1.0 - z * z).sqrt();
                let w = Vec3A::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32);
                out.push((w, 2.0 / n as f64 * std::f64::consts::TAU / (2 * n) as f64));
            }
        }
        out
    }

    /// Mitsuba 3.9.1's RGB `Cu` (research 34 §3a).
    const CU_ETA: Vec3A = Vec3A::new(0.201005, 0.923750, 1.102215);
    const CU_K: Vec3A = Vec3A::new(3.913262, 2.453045, 2.142090);

    fn microfacet(distribution: MicrofacetDistribution, alpha_u: f32, alpha_v: f32) -> Microfacet {
        Microfacet::new(Roughness {
            distribution,
            alpha_u,
            alpha_v,
        })
    }

    fn rough_conductor(
        distribution: MicrofacetDistribution,
        alpha_u: f32,
        alpha_v: f32,
    ) -> Bsdf<'static> {
        Bsdf::RoughConductor(RoughConductor {
            eta: CU_ETA,
            k: CU_K,
            ks: Vec3A::ONE,
            distribution: microfacet(distribution, alpha_u, alpha_v),
        })
    }

    fn rough_plastic(
        distribution: MicrofacetDistribution,
        alpha: f32,
        kd: Vec3A,
        nonlinear: bool,
    ) -> Bsdf<'static> {
        let distribution = microfacet(distribution, alpha, alpha);
        // A test's tables live as long as the test process.
        let table = Box::leak(Box::new(RoughPlasticTable::new(&distribution, 1.5)));
        Bsdf::RoughPlastic(RoughPlastic::new(
            kd,
            Vec3A::splat(0.8),
            1.5,
            nonlinear,
            distribution,
            table,
        ))
    }

    fn rough_dielectric(
        distribution: MicrofacetDistribution,
        alpha_u: f32,
        alpha_v: f32,
        eta: f32,
    ) -> Bsdf<'static> {
        Bsdf::RoughDielectric(RoughDielectric {
            eta,
            ks: Vec3A::new(1.0, 0.9, 0.8),
            tf: Vec3A::new(0.9, 0.8, 1.0),
            distribution: microfacet(distribution, alpha_u, alpha_v),
        })
    }

    fn bsdfs() -> Vec<(&'static str, Bsdf<'static>)> {
        vec![
            (
                "diffuse",
                Bsdf::Diffuse(Diffuse {
                    kd: Vec3A::new(0.7, 0.5, 0.2),
                }),
            ),
            (
                "glossy",
                Bsdf::Glossy(Glossy::new(
                    Vec3A::splat(0.3),
                    Vec3A::new(0.5, 0.6, 0.7),
                    0.3,
                )),
            ),
            (
                "mirror + diffuse",
                Bsdf::Mirror(Mirror::new(Vec3A::splat(0.4), Vec3A::splat(0.5))),
            ),
            (
                "conductor Cu",
                Bsdf::Conductor(Conductor {
                    eta: CU_ETA,
                    k: CU_K,
                    ks: Vec3A::new(1.0, 0.9, 0.8),
                }),
            ),
            (
                "rough conductor GGX 0.3 Cu",
                rough_conductor(MicrofacetDistribution::Ggx, 0.3, 0.3),
            ),
            (
                "rough conductor Beckmann 0.3 Cu",
                rough_conductor(MicrofacetDistribution::Beckmann, 0.3, 0.3),
            ),
            (
                "rough conductor GGX 0.15 x 0.5 Cu",
                rough_conductor(MicrofacetDistribution::Ggx, 0.15, 0.5),
            ),
            (
                "rough conductor Beckmann 0.5 x 0.2 Cu",
                rough_conductor(MicrofacetDistribution::Beckmann, 0.5, 0.2),
            ),
            (
                "plastic",
                Bsdf::Plastic(Plastic::new(
                    Vec3A::new(0.5, 0.3, 0.1),
                    Vec3A::ONE,
                    1.49,
                    false,
                )),
            ),
            (
                "plastic nonlinear, Ks 0.5",
                Bsdf::Plastic(Plastic::new(
                    Vec3A::new(0.8, 0.4, 0.1),
                    Vec3A::splat(0.5),
                    1.6,
                    true,
                )),
            ),
            (
                "rough plastic GGX 0.3",
                rough_plastic(
                    MicrofacetDistribution::Ggx,
                    0.3,
                    Vec3A::new(0.8, 0.4, 0.1),
                    false,
                ),
            ),
            (
                "rough plastic Beckmann 0.2 nonlinear",
                rough_plastic(
                    MicrofacetDistribution::Beckmann,
                    0.2,
                    Vec3A::new(0.3, 0.6, 0.5),
                    true,
                ),
            ),
            (
                "rough dielectric GGX 0.3 entering",
                rough_dielectric(MicrofacetDistribution::Ggx, 0.3, 0.3, 1.5),
            ),
            (
                "rough dielectric Beckmann 0.3 leaving",
                rough_dielectric(MicrofacetDistribution::Beckmann, 0.3, 0.3, 1.0 / 1.5),
            ),
            (
                "rough dielectric GGX 0.2 x 0.5 entering",
                rough_dielectric(MicrofacetDistribution::Ggx, 0.2, 0.5, 1.33),
            ),
            (
                "rough dielectric Beckmann 0.4 x 0.25 leaving",
                rough_dielectric(MicrofacetDistribution::Beckmann, 0.4, 0.25, 1.0 / 1.33),
            ),
            (
                "thin dielectric",
                Bsdf::ThinDielectric(ThinDielectric {
                    eta: 1.5,
                    ks: Vec3A::ONE,
                    tf: Vec3A::new(0.9, 0.95, 1.0),
                }),
            ),
        ]
    }

    #[test]
    fn every_bsdf_is_reciprocal_and_its_samples_carry_f_cos_over_pdf() {
        let wo = Vec3A::new(0.4, -0.3, 0.8).normalize();
        for (name, b) in bsdfs() {
            // Both on the side of the shading normal, as the convention `wo.z ≥ 0` asks.
            for (wi, _) in sphere_grid(40).into_iter().filter(|(w, _)| w.z > 0.0) {
                let (a, r) = (b.f(wo, wi).value(), b.f(wi, wo).value());
                assert!(
                    (a - r).abs().max_element() <= 1e-5 * a.max_element().max(1.0),
                    "{name}: {a} vs {r}"
                );
            }
            let m = 64;
            for k in 0..m * m {
                let u = (
                    ((k / m) as f32 + 0.5) / m as f32,
                    ((k % m) as f32 + 0.5) / m as f32,
                );
                let uc = ((k as f32 * 0.618_034).fract()).min(0.999_999);
                let Some(s) = b.sample(wo, uc, u) else {
                    continue;
                };
                if s.delta {
                    continue;
                }
                let expect = b.f(wo, s.wi).value() * s.wi.z.abs() / s.pdf;
                assert!(
                    (s.pdf - b.pdf(wo, s.wi)).abs() <= 1e-4 * s.pdf,
                    "{name}: pdf"
                );
                assert!(
                    (s.weight - expect).abs().max_element()
                        <= 1e-3 * expect.max_element().max(1e-3),
                    "{name}: weight {} vs {expect}",
                    s.weight
                );
            }
        }
    }

    #[test]
    fn the_pdf_integrates_to_the_share_of_smooth_samples() {
        let wo = Vec3A::new(-0.2, 0.5, 0.7).normalize();
        for (name, b) in bsdfs() {
            let integral: f64 = sphere_grid(300)
                .into_iter()
                .map(|(wi, dw)| b.pdf(wo, wi) as f64 * dw)
                .sum();
            // The share of samples from non-Dirac lobes that stay above the surface.
            let m = 400;
            let kept = (0..m * m)
                .filter(|k| {
                    let u = (
                        ((k / m) as f32 + 0.5) / m as f32,
                        ((k % m) as f32 + 0.5) / m as f32,
                    );
                    let uc = ((*k as f32 * 0.618_034).fract()).min(0.999_999);
                    b.sample(wo, uc, u).is_some_and(|s| !s.delta)
                })
                .count() as f64
                / (m * m) as f64;
            assert!(
                (integral - kept).abs() < 5e-3,
                "{name}: ∫pdf {integral} vs {kept}"
            );
        }
    }

    /// Where `sample`'s directions fall matches `pdf`: 200 000 samples (fixed seed, splitmix64)
    /// in 16 × 32 cells of equal solid angle (uniform in cosθ and φ over the sphere), against
    /// `N ∫ pdf` over each cell (8 × 8 midpoint rule), the Dirac samples left out. Cells
    /// expecting fewer than 10 samples are pooled. Pass: Pearson's χ² at most dof + 6√(2 dof)
    /// (about six standard deviations) for every model and two directions.
    #[test]
    fn sampled_directions_follow_the_pdf_chi_square() {
        let (nz, nphi, sub, n) = (16usize, 32usize, 8usize, 200_000usize);
        let cell = |w: Vec3A| {
            let iz = (((w.z + 1.0) * 0.5 * nz as f32) as usize).min(nz - 1);
            let phi = w.y.atan2(w.x).rem_euclid(std::f32::consts::TAU);
            let ip = ((phi / std::f32::consts::TAU * nphi as f32) as usize).min(nphi - 1);
            iz * nphi + ip
        };
        let unit = |x: u64| (x >> 40) as f32 / (1u64 << 24) as f32;
        for (name, b) in bsdfs() {
            for wo in [
                Vec3A::new(0.3, -0.4, 0.86).normalize(),
                Vec3A::new(-0.8, 0.1, 0.3).normalize(),
            ] {
                let mut observed = vec![0f64; nz * nphi];
                let mut state = 0x5eed_u64;
                let mut next = || {
                    state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
                    unit(crate::sampler::mix64(state))
                };
                for _ in 0..n {
                    let (uc, u) = (next(), (next(), next()));
                    if let Some(s) = b.sample(wo, uc, u)
                        && !s.delta
                    {
                        observed[cell(s.wi)] += 1.0;
                    }
                }
                let area = 4.0 * std::f64::consts::PI / (nz * nphi) as f64;
                let mut expected = vec![0f64; nz * nphi];
                for iz in 0..nz {
                    for ip in 0..nphi {
                        let mut sum = 0.0;
                        for a in 0..sub {
                            for c in 0..sub {
                                let z = -1.0
                                    + 2.0 * (iz as f64 + (a as f64 + 0.5) / sub as f64) / nz as f64;
                                let phi = std::f64::consts::TAU
                                    * (ip as f64 + (c as f64 + 0.5) / sub as f64)
                                    / nphi as f64;
                                let r = (1.0 - z * z).max(0.0).sqrt();
                                let w = Vec3A::new(
                                    (r * phi.cos()) as f32,
                                    (r * phi.sin()) as f32,
                                    z as f32,
                                );
                                sum += b.pdf(wo, w) as f64;
                            }
                        }
                        expected[iz * nphi + ip] = n as f64 * sum / (sub * sub) as f64 * area;
                    }
                }
                let (mut chi2, mut dof, mut pooled_o, mut pooled_e) = (0.0, 0usize, 0.0, 0.0);
                for (o, e) in observed.iter().zip(&expected) {
                    if *e < 10.0 {
                        pooled_o += o;
                        pooled_e += e;
                    } else {
                        chi2 += (o - e) * (o - e) / e;
                        dof += 1;
                    }
                }
                if pooled_e >= 10.0 {
                    chi2 += (pooled_o - pooled_e) * (pooled_o - pooled_e) / pooled_e;
                    dof += 1;
                } else {
                    assert!(
                        pooled_o < 10.0 + 5.0 * pooled_e,
                        "{name}: {pooled_o} vs {pooled_e}"
                    );
                }
                if dof == 0 {
                    continue; // Only Dirac lobes.
                }
                let dof = (dof - 1).max(1) as f64;
                assert!(
                    chi2 <= dof + 6.0 * (2.0 * dof).sqrt(),
                    "{name} wo {wo}: χ² {chi2} for {dof} dof"
                );
            }
        }
    }

    #[test]
    fn one_sided_materials_are_black_on_the_back_and_dielectrics_flip() {
        let mut desc = MaterialDesc::diffuse("m", Vec3A::splat(0.5));
        desc.ks = Vec3A::ONE;
        let ggx = Roughness {
            distribution: MicrofacetDistribution::Ggx,
            alpha_u: 0.3,
            alpha_v: 0.3,
        };
        for (model, dielectric) in [
            (
                SurfaceModel::Conductor {
                    eta: Vec3A::ZERO,
                    k: Vec3A::ONE,
                    roughness: None,
                },
                false,
            ),
            (
                SurfaceModel::Plastic {
                    eta: 1.5,
                    nonlinear: false,
                    roughness: Some(ggx),
                },
                false,
            ),
            (SurfaceModel::Diffuse, false),
            (
                SurfaceModel::RoughDielectric {
                    eta: 1.5,
                    roughness: ggx,
                },
                true,
            ),
            (SurfaceModel::ThinDielectric { eta: 1.5 }, true),
        ] {
            desc.model = model;
            desc.two_sided = false;
            let m = Material::from_desc(&desc, &mut |_| 0);
            assert!(!m.bsdf(&[], None, true).is_black(), "{model:?}");
            assert_eq!(
                m.bsdf(&[], None, false).is_black(),
                !dielectric,
                "{model:?}"
            );
            if let Bsdf::RoughDielectric(d) = m.bsdf(&[], None, false) {
                assert_eq!(d.eta, 1.0 / 1.5);
            }
            desc.two_sided = true;
            let m = Material::from_desc(&desc, &mut |_| 0);
            assert!(!m.bsdf(&[], None, false).is_black(), "{model:?} two-sided");
        }
    }

    #[test]
    fn glass_samples_reflect_with_the_fresnel_probability() {
        let glass = Bsdf::Dielectric(Dielectric {
            eta: 1.5,
            tf: Vec3A::ONE,
        });
        let wo = Vec3A::new(0.8, 0.0, 0.6);
        let f = fresnel(0.6, 1.5);
        let n = 10_000;
        let reflected = (0..n)
            .filter(|k| {
                let s = glass
                    .sample(wo, (*k as f32 + 0.5) / n as f32, (0.5, 0.5))
                    .unwrap();
                s.wi.z > 0.0
            })
            .count();
        assert!((reflected as f32 / n as f32 - f).abs() < 1e-3);
        assert!(!glass.has_smooth() && glass.f(wo, wo).is_black());
    }
}
