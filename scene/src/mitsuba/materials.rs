//! Mitsuba 3 BSDFs as tessera's materials: `diffuse`, `conductor`, `roughconductor`, `plastic`,
//! `roughplastic`, `dielectric`, `roughdielectric`, `thindielectric`, wrapped in `twosided` and
//! `mask` as the file nests them, with `bitmap` textures on reflectances. Defaults are Mitsuba's
//! (`src/bsdfs/*.cpp`); what is not modelled is a warning that says what the image loses.

use std::rc::Rc;

use glam::Vec3A;

use super::xml::{ColorParam, Object};
use crate::description::{
    MaterialDesc, MicrofacetDistribution, Pattern, Roughness, SurfaceModel, TextureRef,
};
use crate::error::SceneError;

use super::conductors::CONDUCTORS;

/// Mitsuba's named indices of refraction (`ior_data`, include/mitsuba/render/ior.h).
const IORS: &[(&str, f64)] = &[
    ("vacuum", 1.0),
    ("helium", 1.000036),
    ("hydrogen", 1.000132),
    ("air", 1.000277),
    ("carbon dioxide", 1.00045),
    ("water", 1.3330),
    ("acetone", 1.36),
    ("ethanol", 1.361),
    ("carbon tetrachloride", 1.461),
    ("glycerol", 1.4729),
    ("benzene", 1.501),
    ("silicone oil", 1.52045),
    ("bromine", 1.661),
    ("water ice", 1.31),
    ("fused quartz", 1.458),
    ("pyrex", 1.470),
    ("acrylic glass", 1.49),
    ("polypropylene", 1.49),
    ("bk7", 1.5046),
    ("sodium chloride", 1.544),
    ("amber", 1.55),
    ("pet", 1.5750),
    ("diamond", 2.419),
];

/// Where texture files are: a bundle path from a `filename` (relative to the scene's folder).
pub type Resolve<'a> = dyn Fn(&Object, &str) -> Result<String, SceneError> + 'a;

/// The material of `bsdf` (`None`: Mitsuba's default, a one-sided `diffuse` of 0.5).
pub fn material(
    bsdf: Option<&Rc<Object>>,
    resolve: &Resolve,
    warnings: &mut Vec<String>,
) -> Result<MaterialDesc, SceneError> {
    let Some(bsdf) = bsdf else {
        let mut m = MaterialDesc::diffuse("default", Vec3A::splat(0.5));
        m.two_sided = false;
        return Ok(m);
    };
    let name = bsdf.id.clone().unwrap_or_else(|| bsdf.kind.clone());
    let mut m = MaterialDesc::diffuse(&name, Vec3A::splat(0.5));
    m.two_sided = false;
    interpret(bsdf, &mut m, resolve, warnings)?;
    Ok(m)
}

