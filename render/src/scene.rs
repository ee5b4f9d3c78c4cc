//! The estimator's scene: a [`SceneDescription`] made renderable — the camera, the mesh with
//! each triangle's geometric normal, the materials as BSDFs, the emitters, and the BVH. Built
//! once per scene, immutable afterwards and shared by all render threads.

use glam::Vec3A;
use tessera_job::{Bundle, RenderSettings};
use tessera_scene::{Mesh, SceneDescription, SceneError};

use crate::bvh::{Bvh, BvhPreset};
use crate::camera::Camera;
use crate::geometry::Triangle;
use crate::light::Emitter;
use crate::material::Material;

pub struct Scene {
    pub name: String,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    /// The settings the scene file asks for; the command line may override them.
    pub settings: RenderSettings,
    pub mesh: Mesh,
    /// Unit geometric normal of each triangle (counter-clockwise winding).
    pub normals: Vec<Vec3A>,
    pub materials: Vec<Material>,
    pub emitters: Vec<Emitter>,
    pub bvh: Bvh,
    pub warnings: Vec<String>,
}

impl Scene {
    /// Load, check and build a scene from its bundle; user errors name file and line or field.
    pub fn load(bundle: &Bundle) -> Result<Scene, SceneError> {
        Ok(Scene::build(tessera_scene::load(bundle)?))
    }

    /// Make a checked description renderable: normals, materials, emitters, BVH.
    pub fn build(desc: SceneDescription) -> Scene {
        let SceneDescription {
            name,
            camera,
            width,
            height,
            settings,
            mesh,
            materials,
            warnings,
        } = desc;
        let triangles = triangles_of(&mesh);
        let normals: Vec<Vec3A> = triangles
            .iter()
            .map(|t| t.normal().expect("degenerate triangles were dropped"))
            .collect();
        let materials: Vec<Material> = materials.iter().map(Material::from_desc).collect();
        let emitters: Vec<Emitter> = triangles
            .iter()
            .enumerate()
            .filter(|(i, _)| materials[mesh.material_of[*i] as usize].is_emissive())
            .map(|(i, t)| {
                Emitter::new(
                    i as u32,
                    *t,
                    normals[i],
                    materials[mesh.material_of[i] as usize].emission,
                )
            })
            .collect();
        let bvh = Bvh::build(&triangles, BvhPreset::default());
        Scene {
            name,
            camera: Camera::from_spec(&camera, width, height),
            width,
            height,
            settings,
            mesh,
            normals,
            materials,
            emitters,
            bvh,
            warnings,
        }
    }

    /// Rebuild the BVH with another preset (the benchmark compares them).
    pub fn rebuild_bvh(&mut self, preset: BvhPreset) {
        self.bvh = Bvh::build(&triangles_of(&self.mesh), preset);
    }

    pub fn triangle_count(&self) -> usize {
        self.mesh.triangles.len()
    }

    /// Triangle `prim`'s vertices.
    #[inline]
    pub fn triangle(&self, prim: u32) -> Triangle {
        let [a, b, c] = self.mesh.vertices(prim as usize);
        Triangle::new(a, b, c)
    }

    #[inline]
    pub fn material(&self, prim: u32) -> &Material {
        &self.materials[self.mesh.material_of[prim as usize] as usize]
    }

    /// Emitted radiance `Le` leaving triangle `prim` towards `wo` (zero on its back side).
    #[inline]
    pub fn emitted(&self, prim: u32, wo: Vec3A) -> Vec3A {
        let m = self.material(prim);
        if m.is_emissive() && self.normals[prim as usize].dot(wo) > 0.0 {
            m.emission
        } else {
            Vec3A::ZERO
        }
    }

    pub fn pixel_count(&self) -> u64 {
        self.width as u64 * self.height as u64
    }
}

/// Every triangle of the mesh, in order.
fn triangles_of(mesh: &Mesh) -> Vec<Triangle> {
    (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.vertices(t);
            Triangle::new(a, b, c)
        })
        .collect()
}
