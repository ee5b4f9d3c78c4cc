//! From a bundle to a [`SceneDescription`]: the scene file's fields, the OBJ meshes
//! (`obj.rs`), their MTL materials (`mtl.rs`) and the textures those name, each checked with an
//! error that names the file and the line or field.

use std::collections::HashMap;

use glam::Vec3A;
use tessera_job::Bundle;
use tessera_job::bundle::MAX_BUNDLE_BYTES;

use crate::bundle::mtllibs;
use crate::checks::{check_map, check_texture};
use crate::config::{self, MAX_PIXELS, MAX_TRIANGLES, SceneFile};
use crate::description::Animation;
use crate::description::{
    CameraSpec, EnvironmentDesc, EnvironmentRadiance, MaterialDesc, Mesh, SceneDescription,
};
use crate::error::SceneError;
use crate::mtl::{self, DEFAULT_KD};
use crate::obj;
use crate::paths::{join_relative, relative_path};

/// Parse and check a scene from its bundle; user errors name file and line or field.
pub fn load(bundle: &Bundle) -> Result<SceneDescription, SceneError> {
    let _loading = crate::memory::Loading::start();
    if crate::mitsuba::is_mitsuba(&bundle.scene_file) {
        return crate::mitsuba::load(bundle);
    }
    let file = bundle.scene_file.as_str();
    let text = text_of(bundle, file, file)?;
    let scene_file: SceneFile = config::parse(file, text)?;
    let mut warnings = Vec::new();

    let width = config::film_side(file, "[film].width", scene_file.film.width)?;
    let height = config::film_side(file, "[film].height", scene_file.film.height)?;
    if width as u64 * height as u64 > MAX_PIXELS {
        return Err(SceneError::new(
            file,
            format!("[film]: {width}x{height} is more than the {MAX_PIXELS}-pixel limit"),
        ));
    }
    if bundle.size() > MAX_BUNDLE_BYTES {
        return Err(SceneError::new(
            file,
            "the scene's files are larger than the 1 GiB limit",
        ));
    }
    let (camera, animation) = camera(file, &scene_file)?;
    let settings = scene_file.render.settings(file)?;

    let mut materials: Vec<MaterialDesc> = Vec::new();
    let mut libraries = Libraries::default();
    let mut mesh = Mesh::default();
    for (i, m) in scene_file.mesh.iter().enumerate() {
        let field = format!("[[mesh]] #{} obj", i + 1);
        let obj = relative_path(file, &field, &m.obj)?;
        load_obj(
            bundle,
            &obj,
            &mut libraries,
            &mut materials,
            &mut mesh,
            &mut warnings,
        )?;
        if mesh.triangles.len() > MAX_TRIANGLES {
            return Err(SceneError::new(
                &obj,
                format!("the scene has more than the {MAX_TRIANGLES}-triangle limit"),
            ));
        }
    }
    if mesh.triangles.is_empty() {
        return Err(SceneError::new(
            file,
            "the scene has no triangles (add a [[mesh]] with faces)",
        ));
    }
    let environment = match &scene_file.environment {
        Some(section) => {
            let mut e = section.desc(file)?;
            if let EnvironmentRadiance::Map { file: map } = &mut e.radiance {
                *map = relative_path(file, "[environment].map", map)?;
            }
            Some(e)
        }
        None => None,
    };
    if let Some(EnvironmentDesc {
        radiance: EnvironmentRadiance::Map { file: map },
        ..
    }) = &environment
    {
        check_map(bundle, file, map)?;
    }
    let suns = scene_file
        .sun
        .iter()
        .enumerate()
        .map(|(i, s)| s.desc(file, i + 1))
        .collect::<Result<Vec<_>, _>>()?;
    let mut description = SceneDescription {
        name: bundle.name.clone(),
        camera,
        width,
        height,
        settings,
        mesh,
        materials,
        environment,
        suns,
        points: Vec::new(),
        animation,
        filter: crate::description::PixelFilter::Box,
        hide_emitters: false,
        camera_mirrored: false,
        warnings,
    };
    if !description.has_light() {
        description.warnings.push(format!(
            "{file}: no light (no material with Ke > 0, no [environment], no [[sun]]): the image will be black"
        ));
    }
    Ok(description)
}

fn text_of<'a>(bundle: &'a Bundle, path: &str, referenced_by: &str) -> Result<&'a str, SceneError> {
    let bytes = bundle.file(path).ok_or_else(|| {
        SceneError::new(
            path,
            format!("missing from the scene bundle (referenced by {referenced_by})"),
        )
    })?;
    std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        SceneError::at(path, line, "not UTF-8 text")
    })
}

