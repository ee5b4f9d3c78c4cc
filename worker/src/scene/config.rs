//! The scene file (TOML): its schema and the checks on every field. `scenes/README.md`
//! documents each field once; keep the words here the same.

use serde::Deserialize;

use super::SceneError;
use crate::light::LightSamplerKind;
use crate::sampler::SamplerKind;

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct SceneFile {
    pub camera: CameraSection,
    pub film: FilmSection,
    #[serde(default)]
    pub render: RenderSection,
    #[serde(default)]
    pub mesh: Vec<MeshSection>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraSection {
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub up: [f64; 3],
    /// Full vertical field of view, degrees.
    pub vfov: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct FilmSection {
    pub width: i64,
    pub height: i64,
}

#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RenderSection {
    pub spp: Option<i64>,
    pub seed: Option<i64>,
    pub light_sampler: Option<String>,
    pub sampler: Option<String>,
    pub max_depth: Option<i64>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(super) struct MeshSection {
    pub obj: String,
}

/// The largest film side we accept.
pub const MAX_FILM_SIDE: i64 = 1 << 15;
/// The most samples per pixel we accept (sample indices are 32-bit).
pub const MAX_SPP: i64 = 1 << 31;

/// Everything that changes the estimate besides the scene's content.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderSettings {
    /// Samples per pixel.
    pub spp: u32,
    /// Seed of every sample stream.
    pub seed: u64,
    /// How direct lighting picks its one emitter.
    pub light_sampler: LightSamplerKind,
    /// Where the sample streams come from.
    pub sampler: SamplerKind,
    /// Maximum number of path segments, camera ray included: 1 renders only directly visible
    /// emitters, 2 adds direct lighting. `None` (the default) = unbounded, Russian roulette only.
    /// A bound drops the light of longer paths: it is biased.
    pub max_depth: Option<u32>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            spp: 64,
            seed: 0,
            light_sampler: LightSamplerKind::Power,
            sampler: SamplerKind::Sobol,
            max_depth: None,
        }
    }
}

pub(super) fn parse(file: &str, text: &str) -> Result<SceneFile, SceneError> {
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
pub(super) fn finite(file: &str, field: &str, v: f64) -> Result<f32, SceneError> {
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

pub(super) fn vec3(file: &str, field: &str, v: [f64; 3]) -> Result<glam::Vec3A, SceneError> {
    Ok(glam::Vec3A::new(
        finite(file, field, v[0])?,
        finite(file, field, v[1])?,
        finite(file, field, v[2])?,
    ))
}

pub(super) fn film_side(file: &str, field: &str, v: i64) -> Result<u32, SceneError> {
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
    pub(super) fn settings(&self, file: &str) -> Result<RenderSettings, SceneError> {
        let mut s = RenderSettings::default();
        if let Some(spp) = self.spp {
            if !(1..=MAX_SPP).contains(&spp) {
                return Err(field_error(
                    file,
                    "[render].spp",
                    format!("{spp} is out of range 1..={MAX_SPP}"),
                ));
            }
            s.spp = spp as u32;
        }
        if let Some(seed) = self.seed {
            if seed < 0 {
                return Err(field_error(
                    file,
                    "[render].seed",
                    format!("{seed} must be ≥ 0"),
                ));
            }
            s.seed = seed as u64;
        }
        if let Some(name) = &self.light_sampler {
            s.light_sampler = LightSamplerKind::parse(name).ok_or_else(|| {
                field_error(
                    file,
                    "[render].light_sampler",
                    format!(
                        "unknown light sampler {name:?}; expected {}",
                        super::light_sampler_names()
                    ),
                )
            })?;
        }
        if let Some(name) = &self.sampler {
            s.sampler = SamplerKind::parse(name).ok_or_else(|| {
                field_error(
                    file,
                    "[render].sampler",
                    format!("unknown sampler {name:?}; expected independent | sobol"),
                )
            })?;
        }
        if let Some(d) = self.max_depth {
            if !(1..=i64::from(u32::MAX)).contains(&d) {
                return Err(field_error(
                    file,
                    "[render].max_depth",
                    format!("{d} must be ≥ 1"),
                ));
            }
            s.max_depth = Some(d as u32);
        }
        Ok(s)
    }
}
