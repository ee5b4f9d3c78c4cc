//! The estimator's scene: a [`SceneDescription`] made renderable — the camera, the mesh with
//! each triangle's geometric normal, the materials as BSDFs, the emitters, and the BVH. Built
//! once per scene, immutable afterwards and shared by all render threads.

use std::collections::HashMap;

use glam::Vec3A;
use rayon::prelude::*;
use tessera_job::{Bundle, RenderSettings};
use tessera_scene::{EnvironmentRadiance, Mesh, SceneDescription, SceneError};

use crate::bvh::{Bvh, BvhPreset, Hit};
use crate::camera::Camera;
use crate::filter::FilterSampler;
use crate::geometry::Triangle;
use crate::light::environment::{Environment, EnvironmentMap, Radiance};
use crate::light::point::{Cone, PointLight};
use crate::light::sun::Sun;
use crate::light::{Emitter, InfiniteLight, LightSamplers, Sky};
use crate::material::Material;
use crate::sampler::mix64;
use crate::texture::Texture;

pub struct Scene {
    pub name: String,
    /// The still camera (an animation's first frame).
    pub camera: Camera,
    /// The camera's animation, if the scene has one (see [`Scene::camera_at`]).
    pub animation: Option<tessera_scene::Animation>,
    pub width: u32,
    pub height: u32,
    /// The settings the scene file asks for; the command line may override them.
    pub settings: RenderSettings,
    pub mesh: Mesh,
    /// Unit geometric normal of each triangle (counter-clockwise winding).
    pub normals: Vec<Vec3A>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    /// Sorted by triangle (they are built in mesh order).
    pub emitters: Vec<Emitter>,
    /// The emitters at infinity: the environment and the suns.
    pub sky: Sky,
    pub bvh: Bvh,
    /// Some material is a cut-out: hits are tested against its opacity.
    pub has_cutouts: bool,
    /// Where in the film a pixel's samples fall: the pixel filter.
    pub filter: FilterSampler,
    /// Camera rays pass through emissive surfaces (and do not see the environment).
    pub hide_emitters: bool,
    pub warnings: Vec<String>,
}

impl Scene {
    /// Load, check and build a scene from its bundle; user errors name file and line or field.
    pub fn load(bundle: &Bundle) -> Result<Scene, SceneError> {
        Scene::build(tessera_scene::load(bundle)?, bundle)
    }

    /// [`Scene::load`] from a bundle it may consume: once the meshes are read, every file but
    /// the textures is dropped, so the BVH is built without the OBJ text beside it.
    pub fn load_owned(bundle: Bundle) -> Result<Scene, SceneError> {
        Scene::build_owned(tessera_scene::load(&bundle)?, bundle)
    }

    /// [`Scene::build`] from a bundle it may consume: every file but the textures is dropped
    /// before the BVH is built.
    pub fn build_owned(desc: SceneDescription, mut bundle: Bundle) -> Result<Scene, SceneError> {
        let textures: std::collections::HashSet<&str> = desc
            .materials
            .iter()
            .flat_map(|m| m.textures())
            .map(|t| t.file.as_str())
            .chain(desc.environment.as_ref().and_then(|e| match &e.radiance {
                EnvironmentRadiance::Map { file } => Some(file.as_str()),
                EnvironmentRadiance::Constant(_) => None,
            }))
            .collect();
        bundle
            .files
            .retain(|path, _| textures.contains(path.as_str()));
        Scene::build(desc, &bundle)
    }

