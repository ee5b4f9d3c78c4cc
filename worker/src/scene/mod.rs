//! A loaded scene: camera, film size, default render settings, triangles with their materials,
//! the emitters, and the BVH. Built once per scene from a [`Bundle`] (the scene file and every
//! file it references), immutable afterwards and shared by all render threads.

mod bundle;
mod config;
mod load;

pub use bundle::{Bundle, DEFAULT_SCENE_NAME};
pub use config::RenderSettings;

use glam::Vec3A;

use crate::bvh::Bvh;
use crate::camera::Camera;
use crate::geometry::Triangle;
use crate::light::LightSamplerKind;

/// An error in user input, naming the file and, where known, the line or the field.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[error("{file}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SceneError {
    pub file: String,
    pub line: Option<usize>,
    pub message: String,
}

impl SceneError {
    pub fn new(file: impl Into<String>, message: impl Into<String>) -> Self {
        SceneError {
            file: file.into(),
            line: None,
            message: message.into(),
        }
    }

    pub fn at(file: impl Into<String>, line: usize, message: impl Into<String>) -> Self {
        SceneError {
            file: file.into(),
            line: Some(line),
            message: message.into(),
        }
    }
}

/// A Lambertian material: `Kd` reflectance (two-sided, `f_r = Kd / π`) and `Ke` emitted radiance
/// (one-sided, on the side of the counter-clockwise geometric normal).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub kd: Vec3A,
    pub ke: Vec3A,
}

impl Material {
    pub fn is_emissive(&self) -> bool {
        self.ke.max_element() > 0.0
    }
}

/// One emissive triangle: a uniform, one-sided, Lambertian emitter of radiance `le`.
#[derive(Clone, Debug)]
pub struct Emitter {
    pub triangle: u32,
    /// The emitting triangle itself (a copy, kept beside the emitter's other data).
    pub shape: Triangle,
    pub le: Vec3A,
    pub area: f32,
    /// Unit geometric normal: it emits on this side only.
    pub normal: Vec3A,
    pub centroid: Vec3A,
    /// Radius of a sphere around the centroid that holds the triangle.
    pub radius: f32,
    /// Flux `Φ = π · A · mean(Le)`.
    pub power: f32,
}

impl Emitter {
    /// Triangle `triangle` (`shape`, unit normal `normal`) emitting radiance `le`.
    pub fn new(triangle: u32, shape: Triangle, normal: Vec3A, le: Vec3A) -> Emitter {
        let area = shape.area();
        let centroid = shape.centroid();
        let radius = shape
            .p
            .iter()
            .map(|v| (*v - centroid).length())
            .fold(0.0, f32::max);
        Emitter {
            triangle,
            shape,
            le,
            area,
            normal,
            centroid,
            radius,
            power: std::f32::consts::PI * area * (le.x + le.y + le.z) / 3.0,
        }
    }
}

pub struct Scene {
    pub name: String,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    /// The settings the scene file asks for; the command line may override them.
    pub settings: RenderSettings,
    pub triangles: Vec<Triangle>,
    /// Unit geometric normal of each triangle (counter-clockwise winding).
    pub normals: Vec<Vec3A>,
    pub material_of: Vec<u32>,
    pub materials: Vec<Material>,
    pub emitters: Vec<Emitter>,
    pub bvh: Bvh,
    pub warnings: Vec<String>,
}

impl Scene {
    /// Load and validate a scene from its bundle; user errors name file and line or field.
    pub fn load(bundle: &Bundle) -> Result<Scene, SceneError> {
        load::load(bundle)
    }

    pub fn material(&self, triangle: u32) -> &Material {
        &self.materials[self.material_of[triangle as usize] as usize]
    }

    /// Emitted radiance `Le` leaving triangle `triangle` towards `wo` (zero on its back side).
    #[inline]
    pub fn emitted(&self, triangle: u32, wo: Vec3A) -> Vec3A {
        let m = self.material(triangle);
        if m.is_emissive() && self.normals[triangle as usize].dot(wo) > 0.0 {
            m.ke
        } else {
            Vec3A::ZERO
        }
    }

    pub fn pixel_count(&self) -> u64 {
        self.width as u64 * self.height as u64
    }
}

/// Light sampler names as the scene file, the CLI and the wire spell them.
pub fn light_sampler_names() -> &'static str {
    "uniform | power | spatial"
}

impl LightSamplerKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "uniform" => Some(LightSamplerKind::Uniform),
            "power" => Some(LightSamplerKind::Power),
            "spatial" => Some(LightSamplerKind::Spatial),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            LightSamplerKind::Uniform => "uniform",
            LightSamplerKind::Power => "power",
            LightSamplerKind::Spatial => "spatial",
        }
    }
}
