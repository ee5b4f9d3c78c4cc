//! From a bundle to a [`SceneDescription`]: the scene file's fields, the OBJ meshes (through
//! `tobj`, polygons triangulated) and their MTL materials, each checked with an error that
//! names the file and the line or field.

use std::cell::RefCell;
use std::io::Cursor;
use std::path::Path;

use glam::Vec3A;

use tessera_job::bundle::MAX_BUNDLE_BYTES;

use crate::bundle::{join_relative, relative_path};
use crate::config::{self, MAX_PIXELS, MAX_TRIANGLES, SceneFile};
use tessera_job::Bundle;

use crate::description::{CameraSpec, MaterialDesc, Mesh, SceneDescription, is_degenerate};
use crate::error::SceneError;

/// Reflectance of faces with no material, or of a material with no `Kd`.
pub const DEFAULT_KD: f32 = 0.5;

/// Parse and check a scene from its bundle; user errors name file and line or field.
pub fn load(bundle: &Bundle) -> Result<SceneDescription, SceneError> {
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
    let camera = camera(file, &scene_file)?;
    let settings = scene_file.render.settings(file)?;

    let mut materials: Vec<MaterialDesc> = Vec::new();
    let mut mesh = Mesh::default();
    for (i, m) in scene_file.mesh.iter().enumerate() {
        let field = format!("[[mesh]] #{} obj", i + 1);
        let obj = relative_path(file, &field, &m.obj)?;
        load_obj(bundle, &obj, &mut materials, &mut mesh, &mut warnings)?;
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
    if !materials.iter().any(MaterialDesc::is_emissive) {
        warnings.push(format!(
            "{file}: no emitter (no material with Ke > 0): the image will be black"
        ));
    }
    Ok(SceneDescription {
        name: bundle.name.clone(),
        camera,
        width,
        height,
        settings,
        mesh,
        materials,
        warnings,
    })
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

fn camera(file: &str, s: &SceneFile) -> Result<CameraSpec, SceneError> {
    let eye = config::vec3(file, "[camera].eye", s.camera.eye)?;
    let target = config::vec3(file, "[camera].target", s.camera.target)?;
    let up = config::vec3(file, "[camera].up", s.camera.up)?;
    let vfov = config::finite(file, "[camera].vfov", s.camera.vfov)?;
    let forward = target - eye;
    if !(forward.length() > 0.0) || !forward.length().is_finite() {
        return Err(SceneError::new(
            file,
            "[camera].target: must differ from [camera].eye",
        ));
    }
    if !(up.length() > 0.0) || forward.normalize().cross(up.normalize()).length() < 1e-6 {
        return Err(SceneError::new(
            file,
            "[camera].up: must be non-zero and not parallel to target − eye",
        ));
    }
    if !(vfov > 0.0 && vfov < 180.0) {
        return Err(SceneError::new(
            file,
            format!("[camera].vfov: {vfov} must be in (0, 180) degrees"),
        ));
    }
    Ok(CameraSpec {
        eye,
        target,
        up,
        vfov,
    })
}

/// Check what `tobj` would accept silently or reject without a line number: every vertex has
/// three finite coordinates, every face at least three vertices defined before it.
fn check_obj_text(file: &str, text: &str) -> Result<(), SceneError> {
    let mut vertices: i64 = 0;
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                for axis in ["x", "y", "z"] {
                    let w = words.next().ok_or_else(|| {
                        SceneError::at(file, n, format!("vertex has no {axis} coordinate"))
                    })?;
                    let v: f32 = w.parse().map_err(|_| {
                        SceneError::at(
                            file,
                            n,
                            format!("vertex {axis} coordinate {w:?} is not a number"),
                        )
                    })?;
                    if !v.is_finite() {
                        return Err(SceneError::at(
                            file,
                            n,
                            format!("vertex {axis} coordinate {w} is not finite"),
                        ));
                    }
                }
                vertices += 1;
            }
            Some("f") => {
                let mut count = 0;
                for w in words {
                    count += 1;
                    let index = w.split('/').next().unwrap_or("");
                    let k: i64 = index.parse().map_err(|_| {
                        SceneError::at(file, n, format!("face vertex {w:?} is not an index"))
                    })?;
                    if k == 0 || k > vertices || k < -vertices {
                        return Err(SceneError::at(
                            file,
                            n,
                            format!(
                                "face refers to vertex {k}, but {vertices} vertices are defined before it"
                            ),
                        ));
                    }
                }
                if count < 3 {
                    return Err(SceneError::at(
                        file,
                        n,
                        format!("a face needs at least 3 vertices, this one has {count}"),
                    ));
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// Check what `tobj` would panic on or misread in an MTL text: each colour statement (`Ka`,
/// `Kd`, `Ks`, `Ke`) needs three numbers (tobj 4.0.5 panics on fewer).
fn check_mtl_text(file: &str, text: &str) -> Result<(), SceneError> {
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if let Some("Ka" | "Kd" | "Ks" | "Ke") = words.next() {
            let values: Vec<&str> = words.collect();
            if values.len() < 3 || values[..3].iter().any(|v| v.parse::<f32>().is_err()) {
                return Err(SceneError::at(
                    file,
                    i + 1,
                    format!("`{}` needs three numbers (r g b)", line.trim()),
                ));
            }
        }
    }
    Ok(())
}

/// The 1-based line of statement `key` of material `material` in an MTL text, if present.
fn mtl_line(text: &str, material: &str, key: &str) -> Option<usize> {
    let mut current = None;
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("newmtl") => current = words.next(),
            Some(k) if k == key && current == Some(material) => return Some(i + 1),
            _ => {}
        }
    }
    None
}

/// One warning per MTL statement that would change appearance but is not modelled.
fn unmodelled_statements(file: &str, text: &str, warnings: &mut Vec<String>) {
    let mut material = String::new();
    for (i, line) in text.lines().enumerate() {
        let statement = line.trim();
        let mut words = statement.split_whitespace();
        let Some(key) = words.next() else { continue };
        let values: Vec<f32> = words.filter_map(|w| w.parse().ok()).collect();
        let first = values.first().copied();
        let any_nonzero = values.iter().any(|v| *v != 0.0);
        let unmodelled = match key {
            "newmtl" => {
                material = statement["newmtl".len()..].trim().to_string();
                false
            }
            "Ks" | "Ns" | "Tf" => any_nonzero,
            "Ni" => first.is_some_and(|v| v != 1.0),
            "d" => first.is_some_and(|v| v < 1.0),
            "Tr" => first.is_some_and(|v| v > 0.0),
            "illum" => first.is_some_and(|v| v >= 3.0),
            "bump" | "disp" | "decal" | "refl" | "norm" | "Pr" | "Pm" | "Ps" | "Pc" | "Pcr"
            | "aniso" | "anisor" => true,
            k => k.starts_with("map_"),
        };
        if unmodelled {
            warnings.push(format!(
                "{file}:{}: material '{material}': `{statement}` is not modelled (only Kd and Ke are); ignored",
                i + 1
            ));
        }
    }
}

fn load_obj(
    bundle: &Bundle,
    obj: &str,
    materials: &mut Vec<MaterialDesc>,
    out: &mut Mesh,
    warnings: &mut Vec<String>,
) -> Result<(), SceneError> {
    let text = text_of(bundle, obj, &bundle.scene_file)?;
    check_obj_text(obj, text)?;

    // tobj asks for each `mtllib` by the name written in the OBJ; resolve it in the bundle.
    let mtl_files: RefCell<Vec<(String, String)>> = RefCell::new(Vec::new());
    let mtl_error: RefCell<Option<SceneError>> = RefCell::new(None);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // tobj is third-party code fed user input: a panic in it becomes an error, never a crash.
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        tobj::load_obj_buf(&mut Cursor::new(text.as_bytes()), &options, |p: &Path| {
            let name = join_relative(obj, &p.to_string_lossy());
            let resolved = relative_path(obj, "mtllib", &name).and_then(|rel| {
                let t = text_of(bundle, &rel, obj)?;
                check_mtl_text(&rel, t)?;
                Ok((rel, t.to_string()))
            });
            match resolved {
                Ok((rel, t)) => {
                    let result = tobj::load_mtl_buf(&mut Cursor::new(t.as_bytes()));
                    if let Err(e) = &result {
                        *mtl_error.borrow_mut() = Some(SceneError::new(
                            &rel,
                            format!("cannot parse the material library: {e}"),
                        ));
                    }
                    mtl_files.borrow_mut().push((rel, t));
                    result
                }
                Err(e) => {
                    *mtl_error.borrow_mut() = Some(e);
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        })
    }))
    .map_err(|_| {
        SceneError::new(
            obj,
            "the OBJ/MTL reader failed on this file (malformed input)",
        )
    })?;
    let (models, obj_materials) =
        loaded.map_err(|e| SceneError::new(obj, format!("cannot load the OBJ: {e}")))?;
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let obj_materials = obj_materials
        .map_err(|e| SceneError::new(obj, format!("cannot load its materials: {e}")))?;
    let mtl_files = mtl_files.into_inner();
    let locate = |material: &str, key: &str| -> SceneError {
        for (file, t) in &mtl_files {
            if let Some(line) = mtl_line(t, material, key) {
                return SceneError::at(file, line, "");
            }
        }
        SceneError::new(mtl_files.first().map(|f| f.0.as_str()).unwrap_or(obj), "")
    };
    for (file, t) in &mtl_files {
        unmodelled_statements(file, t, warnings);
    }

    // This OBJ's material i is materials[base + i]; faces with none get a default.
    let base = materials.len() as u32;
    for m in &obj_materials {
        let kd = match m.diffuse {
            Some(kd) => {
                if kd
                    .iter()
                    .any(|c| !c.is_finite() || !(0.0..=1.0).contains(c))
                {
                    let mut e = locate(&m.name, "Kd");
                    e.message = format!(
                        "material '{}': Kd {kd:?} must be within [0, 1] in every channel",
                        m.name
                    );
                    return Err(e);
                }
                Vec3A::from_array(kd)
            }
            None => {
                warnings.push(format!(
                    "{obj}: material '{}' has no Kd; using {DEFAULT_KD}",
                    m.name
                ));
                Vec3A::splat(DEFAULT_KD)
            }
        };
        let ke = match m.emissive {
            Some(ke) => {
                if ke.iter().any(|c| !c.is_finite() || *c < 0.0 || *c > 1e30) {
                    let mut e = locate(&m.name, "Ke");
                    e.message = format!("material '{}': Ke {ke:?} must be finite and ≥ 0", m.name);
                    return Err(e);
                }
                Vec3A::from_array(ke)
            }
            None => Vec3A::ZERO,
        };
        materials.push(MaterialDesc {
            name: m.name.clone(),
            kd,
            ke,
        });
    }
    let mut default_material: Option<u32> = None;
    let mut degenerate = 0usize;
    for model in &models {
        let mesh = &model.mesh;
        let id = match mesh.material_id {
            Some(i) if i < obj_materials.len() => base + i as u32,
            _ => *default_material.get_or_insert_with(|| {
                warnings.push(format!(
                    "{obj}: faces with no material (object '{}'); using Kd {DEFAULT_KD}",
                    model.name
                ));
                materials.push(MaterialDesc {
                    name: "default".into(),
                    kd: Vec3A::splat(DEFAULT_KD),
                    ke: Vec3A::ZERO,
                });
                materials.len() as u32 - 1
            }),
        };
        // This model's vertex i is out.positions[first + i].
        let first = out.positions.len() as u32;
        out.positions.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Vec3A::new(p[0], p[1], p[2])),
        );
        for f in mesh.indices.chunks_exact(3) {
            let t = [first + f[0], first + f[1], first + f[2]];
            if is_degenerate(t.map(|i| out.positions[i as usize])) {
                degenerate += 1;
                continue;
            }
            out.triangles.push(t);
            out.material_of.push(id);
        }
    }
    if degenerate > 0 {
        warnings.push(format!(
            "{obj}: dropped {degenerate} degenerate (zero-area) triangle(s)"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_text_errors_name_the_line() {
        let e = check_obj_text("a.obj", "v 0 0 0\nv 1 nan 0\n").unwrap_err();
        assert_eq!((e.line, e.message.contains("not finite")), (Some(2), true));
        let e = check_obj_text("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap_err();
        assert_eq!(e.line, Some(4));
        let e = check_obj_text("a.obj", "v 0 0 0\nv 1 0 x\n").unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(check_obj_text("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 -2 3//4\n").is_ok());
    }

    #[test]
    fn short_colour_statements_are_errors_not_panics() {
        let e = check_mtl_text("m.mtl", "newmtl a\nKd 0\n").unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(check_mtl_text("m.mtl", "newmtl a\nKd 0 0 0\nKe 1 1 1 # ok\n").is_ok());
    }

    #[test]
    fn unmodelled_mtl_statements_warn_once_each() {
        let mut w = Vec::new();
        let mtl = "newmtl a\nKd 0.5 0.5 0.5\nKs 0 0 0\nKs 0.2 0.2 0.2\nmap_Kd tex.png\nd 1\nd 0.5\nillum 2\nillum 5\n";
        unmodelled_statements("m.mtl", mtl, &mut w);
        assert_eq!(w.len(), 4, "{w:?}");
        assert!(w[0].starts_with("m.mtl:4: material 'a': `Ks 0.2 0.2 0.2`"));
        assert_eq!(mtl_line(mtl, "a", "Kd"), Some(2));
    }
}
