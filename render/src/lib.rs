//! tessera's estimator: everything that turns (scene, settings, tile, sample range) into
//! per-pixel sample sums. Its interfaces sit at the seams of the equation (pbrt-v4's shape):
//! a [`material::Bsdf`] evaluates, samples and gives the pdf of `f_r`; an [`light::Emitter`]
//! samples a point with its pdf per unit area; a [`light::LightSampler`] picks the one emitter
//! of direct lighting with its pmf; [`integrator`] estimates `Le + L_direct + L_indirect` along
//! a path. This crate has no networking: its dependencies (see Cargo.toml) hold no tokio,
//! tonic or prost, so the rule is kept by the build.
//!
//! The math is in `docs/estimator.md` at the repository root (its §9 says which function
//! estimates which term); `ARCHITECTURE.md` maps the modules.

// `!(x > 0.0)` is deliberate throughout: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bvh;
pub mod camera;
pub mod filter;
pub mod geometry;
pub mod integrator;
pub mod light;
pub mod material;
pub mod radiance_map;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod texture;

pub use light::{Emitter, LightSamplers};
pub use scene::Scene;
pub use tessera_scene::SceneError;
