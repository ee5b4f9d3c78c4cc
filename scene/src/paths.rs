//! Paths inside a scene's folder: a file named relative to another (both bundle paths), and
//! the check that a path stays inside the folder, normalised to `/` separators.

use std::path::{Component, Path};

use crate::error::SceneError;

/// `name` relative to the folder of the file `base` (both bundle paths).
pub fn join_relative(base: &str, name: &str) -> String {
    match base.rfind('/') {
        Some(i) => format!("{}/{}", &base[..i], name),
        None => name.to_string(),
    }
}

/// Check that `path` stays inside the scene's folder and normalise it to `/` separators.
pub fn relative_path(file: &str, field: &str, path: &str) -> Result<String, SceneError> {
    let p = Path::new(path);
    let mut parts: Vec<String> = Vec::new();
    for c in p.components() {
        match c {
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            Component::CurDir => {}
            Component::ParentDir => {
                if parts.pop().is_none() {
                    return Err(SceneError::new(
                        file,
                        format!("{field}: {path:?} leaves the scene's folder"),
                    ));
                }
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err(SceneError::new(
                    file,
                    format!("{field}: {path:?} is absolute; paths are relative to the scene file"),
                ));
            }
        }
    }
    if parts.is_empty() {
        return Err(SceneError::new(
            file,
            format!("{field}: {path:?} names no file"),
        ));
    }
    Ok(parts.join("/"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_must_stay_inside_the_scene_folder() {
        assert_eq!(
            relative_path("s", "f", "a/./b/../c.obj").unwrap(),
            "a/c.obj"
        );
        assert!(
            relative_path("s", "f", "../x.obj")
                .unwrap_err()
                .message
                .contains("leaves")
        );
        assert!(
            relative_path("s", "f", "/etc/passwd")
                .unwrap_err()
                .message
                .contains("absolute")
        );
        assert_eq!(join_relative("meshes/a.obj", "a.mtl"), "meshes/a.mtl");
    }
}
