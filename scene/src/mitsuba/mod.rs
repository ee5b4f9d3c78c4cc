//! Mitsuba 3 scene files (`.xml`), read into the same [`SceneDescription`] as tessera's own
//! scenes: the `perspective` sensor and its `hdrfilm` and sampler, the `path` or `direct`
//! integrator, shapes (meshes and built-in primitives) with their BSDFs and area emitters, and
//! the emitters at infinity (`envmap`, `constant`, `directional`). `scenes/README.md` ("Mitsuba
//! 3 scenes") lists exactly what is read. Every parameter that is given and not modelled is
//! named in a warning with its file and line.

mod conductors;
mod materials;
mod mesh_files;
mod shapes;
mod xml;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::rc::Rc;

use glam::{DMat4, DVec3, Vec3A};
use tessera_job::{Bundle, RenderSettings};

use crate::description::{
    CameraSpec, EnvironmentDesc, EnvironmentRadiance, MaterialDesc, Mesh, PixelFilter,
    PointLightDesc, SceneDescription, SpotDesc, SunDesc,
};
use crate::error::SceneError;
use xml::{ColorParam, Object, Place};

/// The bundle entry holding the `-D name=value` parameters a scene was submitted with, one
/// `name=value` a line (absent when none were given). Its name cannot be a file's.
pub const DEFINES_FILE: &str = "tessera:defines";

/// Whether a scene file is Mitsuba's (by its extension).
pub fn is_mitsuba(scene_file: &str) -> bool {
    Path::new(scene_file)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"))
}

/// The `-D` parameters a bundle carries.
fn defines_of(bundle: &Bundle) -> Result<Vec<(String, String)>, SceneError> {
    let Some(bytes) = bundle.file(DEFINES_FILE) else {
        return Ok(Vec::new());
    };
    let text = std::str::from_utf8(bytes)
        .map_err(|_| SceneError::new(DEFINES_FILE, "the -D parameters are not UTF-8"))?;
    text.lines()
        .filter(|l| !l.is_empty())
        .map(|l| parse_define(l).map_err(|m| SceneError::new(DEFINES_FILE, m)))
        .collect()
}

/// `name=value` (a `-D` argument).
pub fn parse_define(s: &str) -> Result<(String, String), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("-D {s:?}: expected name=value"))?;
    let valid = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !valid || value.contains('\n') {
        return Err(format!(
            "-D {s:?}: the name must be letters, digits and _, the value one line"
        ));
    }
    Ok((name.to_string(), value.to_string()))
}

/// A file a scene names (`filename`), as a bundle path: relative to the folder of the XML file
/// that names it, else to the scene's folder (Mitsuba's file resolver), whichever `exists`.
fn resolve_file(
    at: &Place,
    name: &str,
    exists: &dyn Fn(&str) -> bool,
) -> Result<String, SceneError> {
    let near = crate::paths::join_relative(&at.file, name);
    let candidates = [near.as_str(), name];
    let mut first = None;
    for c in candidates {
        let path = crate::paths::relative_path(&at.file, "filename", c)
            .map_err(|e| at.error(e.message))?;
        if exists(&path) {
            return Ok(path);
        }
        first.get_or_insert(path);
    }
    Err(at.error(format!(
        "file {name:?} is missing (looked for {})",
        first.expect("a candidate")
    )))
}

/// The files an object of `kind` reads through its `filename`.
const FILE_KINDS: &[&str] = &["obj", "ply", "serialized", "bitmap", "envmap"];

/// Reads a file of the scene's folder from disk by its bundle path; the second argument names
/// who refers to it (for the error).
pub type ReadFromDisk<'a> = dyn Fn(&str, &str) -> Result<Vec<u8>, SceneError> + 'a;

/// Read a Mitsuba scene file and every file it references (includes, meshes, textures, maps)
/// from disk into a bundle, with its `-D` parameters.
pub fn read(
    scene_path: &Path,
    defines: &[(String, String)],
    mut bundle: Bundle,
    read_file: &ReadFromDisk,
) -> Result<Bundle, SceneError> {
    let dir = scene_path.parent().unwrap_or(Path::new("."));
    let main = bundle.scene_file.clone();
    let text = String::from_utf8(bundle.files[&main].clone())
        .map_err(|_| SceneError::new(scene_path.display().to_string(), "not UTF-8 text"))?;
    let mut includes: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    let parsed = {
        let mut read_include = |path: &str, at: &Place| -> Result<Vec<u8>, SceneError> {
            let bytes = read_file(path, &at.to_string())?;
            includes.insert(path.to_string(), bytes.clone());
            Ok(bytes)
        };
        xml::parse(&main, &text, defines, &mut read_include)?
    };
    bundle.files.extend(includes);
    let exists = |p: &str| dir.join(p).is_file();
    for object in all_objects(&parsed.scene) {
        if !FILE_KINDS.contains(&object.kind.as_str()) {
            continue;
        }
        let Some(name) = object.string("filename")? else {
            continue;
        };
        let at = object.place_of("filename").clone();
        let path = resolve_file(&at, name, &exists)?;
        if let std::collections::btree_map::Entry::Vacant(slot) = bundle.files.entry(path) {
            let bytes = read_file(slot.key(), &at.to_string())?;
            slot.insert(bytes);
        }
    }
    if !defines.is_empty() {
        let text: String = defines.iter().map(|(n, v)| format!("{n}={v}\n")).collect();
        bundle
            .files
            .insert(DEFINES_FILE.to_string(), text.into_bytes());
    }
    Ok(bundle)
}