/// The still camera, and the animation if the scene has one (then the still camera is its first
/// frame's).
fn camera(file: &str, s: &SceneFile) -> Result<(CameraSpec, Option<Animation>), SceneError> {
    if let Some(section) = &s.animation {
        let animation = crate::animation::animation(file, section, s.camera.as_ref())?;
        return Ok((animation.camera_at(animation.first), Some(animation)));
    }
    let Some(c) = &s.camera else {
        return Err(SceneError::new(
            file,
            "[camera]: missing (a still scene needs one; an animated one may give its [[animation.camera]] keys instead)",
        ));
    };
    let spec = CameraSpec {
        eye: config::vec3(file, "[camera].eye", c.eye)?,
        target: config::vec3(file, "[camera].target", c.target)?,
        up: config::vec3(file, "[camera].up", c.up)?,
        vfov: config::finite(file, "[camera].vfov", c.vfov)?,
    };
    crate::animation::check_camera(&spec)
        .map_err(|(field, why)| SceneError::new(file, format!("[camera].{field}: {why}")))?;
    Ok((spec, None))
}

/// The materials of each MTL library read so far (a library shared by several OBJs is read
/// once), and the default material once it is needed.
#[derive(Default)]
struct Libraries {
    /// Bundle path → (material name, index) in file order.
    read: HashMap<String, Vec<(String, u32)>>,
    default: Option<u32>,
}

/// Read (once) the MTL library `rel` named by `obj`, adding its materials.
fn read_library<'a>(
    bundle: &Bundle,
    obj: &str,
    rel: &str,
    libraries: &'a mut Libraries,
    materials: &mut Vec<MaterialDesc>,
    warnings: &mut Vec<String>,
) -> Result<&'a [(String, u32)], SceneError> {
    if !libraries.read.contains_key(rel) {
        let text = text_of(bundle, rel, obj)?;
        let resolve = |line: usize, name: &str| -> Result<String, SceneError> {
            relative_path(rel, "texture", &join_relative(rel, name))
                .map_err(|e| SceneError::at(rel, line, e.message))
        };
        let mut names = Vec::new();
        for m in mtl::parse(rel, text, &resolve)? {
            let desc = mtl::interpret(&m, rel, warnings)?;
            for t in desc.textures() {
                check_texture(bundle, rel, t)?;
            }
            names.push((desc.name.clone(), materials.len() as u32));
            materials.push(desc);
        }
        libraries.read.insert(rel.to_string(), names);
    }
    Ok(&libraries.read[rel])
}

fn load_obj(
    bundle: &Bundle,
    obj: &str,
    libraries: &mut Libraries,
    materials: &mut Vec<MaterialDesc>,
    mesh: &mut Mesh,
    warnings: &mut Vec<String>,
) -> Result<(), SceneError> {
    let text = text_of(bundle, obj, &bundle.scene_file)?;
    // This OBJ's materials: those of every library it names, later libraries first for a
    // name given twice.
    let mut by_name: HashMap<String, u32> = HashMap::new();
    for lib in mtllibs(text.as_bytes()) {
        let rel = relative_path(obj, "mtllib", &join_relative(obj, &lib))?;
        for (name, id) in read_library(bundle, obj, &rel, libraries, materials, warnings)? {
            by_name.insert(name.clone(), *id);
        }
    }
    let mut default_material = || {
        *libraries.default.get_or_insert_with(|| {
            materials.push(MaterialDesc::diffuse("default", Vec3A::splat(DEFAULT_KD)));
            materials.len() as u32 - 1
        })
    };
    let counts = obj::read(
        obj,
        text,
        &|name| by_name.get(name).copied(),
        &mut default_material,
        mesh,
    )?;
    if counts.without_material > 0 {
        warnings.push(format!(
            "{obj}: {} face(s) with no material; using Kd {DEFAULT_KD}",
            counts.without_material
        ));
    }
    for (name, line) in &counts.unknown_materials {
        warnings.push(format!(
            "{obj}:{line}: `usemtl {name}`: no such material in its libraries; using Kd {DEFAULT_KD}"
        ));
    }
    if counts.degenerate > 0 {
        warnings.push(format!(
            "{obj}: dropped {} degenerate (zero-area) triangle(s)",
            counts.degenerate
        ));
    }
    if counts.partial_uvs + counts.partial_normals > 0 {
        warnings.push(format!(
            "{obj}: {} face(s) give texture coordinates and {} normals for only some corners; those faces use none",
            counts.partial_uvs, counts.partial_normals
        ));
    }
    for (key, count, line) in &counts.unsupported {
        warnings.push(format!(
            "{obj}:{line}: `{key}` is not modelled ({count} statement(s)); ignored"
        ));
    }
    Ok(())
}
