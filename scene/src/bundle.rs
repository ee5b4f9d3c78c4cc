//! Collecting a scene bundle from disk: the scene file and exactly the files it references
//! (OBJ meshes, their MTL libraries, and the textures those name), by path relative to the
//! scene file's folder; none may leave that folder. And the embedded default scene.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tessera_job::Bundle;
use tessera_job::bundle::MAX_BUNDLE_BYTES;

use crate::error::SceneError;
use crate::paths::{join_relative, relative_path};

/// A scene's name (its default output is `<name>.exr`): the file's stem, or for the usual
/// `scene.toml` its folder's name, so that scenes in different folders do not share an output.
fn scene_name_of(scene_path: &Path, dir: &Path) -> String {
    let stem = scene_path
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".to_string());
    if stem != "scene" {
        return stem;
    }
    std::fs::canonicalize(dir)
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .filter(|n| !n.is_empty())
        .unwrap_or(stem)
}

/// The name the embedded default scene goes by (its output is `<name>.exr`).
pub const DEFAULT_SCENE_NAME: &str = "cornell-box";

/// The Cornell box compiled into the binary: what `tessera render` renders with no scene.
pub fn embedded_default() -> Bundle {
    let mut files = BTreeMap::new();
    files.insert(
        "scene.toml".to_string(),
        include_bytes!("../../scenes/cornell-box/scene.toml").to_vec(),
    );
    files.insert(
        "cornell-box.obj".to_string(),
        include_bytes!("../../scenes/cornell-box/cornell-box.obj").to_vec(),
    );
    files.insert(
        "cornell-box.mtl".to_string(),
        include_bytes!("../../scenes/cornell-box/cornell-box.mtl").to_vec(),
    );
    Bundle {
        name: DEFAULT_SCENE_NAME.to_string(),
        scene_file: "scene.toml".to_string(),
        files,
    }
}

/// Read a scene file and every file it references from disk.
pub fn read(scene_path: &Path) -> Result<Bundle, SceneError> {
    read_with(scene_path, &[])
}

/// [`read`], with the `-D name=value` parameters of a Mitsuba scene (an error for a scene of
/// tessera's own format, which has none).
pub fn read_with(scene_path: &Path, defines: &[(String, String)]) -> Result<Bundle, SceneError> {
    let shown = scene_path.display().to_string();
    let dir = scene_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let dir = if dir.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        dir
    };
    let scene_name = scene_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| SceneError::new(&shown, "not a file name"))?;
    let name = scene_name_of(scene_path, &dir);
    let mut bundle = Bundle {
        name,
        scene_file: scene_name.clone(),
        files: BTreeMap::new(),
    };
    let text = read_file(&dir, &scene_name, &shown)?;
    let scene_text = String::from_utf8(text.clone())
        .map_err(|_| SceneError::new(&shown, "the scene file is not UTF-8 text"))?;
    bundle.files.insert(scene_name.clone(), text);
    if crate::mitsuba::is_mitsuba(&scene_name) {
        let read_one = |rel: &str, by: &str| read_file(&dir, rel, by);
        let bundle = crate::mitsuba::read(scene_path, defines, bundle, &read_one)?;
        return check_size(bundle, &shown);
    }
    if !defines.is_empty() {
        return Err(SceneError::new(
            &shown,
            "-D parameters are for Mitsuba scene files (.xml); a TOML scene has none",
        ));
    }
    let scene = crate::config::parse(&shown, &scene_text)?;
    for (i, mesh) in scene.mesh.iter().enumerate() {
        let obj = relative_path(&shown, &format!("[[mesh]] #{} obj", i + 1), &mesh.obj)?;
        let obj_shown = dir.join(&obj).display().to_string();
        let bytes = read_file(&dir, &obj, &shown)?;
        for lib in mtllibs(&bytes) {
            let mtl = join_relative(&obj, &lib);
            let mtl = relative_path(&obj_shown, "mtllib", &mtl)?;
            if bundle.files.contains_key(&mtl) {
                continue;
            }
            let mtl_shown = dir.join(&mtl).display().to_string();
            let data = read_file(&dir, &mtl, &obj_shown)?;
            // The textures its map statements name, relative to the library's folder.
            for (line, name) in crate::mtl::texture_files(&String::from_utf8_lossy(&data)) {
                let tex = relative_path(&mtl_shown, "texture", &join_relative(&mtl, &name))
                    .map_err(|e| SceneError::at(&mtl_shown, line, e.message))?;
                if let std::collections::btree_map::Entry::Vacant(slot) = bundle.files.entry(tex) {
                    let bytes = read_file(&dir, slot.key(), &format!("{mtl_shown}:{line}"))?;
                    slot.insert(bytes);
                }
            }
            bundle.files.insert(mtl, data);
        }
        bundle.files.insert(obj, bytes);
    }
    if let Some(map) = scene.environment.as_ref().and_then(|e| e.map.as_ref()) {
        let map = relative_path(&shown, "[environment].map", map)?;
        if let std::collections::btree_map::Entry::Vacant(slot) = bundle.files.entry(map) {
            let bytes = read_file(&dir, slot.key(), &format!("{shown} [environment].map"))?;
            slot.insert(bytes);
        }
    }
    check_size(bundle, &shown)
}