/// Every object of the tree once, parents first.
fn all_objects(root: &Rc<Object>) -> Vec<Rc<Object>> {
    let mut seen: Vec<*const Object> = Vec::new();
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(o) = stack.pop() {
        let p = Rc::as_ptr(&o);
        if seen.contains(&p) {
            continue;
        }
        seen.push(p);
        for (_, c) in o.children.iter().rev() {
            stack.push(c.clone());
        }
        out.push(o);
    }
    out
}

/// Check a Mitsuba scene from its bundle into a description.
pub fn load(bundle: &Bundle) -> Result<SceneDescription, SceneError> {
    let main = bundle.scene_file.as_str();
    let text = std::str::from_utf8(bundle.file(main).unwrap_or_default())
        .map_err(|_| SceneError::new(main, "not UTF-8 text"))?;
    let defines = defines_of(bundle)?;
    let mut read_include = |path: &str, at: &Place| -> Result<Vec<u8>, SceneError> {
        bundle
            .file(path)
            .map(<[u8]>::to_vec)
            .ok_or_else(|| at.error(format!("{path} is missing from the scene bundle")))
    };
    let parsed = xml::parse(main, text, &defines, &mut read_include)?;
    let mut warnings = parsed.warnings;
    let scene = &parsed.scene;
    let exists = |p: &str| bundle.file(p).is_some();

    let sensor = first_of(scene, "sensor", &mut warnings).ok_or_else(|| {
        scene
            .at
            .error("the scene has no <sensor> (tessera renders a perspective camera)")
    })?;
    let film = sensor.children_of("film").next().cloned();
    let (width, height, filter) = film_of(film.as_deref())?;
    let (camera, camera_mirrored) = camera_of(&sensor, width, height, &mut warnings)?;
    let mut settings = RenderSettings::default();
    if let Some(sampler) = sensor.children_of("sampler").next() {
        sampler.mark_used();
        if let Some(spp) = sampler.integer("sample_count")? {
            settings.spp = u32::try_from(spp).ok().filter(|&s| s > 0).ok_or_else(|| {
                sampler
                    .place_of("sample_count")
                    .error(format!("sample_count {spp} must be ≥ 1"))
            })?;
        }
        // Any sampler's samples are unbiased: its kind, seed and jitter change only the noise.
        for quiet in ["seed", "jitter", "strength"] {
            let _ = sampler.prop_is_given(quiet);
        }
    } else {
        settings.spp = 4;
    }
    let hide_emitters = integrator_of(scene, &mut settings, &mut warnings)?;
    settings
        .validate()
        .map_err(|e| scene.at.error(format!("{}: {}", e.field, e.message)))?;

    let mut mesh = Mesh::default();
    let mut materials: Vec<MaterialDesc> = Vec::new();
    let mut by_key: HashMap<(usize, [u32; 3]), u32> = HashMap::new();
    let mut tessellated = 0usize;
    let mut dropped = 0usize;
    let resolve = |o: &Object, name: &str| resolve_file(o.place_of("filename"), name, &exists);
    for shape in scene.children_of("shape") {
        shape.mark_used();
        let Some(triangles) = shape_triangles(shape, bundle, &resolve, &mut warnings)? else {
            continue;
        };
        if shape.kind == "sphere" {
            tessellated += 1;
        }
        let mut to_world = shape.transform("to_world")?.unwrap_or(DMat4::IDENTITY);
        if shape.kind == "sphere" {
            to_world *= shapes::sphere_placement(shape)?;
        }
        let flip = shape.boolean_or("flip_normals", false)?;
        let face_normals = shape.boolean_or("face_normals", false)?;
        let radiance = area_radiance(shape)?;
        let bsdf = shape.children_of("bsdf").next().cloned();
        let key = (
            bsdf.as_ref().map_or(0, |b| Rc::as_ptr(b) as usize),
            radiance.to_array().map(f32::to_bits),
        );
        let id = match by_key.get(&key) {
            Some(&id) => id,
            None => {
                let mut m = materials::material(bsdf.as_ref(), &resolve, &mut warnings)?;
                if radiance.max_element() > 0.0 {
                    if bsdf.is_none() {
                        // Mitsuba's default BSDF of an emitter is black (src/render/shape.cpp).
                        m.kd = Vec3A::ZERO;
                    }
                    m.ke = radiance;
                    m.name = shape
                        .id
                        .clone()
                        .unwrap_or_else(|| format!("{} emitter", m.name));
                }
                materials.push(m);
                let id = materials.len() as u32 - 1;
                by_key.insert(key, id);
                id
            }
        };
        dropped += shapes::append(&mut mesh, &triangles, to_world, flip, face_normals, id);
        if mesh.triangles.len() > crate::config::MAX_TRIANGLES {
            return Err(shape.at.error(format!(
                "the scene has more than the {}-triangle limit",
                crate::config::MAX_TRIANGLES
            )));
        }
    }
    if tessellated > 0 {
        warnings.push(format!(
            "{main}: {tessellated} sphere(s) tessellated into {} triangles each (tessera has no analytic sphere yet): silhouettes and areas differ from Mitsuba's by about 1e-4 of the radius",
            shapes::built_in_sphere_triangles()
        ));
    }
    if dropped > 0 {
        warnings.push(format!(
            "{main}: dropped {dropped} degenerate (zero-area) triangle(s)"
        ));
    }
    if mesh.triangles.is_empty() {
        return Err(scene
            .at
            .error("the scene has no triangles (no shape tessera reads)"));
    }
    for m in &materials {
        for t in m.textures() {
            crate::checks::check_texture(bundle, main, t)?;
        }
    }
    let (environment, suns, points) =
        lights_at_infinity(scene, hide_emitters, &exists, &mut warnings)?;
    if let Some(EnvironmentDesc {
        radiance: EnvironmentRadiance::Map { file },
        ..
    }) = &environment
    {
        crate::checks::check_map(bundle, main, file)?;
    }
    for object in all_objects(scene) {
        if !object.is_used() {
            continue;
        }
        for (name, at) in object.unused() {
            warnings.push(format!(
                "{at}: {}: parameter `{name}` is not modelled; ignored",
                object.what()
            ));
        }
    }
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
        points,
        animation: None,
        filter,
        hide_emitters,
        camera_mirrored,
        warnings,
    };
    if !description.has_light() {
        description.warnings.push(format!(
            "{main}: no light tessera models (no area emitter, envmap, constant or directional): the image will be black"
        ));
    }
    Ok(description)
}