fn interpret(
    b: &Rc<Object>,
    m: &mut MaterialDesc,
    resolve: &Resolve,
    warnings: &mut Vec<String>,
) -> Result<(), SceneError> {
    b.mark_used();
    match b.kind.as_str() {
        "twosided" => {
            let nested: Vec<_> = b.children_of("bsdf").cloned().collect();
            let Some(first) = nested.first() else {
                return Err(b.at.error("twosided: needs a nested <bsdf>"));
            };
            if nested.len() > 1 {
                warnings.push(format!(
                    "{}: twosided with a different back BSDF is not modelled: both sides render as the first",
                    b.at
                ));
                nested[1].mark_used();
            }
            interpret(first, m, resolve, warnings)?;
            m.two_sided = true;
        }
        "mask" => {
            let Some(nested) = b.children_of("bsdf").next().cloned() else {
                return Err(b.at.error("mask: needs a nested <bsdf>"));
            };
            interpret(&nested, m, resolve, warnings)?;
            match b.color("opacity")? {
                None => m.opacity = 0.5,
                Some(ColorParam::Constant(c)) => m.opacity = mean(c).clamp(0.0, 1.0) as f32,
                Some(ColorParam::Texture(t)) => {
                    m.opacity = 1.0;
                    m.map_d = texture(&t, false, resolve, warnings)?;
                }
            }
        }
        "diffuse" => {
            // Files of Mitsuba before 2.0 call it `diffuse_reflectance` (Mitsuba's upgrade).
            let name =
                if b.color("reflectance")?.is_none() && b.color("diffuse_reflectance")?.is_some() {
                    "diffuse_reflectance"
                } else {
                    "reflectance"
                };
            set_color(b, name, 0.5, &mut m.kd, &mut m.map_kd, resolve, warnings)?;
            m.model = SurfaceModel::Diffuse;
        }
        "conductor" | "roughconductor" => {
            let (eta, k) = conductor_ior(b)?;
            set_color(
                b,
                "specular_reflectance",
                1.0,
                &mut m.ks,
                &mut m.map_ks,
                resolve,
                warnings,
            )?;
            m.kd = Vec3A::ZERO;
            m.map_kd = None;
            let roughness = if b.kind == "roughconductor" {
                Some(roughness(b, true, warnings)?)
            } else {
                None
            };
            m.model = SurfaceModel::Conductor { eta, k, roughness };
        }
        "plastic" | "roughplastic" => {
            let eta = relative_ior(b, "polypropylene")?;
            set_color(
                b,
                "diffuse_reflectance",
                0.5,
                &mut m.kd,
                &mut m.map_kd,
                resolve,
                warnings,
            )?;
            set_color(
                b,
                "specular_reflectance",
                1.0,
                &mut m.ks,
                &mut m.map_ks,
                resolve,
                warnings,
            )?;
            let nonlinear = b.boolean_or("nonlinear", false)?;
            let roughness = if b.kind == "roughplastic" {
                Some(roughness(b, false, warnings)?)
            } else {
                None
            };
            m.model = SurfaceModel::Plastic {
                eta,
                nonlinear,
                roughness,
            };
        }
        "dielectric" | "roughdielectric" | "thindielectric" => {
            let eta = relative_ior(b, "bk7")?;
            set_color(
                b,
                "specular_reflectance",
                1.0,
                &mut m.ks,
                &mut m.map_ks,
                resolve,
                warnings,
            )?;
            m.tf = match b.color("specular_transmittance")? {
                None => Vec3A::ONE,
                Some(ColorParam::Constant(c)) if c.iter().all(|v| (0.0..=1.0).contains(v)) => {
                    vec3(c)
                }
                Some(ColorParam::Constant(c)) => {
                    return Err(b.place_of("specular_transmittance").error(format!(
                        "specular_transmittance: {c:?}: each channel must be in [0, 1]"
                    )));
                }
                Some(ColorParam::Texture(t)) => {
                    warnings.push(format!(
                        "{}: a texture on specular_transmittance is not modelled: its mean is used",
                        t.at
                    ));
                    Vec3A::ONE
                }
            };
            m.kd = Vec3A::ZERO;
            m.map_kd = None;
            if b.kind == "dielectric" && (m.ks != Vec3A::ONE || m.map_ks.is_some()) {
                warnings.push(format!(
                    "{}: dielectric: specular_reflectance is not modelled on smooth glass (its reflection is not scaled)",
                    b.place_of("specular_reflectance")
                ));
            }
            m.model = match b.kind.as_str() {
                "dielectric" => SurfaceModel::Dielectric { eta },
                "roughdielectric" => SurfaceModel::RoughDielectric {
                    eta,
                    roughness: roughness(b, true, warnings)?,
                },
                _ => SurfaceModel::ThinDielectric { eta },
            };
            // A dielectric is the same from both sides (its back side is the inside).
            m.two_sided = true;
        }
        "bumpmap" | "normalmap" => {
            warnings.push(format!(
                "{}: bsdf {:?} is not modelled: the surface renders without its bumps or normal map",
                b.at, b.kind
            ));
            if let Some(nested) = b.children_of("bsdf").next().cloned() {
                interpret(&nested, m, resolve, warnings)?;
            }
        }
        other => {
            warnings.push(format!(
                "{}: bsdf {other:?} is not modelled: it renders as a one-sided diffuse of reflectance 0.5",
                b.at
            ));
        }
    }
    Ok(())
}

