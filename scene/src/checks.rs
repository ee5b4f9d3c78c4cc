//! The checks of the files a scene names that are not read while it loads: a texture is in
//! the bundle and an image tessera decodes, of a size it accepts; an environment map is an
//! OpenEXR or a Radiance `.hdr` file. Their texels are read where the scene is built.

use tessera_job::Bundle;

use crate::description::TextureRef;
use crate::error::SceneError;

/// The largest side of a texture, in texels.
pub const MAX_TEXTURE_SIDE: u32 = 1 << 14;

/// Check that a texture is in the bundle and is an image tessera reads (PNG or JPEG) of a
/// size it accepts; the error names the MTL statement.
pub fn check_texture(bundle: &Bundle, mtl_file: &str, t: &TextureRef) -> Result<(), SceneError> {
    if t.pattern.is_some() {
        return Ok(());
    }
    let at = |m: String| SceneError::at(mtl_file, t.line, m);
    let bytes = bundle.file(&t.file).ok_or_else(|| {
        at(format!(
            "texture {} is missing from the scene bundle",
            t.file
        ))
    })?;
    if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
        // OpenEXR (linear): its size is checked where it is decoded.
        return Ok(());
    }
    let (w, h) = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| at(format!("texture {}: {e}", t.file)))?
        .into_dimensions()
        .map_err(|e| {
            at(format!(
                "texture {}: not a PNG, JPEG, OpenEXR or Radiance .hdr image tessera can read ({e})",
                t.file
            ))
        })?;
    if w == 0 || h == 0 || w > MAX_TEXTURE_SIDE || h > MAX_TEXTURE_SIDE {
        return Err(at(format!(
            "texture {}: {w}x{h} texels; each side must be in 1..={MAX_TEXTURE_SIDE}",
            t.file
        )));
    }
    Ok(())
}

/// An environment map is in the bundle and is an OpenEXR or a Radiance `.hdr` file by its
/// first bytes (its texels are read where it is rendered).
pub fn check_map(bundle: &Bundle, scene_file: &str, map: &str) -> Result<(), SceneError> {
    let bytes = bundle.file(map).ok_or_else(|| {
        SceneError::new(
            map,
            format!("missing from the scene bundle (referenced by {scene_file} [environment].map)"),
        )
    })?;
    let exr = bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]);
    if !(exr || bytes.starts_with(b"#?")) {
        return Err(SceneError::new(
            map,
            "not an OpenEXR or a Radiance .hdr file (the environment map must be one)",
        ));
    }
    Ok(())
}