fn check_size(bundle: Bundle, shown: &str) -> Result<Bundle, SceneError> {
    if bundle.size() > MAX_BUNDLE_BYTES {
        return Err(SceneError::new(
            shown,
            format!(
                "the scene's files hold {} bytes, more than the {MAX_BUNDLE_BYTES}-byte limit",
                bundle.size()
            ),
        ));
    }
    Ok(bundle)
}

/// Read `rel` under `dir`, refusing a file that a symlink puts outside `dir`.
fn read_file(dir: &Path, rel: &str, referenced_by: &str) -> Result<Vec<u8>, SceneError> {
    let path = dir.join(rel);
    let shown = path.display().to_string();
    let cannot = |e: std::io::Error| {
        SceneError::new(
            &shown,
            format!("cannot read (referenced by {referenced_by}): {e}"),
        )
    };
    let real = path.canonicalize().map_err(cannot)?;
    let root = dir.canonicalize().map_err(cannot)?;
    if !real.starts_with(&root) {
        return Err(SceneError::new(
            &shown,
            format!(
                "leaves the scene's folder through a symlink (to {}); referenced by {referenced_by}",
                real.display()
            ),
        ));
    }
    let size = std::fs::metadata(&real).map_err(cannot)?.len();
    if size > MAX_BUNDLE_BYTES as u64 {
        return Err(SceneError::new(
            &shown,
            format!("{size} bytes: larger than the {MAX_BUNDLE_BYTES}-byte limit of a scene"),
        ));
    }
    std::fs::read(&real).map_err(cannot)
}

