//! Materials: what a surface does to light. A [`Material`] is a [`Bsdf`] (the reflectance
//! `f_r`) and an emitted radiance. Every BSDF answers three questions in a local shading
//! frame (z along the shading normal, on the side of `wo`, see [`Frame`]):
//! - [`Bsdf::f`]: `f_r(wo, wi)`;
//! - [`Bsdf::sample`]: a direction `wi` with its density per steradian and the continuation
//!   weight `f_r |cosθ| / pdf`;
//! - [`Bsdf::pdf`]: the density per steradian with which `sample` returns `wi`.
//!
//! A model lives in a module of its own (`diffuse.rs`: the Lambertian); [`Bsdf`] is the one
//! place that dispatches among them.

mod bsdf;
mod diffuse;

use glam::Vec3A;
use tessera_scene::MaterialDesc;

pub use bsdf::{BsdfSample, BsdfValue, Frame, orthonormal_basis};
pub use diffuse::{Diffuse, cosine_hemisphere};

/// The reflectance models tessera renders.
#[derive(Clone, Debug, PartialEq)]
pub enum Bsdf {
    /// Lambertian reflection, `f_r = Kd / π` (two-sided).
    Diffuse(Diffuse),
}

impl Bsdf {
    /// `f_r(wo, wi)` for local directions (`wo.z ≥ 0`).
    #[inline]
    pub fn f(&self, wo: Vec3A, wi: Vec3A) -> BsdfValue {
        match self {
            Bsdf::Diffuse(d) => d.f(wo, wi),
        }
    }

    /// A direction `wi` for local `wo` from `u` in [0, 1)², or `None` if the BSDF reflects
    /// nothing toward any direction it would sample.
    #[inline]
    pub fn sample(&self, wo: Vec3A, u: (f32, f32)) -> Option<BsdfSample> {
        match self {
            Bsdf::Diffuse(d) => d.sample(wo, u),
        }
    }

    /// The density per steradian with which [`sample`](Self::sample) returns `wi` for `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        match self {
            Bsdf::Diffuse(d) => d.pdf(wo, wi),
        }
    }

    /// Whether the BSDF reflects no light at all (a path ends there).
    #[inline]
    pub fn is_black(&self) -> bool {
        match self {
            Bsdf::Diffuse(d) => d.kd.max_element() <= 0.0,
        }
    }
}

/// A surface's material: how it reflects, and what it emits.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub bsdf: Bsdf,
    /// Emitted radiance `Le`, uniform and one-sided (the side of the counter-clockwise
    /// geometric normal).
    pub emission: Vec3A,
}

impl Material {
    /// The material an MTL description asks for.
    pub fn from_desc(d: &MaterialDesc) -> Material {
        Material {
            name: d.name.clone(),
            bsdf: Bsdf::Diffuse(Diffuse { kd: d.kd }),
            emission: d.ke,
        }
    }

    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }

    /// `Kd` if the material is Lambertian (the reference integrator renders only these).
    pub fn lambertian_kd(&self) -> Option<Vec3A> {
        match &self.bsdf {
            Bsdf::Diffuse(d) => Some(d.kd),
        }
    }
}