/// The first child of `tag`; a warning names any other.
fn first_of(scene: &Object, tag: &str, warnings: &mut Vec<String>) -> Option<Rc<Object>> {
    let mut all = scene.children_of(tag);
    let first = all.next().cloned();
    for other in all {
        warnings.push(format!(
            "{}: a second <{tag}> is not rendered (tessera renders the first)",
            other.at
        ));
    }
    if let Some(f) = &first {
        f.mark_used();
    }
    first
}

/// The film's size and its pixel filter.
fn film_of(film: Option<&Object>) -> Result<(u32, u32, PixelFilter), SceneError> {
    let Some(film) = film else {
        return Ok((768, 576, PixelFilter::gaussian(0.5)));
    };
    film.mark_used();
    if film.kind != "hdrfilm" {
        return Err(film.at.error(format!(
            "film {:?}: tessera renders an hdrfilm (an OpenEXR of linear RGB)",
            film.kind
        )));
    }
    let side = |name: &str, default: i64| -> Result<u32, SceneError> {
        let v = film.integer(name)?.unwrap_or(default);
        u32::try_from(v)
            .ok()
            .filter(|&s| (1..=crate::config::MAX_FILM_SIDE as u32).contains(&s))
            .ok_or_else(|| {
                film.place_of(name).error(format!(
                    "{name} {v} must be in 1..={}",
                    crate::config::MAX_FILM_SIDE
                ))
            })
    };
    let (width, height) = (side("width", 768)?, side("height", 576)?);
    if width as u64 * height as u64 > crate::config::MAX_PIXELS {
        return Err(film.at.error(format!(
            "{width}x{height} is more than the {}-pixel limit",
            crate::config::MAX_PIXELS
        )));
    }
    // The output is always tessera's OpenEXR of linear RGB.
    for quiet in ["file_format", "pixel_format", "component_format"] {
        let _ = film.prop_is_given(quiet);
    }
    let filter = match film.children_of("rfilter").next() {
        None => PixelFilter::gaussian(0.5),
        Some(f) => {
            f.mark_used();
            let positive = |name: &str, default: f64| -> Result<f32, SceneError> {
                let v = f.float_or(name, default)?;
                if !(v > 0.0 && v < 16.0) {
                    return Err(f
                        .place_of(name)
                        .error(format!("{name} {v} must be in (0, 16)")));
                }
                Ok(v as f32)
            };
            match f.kind.as_str() {
                "box" => {
                    let r = f.float_or("radius", 0.5)?;
                    if r != 0.5 {
                        return Err(f.place_of("radius").error(
                            "a box filter of radius other than 0.5 is not modelled (use tent or gaussian)",
                        ));
                    }
                    PixelFilter::Box
                }
                "tent" => PixelFilter::tent(positive("radius", 1.0)?),
                "gaussian" => PixelFilter::gaussian(positive("stddev", 0.5)?),
                other => {
                    return Err(f.at.error(format!(
                        "rfilter {other:?} is not modelled (box, tent and gaussian are)"
                    )));
                }
            }
        }
    };
    Ok((width, height, filter))
}