/// The `mtllib` names an OBJ file asks for (a line may name several).
pub(crate) fn mtllibs(obj: &[u8]) -> Vec<String> {
    // UTF-8 (checked quickly) is split into lines by the fast search; other bytes are read
    // lossily, as the OBJ reader will refuse them anyway.
    let text = match std::str::from_utf8(obj) {
        Ok(text) => std::borrow::Cow::Borrowed(text),
        Err(_) => String::from_utf8_lossy(obj),
    };
    text.lines()
        .filter_map(|l| l.trim_ascii_start().strip_prefix("mtllib"))
        .filter(|rest| rest.starts_with(|c: char| c.is_ascii_whitespace()))
        .flat_map(|rest| {
            rest.split_ascii_whitespace()
                .map(str::to_string)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mtllib_statements_are_found() {
        assert_eq!(
            mtllibs(b"# x\nmtllib a.mtl b.mtl\nv 0 0 0\n"),
            vec!["a.mtl", "b.mtl"]
        );
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_out_of_the_scene_folder_is_refused() {
        let root = std::env::temp_dir().join(format!("tessera-symlink-{}", std::process::id()));
        let scene_dir = root.join("scene");
        std::fs::create_dir_all(&scene_dir).unwrap();
        std::fs::write(root.join("secret.obj"), "v 0 0 0\n").unwrap();
        std::os::unix::fs::symlink(root.join("secret.obj"), scene_dir.join("m.obj")).unwrap();
        let toml = "[camera]\neye = [0.0, 0.0, -1.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nvfov = 40.0\n[film]\nwidth = 2\nheight = 2\n[[mesh]]\nobj = \"m.obj\"\n";
        std::fs::write(scene_dir.join("scene.toml"), toml).unwrap();
        let e = read(&scene_dir.join("scene.toml")).unwrap_err();
        assert!(e.message.contains("symlink"), "{e}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_scene_toml_is_named_after_its_folder() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let named = |p: &str| read(&repo.join(p)).unwrap().name;
        assert_eq!(named("scenes/cornell-box/scene.toml"), "cornell-box");
        assert_eq!(named("scenes/hard/far/scene.toml"), "far");
        assert_eq!(named("scenes/hard/grazing/plane.toml"), "plane");
        // A relative path with no folder part: the current folder's name.
        let here = std::fs::canonicalize(".").unwrap();
        let expected = here.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(
            scene_name_of(Path::new("scene.toml"), Path::new(".")),
            expected
        );
    }

    #[test]
    fn the_embedded_default_loads() {
        let bundle = embedded_default();
        let scene = crate::load::load(&bundle).expect("embedded scene loads");
        assert_eq!(scene.width, 256);
        assert!(scene.materials.iter().any(|m| m.is_emissive()));
        assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    }

    /// Every shipped Mitsuba scene loads, with triangles, a light and its film.
    #[test]
    fn the_shipped_mitsuba_scenes_load() {
        for (scene, width, triangles) in [
            ("veach-mis", 1280, 52),
            ("cornell-box", 1024, 36),
            ("veach-bidir", 1024, 11_000),
            ("staircase2", 1280, 29_000),
            ("spaceship-cockpit", 640, 80_000),
            ("veach-ajar", 1280, 1_000),
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join("scenes/mitsuba")
                .join(scene)
                .join("scene.xml");
            let bundle = read(&path).unwrap_or_else(|e| panic!("{scene}: {e}"));
            let d = crate::load(&bundle).unwrap_or_else(|e| panic!("{scene}: {e}"));
            println!(
                "{scene}: {} triangles, {} materials",
                d.mesh.triangles.len(),
                d.materials.len()
            );
            for w in &d.warnings {
                println!("  {w}");
            }
            assert_eq!(d.width, width, "{scene}");
            assert!(d.mesh.triangles.len() >= triangles, "{scene}");
            assert!(d.has_light(), "{scene}");
        }
    }

    #[test]
    fn defines_override_defaults_and_travel_in_the_bundle() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join("scenes/mitsuba/veach-mis/scene.xml");
        let defines = vec![
            ("resx".to_string(), "64".to_string()),
            ("resy".to_string(), "36".to_string()),
        ];
        let bundle = read_with(&path, &defines).unwrap();
        assert!(bundle.file(crate::mitsuba::DEFINES_FILE).is_some());
        let d = crate::load(&bundle).unwrap();
        assert_eq!((d.width, d.height), (64, 36));
        let unknown = vec![("nope".to_string(), "1".to_string())];
        let e = read_with(&path, &unknown).unwrap_err();
        assert!(e.message.contains("-D nope"), "{e}");
        let toml = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join("scenes/cornell-box/scene.toml");
        assert!(read_with(&toml, &defines).is_err());
        assert!(crate::mitsuba::parse_define("a b=1").is_err());
        assert_eq!(
            crate::mitsuba::parse_define("spp=16").unwrap(),
            ("spp".into(), "16".into())
        );
    }
}
