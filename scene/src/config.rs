//! The scene file (TOML): its schema and the checks on every field. `scenes/README.md`
//! documents each field once; keep the words here the same.

use serde::Deserialize;

use tessera_job::RenderSettings;
use tessera_job::settings::MAX_SPP;

use crate::error::SceneError;

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    pub camera: CameraSection,
    pub film: FilmSection,
    #[serde(default)]
    pub render: RenderSection,
    #[serde(default)]
    pub mesh: Vec<MeshSection>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraSection {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub up: [f64; 3],
    /// Full vertical field of view, degrees.
    pub vfov: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct FilmSection {
    pub width: i64,
    pub height: i64,
}

#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RenderSection {
    pub spp: Option<i64>,
    pub seed: Option<i64>,
    pub light_sampler: Option<String>,
    pub sampler: Option<String>,
    pub max_depth: Option<i64>,
    pub mis: Option<bool>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct MeshSection {
    pub obj: String,
}

/// The largest film side we accept.
pub const MAX_FILM_SIDE: i64 = 1 << 15;
/// The most pixels an image may have.
pub const MAX_PIXELS: u64 = 1 << 25;
/// The most triangles a scene may have.
pub const MAX_TRIANGLES: usize = 1 << 26;

pub(crate) fn parse(file: &str, text: &str) -> Result<SceneFile, SceneError> {
    toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        SceneError {
            file: file.to_string(),
            line,
            message: e.message().trim().to_string(),
        }
    })
}

fn field_error(file: &str, field: &str, message: impl std::fmt::Display) -> SceneError {
    SceneError::new(file, format!("{field}: {message}"))
}

/// A finite f64 that is also finite as f32.
pub(crate) fn finite(file: &str, field: &str, v: f64) -> Result<f32, SceneError> {
    let f = v as f32;
    if v.is_finite() && f.is_finite() {
        Ok(f)
    } else {
        Err(field_error(
            file,
            field,
            format!("{v} is not a finite number"),
        ))
    }
}

pub(crate) fn vec3(file: &str, field: &str, v: [f64; 3]) -> Result<glam::Vec3A, SceneError> {
    Ok(glam::Vec3A::new(
        finite(file, field, v[0])?,
        finite(file, field, v[1])?,
        finite(file, field, v[2])?,
    ))
}

pub(crate) fn film_side(file: &str, field: &str, v: i64) -> Result<u32, SceneError> {
    if (1..=MAX_FILM_SIDE).contains(&v) {
        Ok(v as u32)
    } else {
        Err(field_error(
            file,
            field,
            format!("{v} is out of range 1..={MAX_FILM_SIDE}"),
        ))
    }
}

impl RenderSection {
    /// The `[render]` section as [`RenderSettings`]: the scene file's one conversion, each
    /// field checked with an error that names it.
    pub(crate) fn settings(&self, file: &str) -> Result<RenderSettings, SceneError> {
        let mut s = RenderSettings::default();
        let field =
            |name: &str, message: String| field_error(file, &format!("[render].{name}"), message);
        if let Some(spp) = self.spp {
            if !(1..=MAX_SPP as i64).contains(&spp) {
                return Err(field("spp", format!("{spp} is out of range 1..={MAX_SPP}")));
            }
            s.spp = spp as u32;
        }
        if let Some(seed) = self.seed {
            if seed < 0 {
                return Err(field("seed", format!("{seed} must be ≥ 0")));
            }
            s.seed = seed as u64;
        }
        if let Some(name) = &self.light_sampler {
            s.light_sampler = name.parse().map_err(|e| field("light_sampler", e))?;
        }
        if let Some(name) = &self.sampler {
            s.sampler = name.parse().map_err(|e| field("sampler", e))?;
        }
        if let Some(d) = self.max_depth {
            if !(1..=i64::from(u32::MAX)).contains(&d) {
                return Err(field("max_depth", format!("{d} must be ≥ 1")));
            }
            s.max_depth = Some(d as u32);
        }
        if let Some(mis) = self.mis {
            s.mis = mis;
        }
        Ok(s)
    }
}