/// The `perspective` sensor as a look-at camera with a vertical field of view.
fn camera_of(
    sensor: &Object,
    width: u32,
    height: u32,
    warnings: &mut Vec<String>,
) -> Result<(CameraSpec, bool), SceneError> {
    match sensor.kind.as_str() {
        "perspective" => {}
        "thinlens" => warnings.push(format!(
            "{}: sensor thinlens: depth of field is not modelled: it renders as a pinhole (perspective)",
            sensor.at
        )),
        other => {
            return Err(sensor.at.error(format!(
                "sensor {other:?}: tessera renders a perspective camera"
            )));
        }
    }
    for lens in ["aperture_radius", "focus_distance"] {
        let _ = sensor.prop_is_given(lens);
    }
    let aspect = width as f64 / height as f64;
    let fov = match sensor.float("fov")? {
        Some(f) => f,
        None => {
            let focal = match sensor.string("focal_length")? {
                None => 50.0,
                Some(s) => s
                    .trim()
                    .trim_end_matches("mm")
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|f| *f > 0.0)
                    .ok_or_else(|| {
                        sensor.place_of("focal_length").error(format!(
                            "focal_length {s:?}: expected millimetres, e.g. 50mm"
                        ))
                    })?,
            };
            // A 36 × 24 mm film's diagonal.
            let fov = 2.0 * (36f64.hypot(24.0) / (2.0 * focal)).atan().to_degrees();
            return finish_camera(sensor, fov, "diagonal", aspect);
        }
    };
    let axis = sensor
        .string("fov_axis")?
        .unwrap_or("x")
        .to_ascii_lowercase();
    finish_camera(sensor, fov, &axis, aspect)
}

fn finish_camera(
    sensor: &Object,
    fov: f64,
    axis: &str,
    aspect: f64,
) -> Result<(CameraSpec, bool), SceneError> {
    if !(fov > 0.0 && fov < 180.0) {
        return Err(sensor
            .place_of("fov")
            .error(format!("fov {fov} must be in (0, 180) degrees")));
    }
    let half = (fov.to_radians() / 2.0).tan();
    // tan(fov_x / 2), as Mitsuba's `parse_fov` (src/render/sensor.cpp).
    let tan_x = match axis {
        "x" => half,
        "y" => half * aspect,
        "diagonal" => half / (1.0 + 1.0 / (aspect * aspect)).sqrt(),
        "smaller" if aspect > 1.0 => half * aspect,
        "smaller" => half,
        "larger" if aspect > 1.0 => half,
        "larger" => half * aspect,
        other => {
            return Err(sensor.place_of("fov_axis").error(format!(
                "fov_axis {other:?}: Mitsuba's are x, y, diagonal, smaller and larger"
            )));
        }
    };
    let vfov = (2.0 * (tan_x / aspect).atan()).to_degrees();
    let m = sensor.transform("to_world")?.unwrap_or(DMat4::IDENTITY);
    let eye = m.transform_point3(DVec3::ZERO);
    let dir = m.transform_vector3(DVec3::Z);
    let up = m.transform_vector3(DVec3::Y);
    let left = m.transform_vector3(DVec3::X);
    let rows = m.transpose();
    let orthonormal = (0..3).all(|i| {
        (0..3).all(|j| {
            let d = rows.col(i).truncate().dot(rows.col(j).truncate());
            (d - if i == j { 1.0 } else { 0.0 }).abs() <= 1e-3
        })
    });
    if !orthonormal {
        return Err(sensor.place_of("to_world").error(
            "the camera's to_world scales (Mitsuba refuses scale factors in a camera-to-world transform)",
        ));
    }
    // A negative determinant (`<scale x="-1"/>`) mirrors Mitsuba's image left to right.
    let mirrored = up.cross(dir).dot(left) < 0.0;
    let f = |v: DVec3| Vec3A::new(v.x as f32, v.y as f32, v.z as f32);
    let spec = CameraSpec {
        eye: f(eye),
        target: f(eye + dir),
        up: f(up),
        vfov: vfov as f32,
    };
    if !spec.eye.is_finite() {
        return Err(sensor
            .place_of("to_world")
            .error("the camera's position is beyond single precision"));
    }
    crate::animation::check_camera(&spec).map_err(|(field, why)| {
        sensor
            .place_of("to_world")
            .error(format!("the camera's {field}: {why}"))
    })?;
    Ok((spec, mirrored))
}