fn mean(c: [f64; 3]) -> f64 {
    (c[0] + c[1] + c[2]) / 3.0
}

fn vec3(c: [f64; 3]) -> Vec3A {
    Vec3A::new(c[0] as f32, c[1] as f32, c[2] as f32)
}

/// A colour parameter (`default` if absent) into a constant or a texture.
fn set_color(
    b: &Object,
    name: &str,
    default: f64,
    constant: &mut Vec3A,
    map: &mut Option<TextureRef>,
    resolve: &Resolve,
    warnings: &mut Vec<String>,
) -> Result<(), SceneError> {
    *map = None;
    match b.color(name)? {
        None => *constant = Vec3A::splat(default as f32),
        Some(ColorParam::Constant(c)) => {
            // As Mitsuba ("Invalid RGB reflectance value"): a reflectance is within [0, 1].
            if c.iter().any(|&v| !(0.0..=1.0).contains(&v)) {
                return Err(b.place_of(name).error(format!(
                    "{name}: {c:?}: each channel of a reflectance must be in [0, 1]"
                )));
            }
            *constant = vec3(c);
        }
        Some(ColorParam::Texture(t)) => {
            *constant = Vec3A::ONE;
            *map = texture(&t, true, resolve, warnings)?;
            if map.is_none() {
                *constant = Vec3A::splat(default as f32);
            }
        }
    }
    Ok(())
}

/// A `bitmap` texture as a [`TextureRef`] (`None`, with a warning, for a texture kind that is
/// not modelled). `colour`: a reflectance (sRGB-decoded unless `raw`) or data (`opacity`).
fn texture(
    t: &Rc<Object>,
    colour: bool,
    resolve: &Resolve,
    warnings: &mut Vec<String>,
) -> Result<Option<TextureRef>, SceneError> {
    t.mark_used();
    if t.kind == "checkerboard" {
        let colour = |name: &str, default: f32| -> Result<Vec3A, SceneError> {
            match t.color(name)? {
                None => Ok(Vec3A::splat(default)),
                Some(ColorParam::Constant(c)) if c.iter().all(|v| (0.0..=1.0).contains(v)) => {
                    Ok(vec3(c))
                }
                Some(ColorParam::Constant(c)) => Err(t
                    .place_of(name)
                    .error(format!("{name}: {c:?}: each channel must be in [0, 1]"))),
                Some(ColorParam::Texture(inner)) => Err(inner.at.error(format!(
                    "checkerboard {name}: a texture inside a checkerboard is not modelled"
                ))),
            }
        };
        let (scale, offset, ignored) = uv_transform(t)?;
        if !ignored.is_empty() {
            warnings.push(format!(
                "{}: checkerboard: not modelled: {}",
                t.at,
                ignored.join("; ")
            ));
        }
        return Ok(Some(TextureRef {
            file: String::new(),
            line: t.at.line,
            srgb: false,
            scale,
            offset,
            clamp: false,
            ignored_options: Vec::new(),
            pattern: Some(Pattern::Checkerboard {
                color0: colour("color0", 0.4)?,
                color1: colour("color1", 0.2)?,
            }),
        }));
    }
    if t.kind != "bitmap" {
        warnings.push(format!(
            "{}: texture {:?} is not modelled: the parameter takes its default",
            t.at, t.kind
        ));
        return Ok(None);
    }
    let filename = t
        .string("filename")?
        .ok_or_else(|| t.at.error("bitmap: needs a filename"))?
        .to_string();
    let file = resolve(t, &filename)?;
    let raw = t.boolean_or("raw", false)?;
    let mut ignored = Vec::new();
    let clamp = match t.string("wrap_mode")?.unwrap_or("repeat") {
        "repeat" => false,
        "clamp" => true,
        "mirror" => {
            ignored.push("wrap_mode mirror (repeats instead)".to_string());
            false
        }
        other => {
            return Err(t.place_of("wrap_mode").error(format!(
                "wrap_mode {other:?}: Mitsuba's are repeat, mirror and clamp"
            )));
        }
    };
    match t.string("filter_type")?.unwrap_or("bilinear") {
        "bilinear" => {}
        "nearest" => ignored.push("filter_type nearest (filtered bilinearly)".to_string()),
        other => {
            return Err(t.place_of("filter_type").error(format!(
                "filter_type {other:?}: Mitsuba's are bilinear and nearest"
            )));
        }
    }
    let (scale, offset, more) = uv_transform(t)?;
    ignored.extend(more);
    if !ignored.is_empty() {
        warnings.push(format!(
            "{}: bitmap {filename:?}: not modelled: {}",
            t.at,
            ignored.join("; ")
        ));
    }
    Ok(Some(TextureRef {
        file,
        line: t.at.line,
        srgb: colour && !raw,
        scale,
        offset,
        clamp,
        ignored_options: Vec::new(),
        pattern: None,
    }))
}

