//! tessera's scene format: a TOML scene file pointing at Wavefront OBJ meshes and their MTL
//! materials (`scenes/README.md` documents every field). This crate reads a scene's files into
//! a [`Bundle`] and a bundle into a checked [`SceneDescription`]: the camera, the film, the
//! default settings, one indexed triangle mesh and what each material's statements say. Every
//! error in user input names the file and the line or the field.
//!
//! It knows nothing of rendering: the coordinator validates a scene with it (no acceleration
//! structure is built), and `tessera-render` builds its estimator's scene from a description.

// `!(x > 0.0)` is deliberate throughout: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod animation;
pub mod bundle;
mod checks;
mod config;
mod description;
mod error;
mod load;
pub mod memory;
pub mod mitsuba;
mod mtl;
mod obj;
mod paths;
pub mod unfused;

pub use animation::MAX_FRAMES;
pub use checks::MAX_TEXTURE_SIDE;
pub use config::{MAX_FILM_SIDE, MAX_PIXELS, MAX_TRIANGLES};
pub use description::{
    Animation, CameraSpec, EnvironmentDesc, EnvironmentRadiance, MaterialDesc, Mesh,
    MicrofacetDistribution, NO_INDEX, Pattern, PixelFilter, PointLightDesc, Roughness,
    SceneDescription, SpotDesc, SunDesc, SurfaceModel, TextureRef, is_degenerate,
};
pub use error::SceneError;
pub use load::load;
pub use mtl::{DEFAULT_KD, alpha_from_ns};
pub use tessera_job::Bundle;