/// The integrator's settings; returns `hide_emitters`.
fn integrator_of(
    scene: &Object,
    settings: &mut RenderSettings,
    warnings: &mut Vec<String>,
) -> Result<bool, SceneError> {
    let Some(i) = first_of(scene, "integrator", warnings) else {
        return Ok(false);
    };
    let max_depth = |i: &Object| -> Result<Option<u32>, SceneError> {
        match i.integer("max_depth")? {
            None | Some(-1) => Ok(None),
            Some(d) if d >= 1 => Ok(Some(u32::try_from(d).unwrap_or(u32::MAX))),
            Some(d) => Err(i.place_of("max_depth").error(format!(
                "max_depth {d}: tessera renders with −1 (unbounded) or ≥ 1"
            ))),
        }
    };
    match i.kind.as_str() {
        "path" => {
            settings.max_depth = max_depth(&i)?;
            // Russian roulette's start changes only the noise (tessera's own roulette is used).
            let _ = i.prop_is_given("rr_depth");
        }
        "direct" => {
            // Emitted light seen directly plus one bounce of direct light: a path of at most 2
            // segments; the numbers of emitter and BSDF samples change only the noise.
            settings.max_depth = Some(2);
            for quiet in ["emitter_samples", "bsdf_samples", "shading_samples"] {
                let _ = i.prop_is_given(quiet);
            }
        }
        other => warnings.push(format!(
            "{}: integrator {other:?} is not modelled: tessera renders the path integrator",
            i.at
        )),
    }
    let hide = i.boolean_or("hide_emitters", false)?;
    Ok(hide)
}

/// A shape's triangles in its local space (`None`, with a warning, for one not modelled).
fn shape_triangles(
    shape: &Object,
    bundle: &Bundle,
    resolve: &dyn Fn(&Object, &str) -> Result<String, SceneError>,
    warnings: &mut Vec<String>,
) -> Result<Option<shapes::Triangles>, SceneError> {
    if let Some(t) = shapes::built_in(shape)? {
        return Ok(Some(t));
    }
    let file = |shape: &Object| -> Result<(String, &[u8]), SceneError> {
        let name = shape.string("filename")?.ok_or_else(|| {
            shape
                .at
                .error(format!("shape {:?} needs a filename", shape.kind))
        })?;
        let path = resolve(shape, name)?;
        let bytes = bundle.file(&path).ok_or_else(|| {
            shape
                .place_of("filename")
                .error(format!("{path} is missing from the scene bundle"))
        })?;
        Ok((path, bytes))
    };
    let t = match shape.kind.as_str() {
        "obj" => {
            let (path, bytes) = file(shape)?;
            let text =
                std::str::from_utf8(bytes).map_err(|_| SceneError::new(&path, "not UTF-8 text"))?;
            shapes::obj(&path, text, shape.boolean_or("flip_tex_coords", true)?)?
        }
        "ply" => {
            let (path, bytes) = file(shape)?;
            let mut t = mesh_files::ply(&path, bytes)?;
            if shape.boolean_or("flip_tex_coords", false)? {
                t.uvs.iter_mut().for_each(|uv| uv[1] = 1.0 - uv[1]);
            }
            t
        }
        "serialized" => {
            let (path, bytes) = file(shape)?;
            let index = shape.integer("shape_index")?.unwrap_or(0);
            let index = u32::try_from(index).map_err(|_| {
                shape
                    .place_of("shape_index")
                    .error(format!("shape_index {index} must be ≥ 0"))
            })?;
            mesh_files::serialized(&path, bytes, index)?
        }
        other => {
            warnings.push(format!(
                "{}: shape {other:?} is not modelled: it is left out of the scene",
                shape.at
            ));
            return Ok(None);
        }
    };
    Ok(Some(t))
}

fn constant(c: ColorParam, o: &Object, name: &str) -> Result<Vec3A, SceneError> {
    match c {
        ColorParam::Constant(c) => {
            let v = Vec3A::new(c[0] as f32, c[1] as f32, c[2] as f32);
            if !(v.min_element() >= 0.0 && v.is_finite()) {
                return Err(o
                    .place_of(name)
                    .error(format!("{name}: {c:?} must be finite and ≥ 0")));
            }
            Ok(v)
        }
        ColorParam::Texture(t) => Err(t.at.error(format!(
            "{} {:?}: a texture on {name} is not modelled (give a constant)",
            o.tag, o.kind
        ))),
    }
}