/// A texture's `to_uv` (or an old file's `uscale`, `vscale`, `uoffset`, `voffset`) as tessera's
/// scale and offset, and what of it is not modelled.
#[allow(clippy::type_complexity)]
fn uv_transform(t: &Object) -> Result<([f32; 2], [f32; 2], Vec<String>), SceneError> {
    let mut ignored = Vec::new();
    // Mitsuba's texture coordinates have v = 0 at the image's top row; the mesh holds tessera's
    // (v = 0 at the bottom), v' = 1 − v. `to_uv` maps Mitsuba's: (u, v) ↦ (su·u + ou, sv·v + ov),
    // which in tessera's is v' ↦ sv·v' + (1 − sv − ov).
    let (mut scale, mut offset) = ([1.0f32, 1.0], [0.0f32, 0.0]);
    // Files of Mitsuba before 2.0: `uscale`, `vscale`, `uoffset`, `voffset`, which Mitsuba's
    // upgrade turns into `to_uv = scale · translate`.
    let old = ["uscale", "vscale", "uoffset", "voffset"].map(|n| t.float(n));
    let old_given = old.iter().any(|v| matches!(v, Ok(Some(_))));
    let to_uv = if old_given {
        let [su, sv, ou, ov] = old.map(|v| v.ok().flatten());
        let (su, sv) = (su.unwrap_or(1.0), sv.unwrap_or(1.0));
        let (ou, ov) = (ou.unwrap_or(0.0), ov.unwrap_or(0.0));
        Some(
            glam::DMat4::from_scale(glam::DVec3::new(su, sv, 1.0))
                * glam::DMat4::from_translation(glam::DVec3::new(ou, ov, 0.0)),
        )
    } else {
        t.transform("to_uv")?
    };
    if let Some(m) = to_uv {
        let c = m.to_cols_array_2d();
        let off_diagonal = c[1][0].abs() + c[0][1].abs();
        if off_diagonal > 1e-12 {
            ignored
                .push("a to_uv with rotation or shear (only its scale and offset are used)".into());
        }
        let (su, sv, ou, ov) = (c[0][0], c[1][1], c[3][0], c[3][1]);
        scale = [su as f32, sv as f32];
        offset = [ou as f32, (1.0 - sv - ov) as f32];
    }
    Ok((scale, offset, ignored))
}

/// An index of refraction: a number or one of Mitsuba's names.
fn ior(b: &Object, name: &str, default: &str) -> Result<f64, SceneError> {
    let named = |s: &str| {
        IORS.iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(s))
            .map(|&(_, v)| v)
    };
    if b.is_string(name) {
        let s = b.string(name)?.unwrap_or_default();
        return named(s).ok_or_else(|| {
            b.place_of(name).error(format!(
                "{name}: {s:?} is not one of Mitsuba's named indices of refraction (give a number)"
            ))
        });
    }
    match b.float(name)? {
        Some(v) if v > 0.0 && (v as f32).is_finite() => Ok(v),
        Some(v) => Err(b.place_of(name).error(format!("{name}: {v} must be > 0"))),
        None => Ok(named(default).expect("default IOR is named")),
    }
}

