//! tessera's estimator: everything a worker needs to turn (scene, settings, tile, sample range)
//! into per-pixel sample sums, and (`remote`, the only module that speaks gRPC) the loop that
//! gets that work from a coordinator. The rendering modules import no tokio, tonic or prost.
//!
//! The math is in `shared/ESTIMATOR.md`; `ARCHITECTURE.md` at the repository root maps the
//! modules.

// `!(x > 0.0)` is deliberate throughout: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bvh;
pub mod camera;
pub mod exr_io;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod light;
pub mod light_tree;
pub mod remote;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod wire;

pub use film::{Film, PixelSum, Tile};
pub use light::LightSamplerKind;
pub use sampler::SamplerKind;
pub use scene::{Bundle, RenderSettings, Scene, SceneError};