/// The radiance of a shape's `area` emitter (zero without one).
fn area_radiance(shape: &Object) -> Result<Vec3A, SceneError> {
    let Some(e) = shape.children_of("emitter").next() else {
        return Ok(Vec3A::ZERO);
    };
    e.mark_used();
    if e.kind != "area" {
        return Err(e.at.error(format!(
            "emitter {:?} inside a shape: a shape's emitter is an area light",
            e.kind
        )));
    }
    match e.emitted_color("radiance")? {
        None => Ok(Vec3A::ONE),
        Some(c) => constant(c, e, "radiance"),
    }
}

/// The top-level emitters: an environment (`envmap` or `constant`), `directional` suns, and
/// `point` and `spot` lights.
#[allow(clippy::type_complexity)]
fn lights_at_infinity(
    scene: &Object,
    hide_emitters: bool,
    exists: &dyn Fn(&str) -> bool,
    warnings: &mut Vec<String>,
) -> Result<(Option<EnvironmentDesc>, Vec<SunDesc>, Vec<PointLightDesc>), SceneError> {
    let mut environment: Option<EnvironmentDesc> = None;
    let mut suns = Vec::new();
    let mut points = Vec::new();
    for e in scene.children_of("emitter") {
        e.mark_used();
        let env = match e.kind.as_str() {
            "envmap" => {
                let name = e
                    .string("filename")?
                    .ok_or_else(|| e.at.error("envmap needs a filename"))?;
                let file = resolve_file(e.place_of("filename"), name, exists)?;
                let scale = e.float_or("scale", 1.0)?;
                if !(scale >= 0.0 && (scale as f32).is_finite()) {
                    return Err(e
                        .place_of("scale")
                        .error(format!("scale {scale} must be ≥ 0")));
                }
                let rotate_y = rotation_about_y(e)?;
                Some(EnvironmentDesc {
                    radiance: EnvironmentRadiance::Map { file },
                    scale: scale as f32,
                    rotate_y,
                    visible: !hide_emitters,
                })
            }
            "constant" => {
                let radiance = match e.emitted_color("radiance")? {
                    None => Vec3A::ONE,
                    Some(c) => constant(c, e, "radiance")?,
                };
                Some(EnvironmentDesc {
                    radiance: EnvironmentRadiance::Constant(radiance),
                    scale: 1.0,
                    rotate_y: 0.0,
                    visible: !hide_emitters,
                })
            }
            "directional" => {
                let travels = match e.vector("direction")? {
                    Some(d) => d,
                    None => e
                        .transform("to_world")?
                        .unwrap_or(DMat4::IDENTITY)
                        .transform_vector3(DVec3::Z),
                };
                let Some(d) = travels.try_normalize() else {
                    return Err(e.place_of("direction").error("direction must not be zero"));
                };
                let irradiance = match e.emitted_color("irradiance")? {
                    None => Vec3A::ONE,
                    Some(c) => constant(c, e, "irradiance")?,
                };
                suns.push(SunDesc {
                    direction: Vec3A::new(-d.x as f32, -d.y as f32, -d.z as f32),
                    irradiance,
                    angle: 0.0,
                });
                None
            }
            "point" | "spot" => {
                points.push(point_light(e, warnings)?);
                None
            }
            "projector" | "directionalarea" | "sunsky" => {
                warnings.push(format!(
                    "{}: emitter {:?} is not modelled: the scene renders without its light",
                    e.at, e.kind
                ));
                None
            }
            "area" => {
                return Err(e.at.error("an area emitter must be inside a <shape>"));
            }
            other => {
                warnings.push(format!(
                    "{}: emitter {other:?} is not modelled: the scene renders without its light",
                    e.at
                ));
                None
            }
        };
        if let Some(env) = env {
            if environment.is_some() {
                warnings.push(format!(
                    "{}: a second environment emitter is not modelled: only the first lights the scene",
                    e.at
                ));
            } else {
                environment = Some(env);
            }
        }
    }
    Ok((environment, suns, points))
}