/// `int_ior / ext_ior` (in single precision, as Mitsuba).
fn relative_ior(b: &Object, int_default: &str) -> Result<f32, SceneError> {
    let int = ior(b, "int_ior", int_default)? as f32;
    let ext = ior(b, "ext_ior", "air")? as f32;
    if int == ext {
        return Err(b.at.error(format!(
            "{}: int_ior and ext_ior are equal ({int}): the interface would not exist",
            b.kind
        )));
    }
    Ok(int / ext)
}

/// A conductor's `eta` and `k`: a named `material` (default `none`, a perfect mirror), or
/// `eta` and `k` given (then relative to `ext_eta`).
fn conductor_ior(b: &Object) -> Result<(Vec3A, Vec3A), SceneError> {
    let given = |name: &str, default: f64| -> Result<Vec3A, SceneError> {
        match b.color(name)? {
            None => Ok(Vec3A::splat(default as f32)),
            Some(ColorParam::Constant(c)) => {
                let v = vec3(c);
                if !(v.is_finite() && v.min_element() >= 0.0) {
                    return Err(b
                        .place_of(name)
                        .error(format!("{name}: {c:?} must be finite and ≥ 0")));
                }
                Ok(v)
            }
            Some(ColorParam::Texture(t)) => Err(t.at.error(format!(
                "{name}: a texture on a conductor's {name} is not modelled"
            ))),
        }
    };
    let material = b.string("material")?.map(str::to_string);
    let (eta, k) = match material.as_deref() {
        None | Some("none") => (given("eta", 0.0)?, given("k", 1.0)?),
        Some(name) => {
            let found = CONDUCTORS.iter().find(|(n, _, _)| *n == name);
            let Some(&(_, eta, k)) = found else {
                return Err(b.place_of("material").error(format!(
                    "material {name:?}: not one of Mitsuba's named conductors (e.g. Au, Ag, Al, Cu, Cr)"
                )));
            };
            (Vec3A::from(eta), Vec3A::from(k))
        }
    };
    let ext = if b.is_string("ext_eta") {
        ior(b, "ext_eta", "air")?
    } else {
        b.float("ext_eta")?.unwrap_or(1.0)
    } as f32;
    Ok((eta / ext, k / ext))
}

/// A rough model's distribution and `alpha` (or `alpha_u`/`alpha_v` where `anisotropic`).
fn roughness(
    b: &Object,
    anisotropic: bool,
    warnings: &mut Vec<String>,
) -> Result<Roughness, SceneError> {
    let distribution = match b.string("distribution")?.unwrap_or("beckmann") {
        "beckmann" => MicrofacetDistribution::Beckmann,
        "ggx" => MicrofacetDistribution::Ggx,
        other => {
            return Err(b.place_of("distribution").error(format!(
                "distribution {other:?}: Mitsuba's are beckmann and ggx"
            )));
        }
    };
    let alpha = |name: &str, default: f64| -> Result<f32, SceneError> {
        match b.color(name)? {
            None => Ok(default as f32),
            // Mitsuba clamps it to 1e-4 (include/mitsuba/render/microfacet.h).
            Some(ColorParam::Constant(c)) if (0.0..=1e4).contains(&c[0]) => {
                Ok((c[0] as f32).max(1e-4))
            }
            Some(ColorParam::Constant(c)) => Err(b
                .place_of(name)
                .error(format!("{name}: {} must be in [0, 1e4]", c[0]))),
            Some(ColorParam::Texture(t)) => Err(t.at.error(format!(
                "{name}: a texture on the roughness is not modelled"
            ))),
        }
    };
    let a = alpha("alpha", 0.1)?;
    let (alpha_u, alpha_v) =
        if anisotropic && (b.child("alpha_u").is_some() || b.float("alpha_u")?.is_some()) {
            (alpha("alpha_u", 0.1)?, alpha("alpha_v", 0.1)?)
        } else {
            (a, a)
        };
    // Sampling changes only the noise, never the expected image.
    let _ = b.prop_is_given("sample_visible");
    if alpha_u != alpha_v {
        warnings.push(format!(
            "{}: {}: anisotropic roughness follows tessera's shading frame (from the normal), not the surface's u direction as in Mitsuba",
            b.at, b.kind
        ));
    }
    Ok(Roughness {
        distribution,
        alpha_u,
        alpha_v,
    })
}