    /// Make a checked description renderable: normals, materials (their textures decoded from
    /// `bundle`), emitters, BVH.
    pub fn build(desc: SceneDescription, bundle: &Bundle) -> Result<Scene, SceneError> {
        let _loading = tessera_scene::memory::Loading::start();
        let SceneDescription {
            name,
            camera,
            width,
            height,
            settings,
            mesh,
            materials,
            environment,
            suns,
            points,
            animation,
            filter,
            hide_emitters,
            camera_mirrored,
            mut warnings,
        } = desc;
        let mut textures: Vec<Texture> = Vec::new();
        let mut by_key: HashMap<String, u32> = HashMap::new();
        let mut failure: Option<SceneError> = None;
        let materials: Vec<Material> = materials
            .iter()
            .map(|d| {
                Material::from_desc(d, &mut |t| {
                    let key = format!(
                        "{}|{}|{:?}|{:?}|{}|{:?}",
                        t.file, t.srgb, t.scale, t.offset, t.clamp, t.pattern
                    );
                    *by_key.entry(key).or_insert_with(|| {
                        let bytes = bundle.file(&t.file).unwrap_or_default();
                        match Texture::decode(bytes, t) {
                            Ok(tex) => textures.push(tex),
                            Err(e) => {
                                failure.get_or_insert(SceneError::new(
                                    &t.file,
                                    format!("cannot decode the texture: {e}"),
                                ));
                                textures.push(Texture::from_texels(
                                    1,
                                    1,
                                    vec![[0, 0, 0, 255]],
                                    false,
                                ));
                            }
                        }
                        textures.len() as u32 - 1
                    })
                })
            })
            .collect();
        if let Some(e) = failure {
            return Err(e);
        }
        // The BVH's build is the load's peak: it comes before anything else per triangle.
        let bvh = Bvh::from_mesh(&mesh.positions, &mesh.triangles, BvhPreset::default());
        let triangle = |t: usize| {
            let [a, b, c] = mesh.vertices(t);
            Triangle::new(a, b, c)
        };
        let normals: Vec<Vec3A> = (0..mesh.triangles.len())
            .into_par_iter()
            .map(|t| {
                triangle(t)
                    .normal()
                    .expect("degenerate triangles were dropped")
            })
            .collect();
        let has_cutouts = materials.iter().any(|m| m.cutout.is_some());
        let emitters: Vec<Emitter> = (0..mesh.triangles.len())
            .filter(|&i| materials[mesh.material_of[i] as usize].is_emissive())
            .map(|i| {
                Emitter::new(
                    i as u32,
                    triangle(i),
                    normals[i],
                    materials[mesh.material_of[i] as usize].emission,
                )
            })
            .collect();
        let mut lights = Vec::new();
        if let Some(e) = environment {
            let radiance = match e.radiance {
                EnvironmentRadiance::Constant(c) => Radiance::Constant(c),
                EnvironmentRadiance::Map { file } => {
                    let bytes = bundle.file(&file).unwrap_or_default();
                    let map = crate::radiance_map::decode(
                        bytes,
                        tessera_scene::MAX_TEXTURE_SIDE as usize,
                    )
                    .map_err(|m| SceneError::new(&file, m))?;
                    if map.negatives > 0 {
                        warnings.push(format!(
                            "{file}: {} negative channel values read as 0",
                            map.negatives
                        ));
                    }
                    Radiance::Map(Box::new(EnvironmentMap::new(map)))
                }
            };
            lights.push(InfiniteLight::Environment(Environment::new(
                radiance, e.scale, e.rotate_y, e.visible,
            )));
        }
        for sun in suns {
            lights.push(InfiniteLight::Sun(Sun::new(
                sun.direction,
                sun.irradiance,
                sun.angle,
            )));
        }
        for p in points {
            lights.push(InfiniteLight::Point(PointLight {
                position: p.position,
                intensity: p.intensity,
                cone: p.spot.map(|s| Cone {
                    axis: s.axis,
                    beam: s.beam_width.to_radians(),
                    cutoff: s.cutoff_angle.to_radians(),
                }),
            }));
        }
        let sky = Sky {
            lights,
            radius: bounding_radius(&mesh.positions),
        };
        Ok(Scene {
            name,
            camera: Camera::from_spec(&camera, width, height).mirrored(camera_mirrored),
            animation,
            width,
            height,
            settings,
            mesh,
            normals,
            materials,
            textures,
            emitters,
            sky,
            bvh,
            has_cutouts,
            filter: FilterSampler::new(&filter),
            hide_emitters,
            warnings,
        })
    }

    /// The camera of `frame` (`None`, or a still scene: the still camera). The rest of the
    /// scene, its BVH included, is the same for every frame.
    pub fn camera_at(&self, frame: Option<u32>) -> Camera {
        match (&self.animation, frame) {
            (Some(a), Some(f)) => Camera::from_spec(&a.camera_at(f), self.width, self.height),
            _ => self.camera.clone(),
        }
    }

    /// The one emitter choice of direct lighting for a job's `settings`.
    pub fn light_samplers(&self, settings: &RenderSettings) -> LightSamplers {
        LightSamplers::new(
            settings.light_sampler,
            settings.environment_sampling,
            &self.emitters,
            &self.sky,
        )
    }