/// A `point` (`position` or `to_world`, `intensity`) or a `spot` (`to_world`: it shines along
/// its local +z; `intensity`, `cutoff_angle` 20°, `beam_width` ¾ of it).
fn point_light(e: &Object, warnings: &mut Vec<String>) -> Result<PointLightDesc, SceneError> {
    let to_world = e.transform("to_world")?.unwrap_or(DMat4::IDENTITY);
    let position = match (e.kind.as_str(), e.vector("position")?) {
        ("point", Some(p)) => p,
        _ => to_world.transform_point3(DVec3::ZERO),
    };
    let intensity = match e.emitted_color("intensity")? {
        None => Vec3A::ONE,
        Some(c) => constant(c, e, "intensity")?,
    };
    let f = |v: DVec3| Vec3A::new(v.x as f32, v.y as f32, v.z as f32);
    if !f(position).is_finite() {
        return Err(e
            .at
            .error("the light's position is beyond single precision"));
    }
    let spot = if e.kind == "spot" {
        let cutoff = e.float_or("cutoff_angle", 20.0)?;
        let beam = e.float_or("beam_width", cutoff * 0.75)?;
        if !(cutoff > 0.0 && cutoff < 180.0 && beam > 0.0 && beam <= cutoff) {
            return Err(e.place_of("cutoff_angle").error(format!(
                "spot: beam_width {beam} and cutoff_angle {cutoff} must satisfy 0 < beam_width ≤ cutoff_angle < 180"
            )));
        }
        if let Some(t) = e.child("texture") {
            t.mark_used();
            warnings.push(format!(
                "{}: a spot light's texture is not modelled: it shines uniformly",
                t.at
            ));
        }
        let axis = to_world
            .transform_vector3(DVec3::Z)
            .try_normalize()
            .ok_or_else(|| {
                e.place_of("to_world")
                    .error("spot: to_world collapses its axis")
            })?;
        Some(SpotDesc {
            axis: f(axis),
            beam_width: beam as f32,
            cutoff_angle: cutoff as f32,
        })
    } else {
        None
    };
    Ok(PointLightDesc {
        position: f(position),
        intensity,
        spot,
    })
}

/// An envmap's `to_world` as degrees about +y (the rotations tessera's environment models).
fn rotation_about_y(e: &Object) -> Result<f32, SceneError> {
    let Some(m) = e.transform("to_world")? else {
        return Ok(0.0);
    };
    // The image of +x under a rotation about +y by θ is (cos θ, 0, −sin θ).
    let x = m.transform_vector3(DVec3::X);
    let angle = (-x.z).atan2(x.x);
    let r = DMat4::from_rotation_y(angle);
    let off = (m - r)
        .to_cols_array()
        .iter()
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    if off > 1e-4 {
        return Err(e
            .place_of("to_world")
            .error("an envmap's to_world other than a rotation about +y is not modelled"));
    }
    Ok(angle.to_degrees() as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bundle(files: &[(&str, &str)]) -> Bundle {
        Bundle {
            name: "t".into(),
            scene_file: files[0].0.into(),
            files: files
                .iter()
                .map(|(n, t)| (n.to_string(), t.as_bytes().to_vec()))
                .collect(),
        }
    }

    const SENSOR: &str = r#"<sensor type="perspective"><float name="fov" value="90"/>
        <transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="200"/><integer name="height" value="100"/>
        <rfilter type="box"/></film></sensor>"#;

    fn scene(body: &str) -> Result<SceneDescription, SceneError> {
        let text = format!("<scene version=\"3.0.0\">\n{SENSOR}\n{body}\n</scene>");
        load(&bundle(&[("s.xml", &text)]))
    }

    #[test]
    fn shapes_emitters_and_defaults_become_the_description() {
        let d = scene(
            r#"<shape type="rectangle"><emitter type="area"><spectrum name="radiance" value="2"/></emitter></shape>
            <shape type="cube"><bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.4, 0.6"/></bsdf></bsdf></shape>
            <shape type="disk"><boolean name="flip_normals" value="true"/></shape>
            <emitter type="point"><point name="position" x="1" y="2" z="3"/><rgb name="intensity" value="5"/></emitter>
            <emitter type="spot"><transform name="to_world"><lookat origin="0, 4, 0" target="0, 0, 0" up="0, 0, 1"/></transform></emitter>
            <emitter type="directional"><vector name="direction" x="0" y="-1" z="0"/></emitter>
            <integrator type="direct"/>"#,
        )
        .unwrap();
        assert_eq!((d.width, d.height), (200, 100));
        assert_eq!(d.filter, PixelFilter::Box);
        // fov 90 along x at aspect 2: tan(vfov/2) = 1/2.
        assert!((d.camera.vfov - 2.0 * 0.5f32.atan().to_degrees()).abs() < 1e-4);
        assert_eq!(d.mesh.triangles.len(), 2 + 12 + 256);
        // The emitter: Mitsuba's default BSDF of an emitter is black; a uniform spectrum's RGB.
        let e = &d.materials[d.mesh.material_of[0] as usize];
        assert_eq!(e.kd, Vec3A::ZERO);
        assert!((e.ke - Vec3A::new(2.409588, 1.896582, 1.817832)).length() < 1e-5);
        let cube = &d.materials[d.mesh.material_of[2] as usize];
        assert!(cube.two_sided && cube.kd == Vec3A::new(0.2, 0.4, 0.6));
        let disk = &d.materials[d.mesh.material_of[14] as usize];
        assert!(!disk.two_sided && disk.kd == Vec3A::splat(0.5));
        // The flipped disk faces −z: its first triangle's winding is reversed.
        let [a, b, c] = d.mesh.vertices(14);
        assert!(crate::unfused::cross(b - a, c - a).z < 0.0);
        assert_eq!(d.points.len(), 2);
        assert_eq!(d.points[0].position, Vec3A::new(1.0, 2.0, 3.0));
        assert_eq!(d.points[0].intensity, Vec3A::splat(5.0));
        let spot = d.points[1].spot.unwrap();
        assert!((spot.axis - Vec3A::new(0.0, -1.0, 0.0)).length() < 1e-6);
        assert_eq!((spot.cutoff_angle, spot.beam_width), (20.0, 15.0));
        assert_eq!(d.suns[0].direction, Vec3A::Y, "towards the light");
        assert_eq!(d.settings.max_depth, Some(2), "direct: two segments");
        assert!(!d.camera_mirrored && !d.hide_emitters);
    }

    #[test]
    fn what_is_not_modelled_is_named_with_its_line() {
        let d = scene(
            "<shape type=\"cube\">\n<float name=\"mystery\" value=\"1\"/></shape>\n<shape type=\"cylinder\"/>\n<emitter type=\"constant\"/>\n<shape type=\"cube\"><bsdf type=\"hair\"/></shape>",
        )
        .unwrap();
        let all = d.warnings.join("\n");
        assert!(
            all.contains("s.xml:7: shape \"cube\": parameter `mystery` is not modelled"),
            "{all}"
        );
        assert!(
            all.contains("s.xml:8: shape \"cylinder\" is not modelled"),
            "{all}"
        );
        assert!(
            all.contains("s.xml:10: bsdf \"hair\" is not modelled"),
            "{all}"
        );
    }

    #[test]
    fn bad_input_is_an_error_naming_file_and_line() {
        let e =
            scene("<shape type=\"obj\">\n<string name=\"filename\" value=\"nope.obj\"/></shape>")
                .unwrap_err();
        assert_eq!((e.file.as_str(), e.line), ("s.xml", Some(7)), "{e}");
        let e = load(&bundle(&[(
            "s.xml",
            "<scene version=\"3.0.0\"><shape type=\"cube\"/></scene>",
        )]))
        .unwrap_err();
        assert!(e.message.contains("no <sensor>"), "{e}");
        let e = scene("<integrator type=\"path\">\n<integer name=\"max_depth\" value=\"0\"/></integrator><shape type=\"cube\"/>").unwrap_err();
        assert_eq!(e.line, Some(7), "{e}");
        let e = scene("<shape type=\"cube\"><bsdf type=\"roughconductor\">\n<string name=\"distribution\" value=\"phong\"/></bsdf></shape>").unwrap_err();
        assert!(
            e.message.contains("beckmann and ggx") && e.line == Some(7),
            "{e}"
        );
        let e = scene("<shape type=\"cube\"><bsdf type=\"conductor\"><string name=\"material\" value=\"Unobtainium\"/></bsdf></shape>").unwrap_err();
        assert!(e.message.contains("named conductors"), "{e}");
    }

    #[test]
    fn a_mirroring_camera_and_hidden_emitters_are_kept() {
        let text = SENSOR.replace("<lookat", "<scale x=\"-1\"/><lookat");
        let xml = format!(
            "<scene version=\"3.0.0\">{text}<integrator type=\"path\"><boolean name=\"hide_emitters\" value=\"true\"/></integrator><shape type=\"cube\"/><emitter type=\"constant\"/></scene>"
        );
        let d = load(&bundle(&[("s.xml", &xml)])).unwrap();
        assert!(d.camera_mirrored && d.hide_emitters);
        assert!(!d.environment.unwrap().visible);
    }

    #[test]
    fn gaussian_and_tent_filters_are_mitsubas_discretised_profiles() {
        let PixelFilter::Steps { radius, values } = PixelFilter::gaussian(0.5) else {
            panic!()
        };
        assert_eq!(radius, 2.0);
        // Mitsuba: eval_discretized(0.5) = eval(2 · 7 / 31) = 0.66496.
        assert!((values[7] - 0.66496).abs() < 2e-3, "{}", values[7]);
        let PixelFilter::Steps { values, .. } = PixelFilter::tent(1.0) else {
            panic!()
        };
        assert!((values[15] - 0.51613).abs() < 1e-4, "{}", values[15]);
    }
}