    /// Texture coordinates at barycentrics `b` of triangle `prim`, if its face has them.
    #[inline]
    pub fn uv(&self, prim: u32, b: [f32; 3]) -> Option<[f32; 2]> {
        let t = self.mesh.triangle_uvs(prim as usize)?;
        Some([
            t[0][0] * b[0] + t[1][0] * b[1] + t[2][0] * b[2],
            t[0][1] * b[0] + t[1][1] * b[1] + t[2][1] * b[2],
        ])
    }

    /// Whether a ray (`origin`, `dir`) meeting triangle `prim` at `b` stops there: always,
    /// unless its material is a cut-out, where it stops with probability the opacity there —
    /// decided by a hash of the ray and the triangle, so the same ray always decides the same.
    #[inline]
    fn stops(&self, origin: Vec3A, dir: Vec3A, prim: u32, b: [f32; 3]) -> bool {
        let m = self.material(prim);
        if m.cutout.is_none() {
            return true;
        }
        let opacity = m.opacity(&self.textures, self.uv(prim, b));
        if opacity >= 1.0 {
            return true;
        }
        if !(opacity > 0.0) {
            return false;
        }
        let mut h = prim as u64;
        for v in [origin.x, origin.y, origin.z, dir.x, dir.y, dir.z] {
            h = mix64(h ^ v.to_bits() as u64);
        }
        ((h >> 40) as f32 / (1u64 << 24) as f32) < opacity
    }

    // The three ray queries below are always inlined: each is a branch around calls of the
    // BVH, and as a call of its own it cost the path loop a few percent.

    /// [`closest`](Self::closest) for a camera ray: with `hide_emitters`, emissive surfaces are
    /// passed through (Mitsuba's `hide_emitters`: the camera sees what lies behind them).
    #[inline(always)]
    pub fn closest_seen_by_camera(&self, origin: Vec3A, dir: Vec3A) -> Option<Hit> {
        if !self.hide_emitters {
            return self.closest(origin, dir, f32::INFINITY);
        }
        self.bvh
            .closest_where(origin, dir, f32::INFINITY, |prim, b| {
                !self.material(prim).is_emissive()
                    && (!self.has_cutouts || self.stops(origin, dir, prim, b))
            })
    }

    /// The closest surface along the ray with `0 < t < t_max` (unit `dir`), cut-outs passed
    /// through where transparent.
    #[inline(always)]
    pub fn closest(&self, origin: Vec3A, dir: Vec3A, t_max: f32) -> Option<Hit> {
        if self.has_cutouts {
            self.bvh.closest_where(origin, dir, t_max, |prim, b| {
                self.stops(origin, dir, prim, b)
            })
        } else {
            self.bvh.closest(origin, dir, t_max)
        }
    }

    /// Whether a surface lies on the segment `0 < t < t_max` (unit `dir`), cut-outs passed
    /// through where transparent.
    #[inline(always)]
    pub fn occluded(&self, origin: Vec3A, dir: Vec3A, t_max: f32) -> bool {
        if self.has_cutouts {
            self.bvh.occluded_where(origin, dir, t_max, |prim, b| {
                self.stops(origin, dir, prim, b)
            })
        } else {
            self.bvh.occluded(origin, dir, t_max)
        }
    }

    /// The index in [`emitters`](Self::emitters) of the emitter that triangle `prim` is, if
    /// it is one.
    #[inline]
    pub fn emitter_index(&self, prim: u32) -> Option<usize> {
        self.emitters
            .binary_search_by_key(&prim, |e| e.triangle)
            .ok()
    }

    /// Rebuild the BVH with another preset (the benchmark compares them).
    pub fn rebuild_bvh(&mut self, preset: BvhPreset) {
        self.bvh = Bvh::from_mesh(&self.mesh.positions, &self.mesh.triangles, preset);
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

/// Half the diagonal of the box around `positions`: the radius of a sphere that holds them.
fn bounding_radius(positions: &[Vec3A]) -> f32 {
    let Some(first) = positions.first() else {
        return 0.0;
    };
    let (lo, hi) = positions
        .iter()
        .fold((*first, *first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    (hi - lo).length() * 0.5
}
