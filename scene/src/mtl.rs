//! MTL material libraries: every statement tessera models is read into a [`MaterialDesc`] and
//! checked (an error names the file and line); statements it does not model are gathered per
//! material for one warning. `scenes/README.md` lists what each statement means here.

use glam::Vec3A;

use crate::description::{MaterialDesc, SurfaceModel, TextureRef};
use crate::error::SceneError;

/// A material as its MTL statements give it, before interpretation.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MtlMaterial {
    pub name: String,
    /// The `newmtl` line.
    pub line: usize,
    pub kd: Option<Vec3A>,
    pub ks: Option<Vec3A>,
    pub tf: Option<Vec3A>,
    pub ke: Vec3A,
    pub ns: Option<f32>,
    /// `Ni` and its line.
    pub ni: Option<(f32, usize)>,
    pub dissolve: Option<f32>,
    pub transparency: Option<f32>,
    /// `illum` and its line.
    pub illum: Option<(u32, usize)>,
    pub map_kd: Option<TextureRef>,
    pub map_ks: Option<TextureRef>,
    pub map_d: Option<TextureRef>,
    /// Statements not modelled, with their lines.
    pub unmodelled: Vec<(usize, String)>,
}

impl MtlMaterial {
    fn named(name: &str, line: usize) -> MtlMaterial {
        MtlMaterial {
            name: name.to_string(),
            line,
            kd: None,
            ks: None,
            tf: None,
            ke: Vec3A::ZERO,
            ns: None,
            ni: None,
            dissolve: None,
            transparency: None,
            illum: None,
            map_kd: None,
            map_ks: None,
            map_d: None,
            unmodelled: Vec::new(),
        }
    }
}

/// Texture map statements whose file belongs in the bundle.
pub(crate) const MAP_STATEMENTS: &[&str] = &[
    "map_Kd", "map_Ks", "map_d", "map_Ka", "map_Ke", "map_Ns", "map_bump", "bump", "norm", "disp",
    "decal", "refl", "map_Pr", "map_Pm", "map_Ps", "map_Pc", "map_Pcr",
];

/// The file names the map statements of an MTL text refer to, with their line numbers (the
/// options before the name are skipped; the name is the rest of the line).
pub(crate) fn texture_files(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = strip_comment(line);
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else { continue };
        if !MAP_STATEMENTS.contains(&key) {
            continue;
        }
        let rest: Vec<&str> = words.collect();
        if let Ok(m) = parse_map_options(&rest)
            && !m.file.is_empty()
        {
            out.push((i + 1, m.file));
        }
    }
    out
}

fn strip_comment(line: &str) -> &str {
    line.split('#').next().unwrap_or("").trim()
}

/// A map statement's options and file name.
struct MapStatement {
    file: String,
    scale: [f32; 2],
    offset: [f32; 2],
    clamp: bool,
    /// Options tessera does not model, for the warning.
    ignored: Vec<String>,
}

/// How many numbers each option of a map statement takes (at most; `-o`, `-s`, `-t` take one
/// to three).
fn option_arity(option: &str) -> Option<usize> {
    match option {
        "-o" | "-s" | "-t" => Some(3),
        "-mm" => Some(2),
        "-bm" | "-boost" | "-texres" => Some(1),
        "-clamp" | "-blendu" | "-blendv" | "-cc" | "-imfchan" | "-type" => Some(1),
        _ => None,
    }
}

fn parse_map_options(words: &[&str]) -> Result<MapStatement, String> {
    let mut m = MapStatement {
        file: String::new(),
        scale: [1.0, 1.0],
        offset: [0.0, 0.0],
        clamp: false,
        ignored: Vec::new(),
    };
    let mut i = 0;
    while i < words.len() && words[i].starts_with('-') {
        let option = words[i];
        let Some(arity) = option_arity(option) else {
            return Err(format!("unknown map option {option:?}"));
        };
        i += 1;
        let mut values = Vec::new();
        while values.len() < arity && i < words.len() {
            let w = words[i];
            let numeric = w.parse::<f32>().is_ok();
            let word_value = matches!(
                option,
                "-clamp" | "-blendu" | "-blendv" | "-cc" | "-imfchan" | "-type"
            );
            if numeric || (word_value && values.is_empty()) {
                values.push(w);
                i += 1;
            } else {
                break;
            }
        }
        let number = |k: usize, default: f32| -> Result<f32, String> {
            values
                .get(k)
                .map_or(Ok(default), |v| {
                    v.parse::<f32>()
                        .map_err(|_| format!("{option}: {v:?} is not a number"))
                })
                .and_then(|v| {
                    if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(format!("{option}: {v} is not finite"))
                    }
                })
        };
        match option {
            "-s" => {
                let u = number(0, 1.0)?;
                m.scale = [u, number(1, u)?];
            }
            "-o" => m.offset = [number(0, 0.0)?, number(1, 0.0)?],
            "-clamp" => m.clamp = values.first() == Some(&"on"),
            // Blending flags of the default value change nothing that is modelled.
            "-blendu" | "-blendv" if values.first() == Some(&"on") => {}
            _ => m
                .ignored
                .push(format!("{option} {}", values.join(" ")).trim().to_string()),
        }
    }
    m.file = words[i..].join(" ");
    Ok(m)
}

/// Parse the MTL text of file `file` (a bundle path); texture names are resolved against the
/// file's folder by `resolve`, which also checks that they stay inside the scene's folder.
pub(crate) fn parse(
    file: &str,
    text: &str,
    resolve: &dyn Fn(usize, &str) -> Result<String, SceneError>,
) -> Result<Vec<MtlMaterial>, SceneError> {
    let mut out: Vec<MtlMaterial> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let line = strip_comment(raw);
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else { continue };
        let rest: Vec<&str> = words.collect();
        let at = |message: String| SceneError::at(file, n, message);
        if key == "newmtl" {
            let name = rest.join(" ");
            if name.is_empty() {
                return Err(at("`newmtl` needs a material name".into()));
            }
            out.push(MtlMaterial::named(&name, n));
            continue;
        }
        let Some(m) = out.last_mut() else {
            return Err(at(format!("`{key}` before any `newmtl`")));
        };
        let number = |k: usize| -> Result<f32, SceneError> {
            let w = rest
                .get(k)
                .ok_or_else(|| at(format!("`{}` needs a number", line.trim())))?;
            let v: f32 = w
                .parse()
                .map_err(|_| at(format!("`{}`: {w:?} is not a number", line.trim())))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(at(format!("`{}`: {w} is not finite", line.trim())))
            }
        };
        // `K? r [g b]`: one number is grey; `spectral` and `xyz` forms are not modelled.
        let colour = |lo: f32, hi: f32| -> Result<Vec3A, SceneError> {
            if matches!(rest.first(), Some(&"spectral") | Some(&"xyz")) {
                return Err(at(format!(
                    "`{}`: only r g b colours are supported",
                    line.trim()
                )));
            }
            let r = number(0)?;
            let c = if rest.len() >= 3 {
                Vec3A::new(r, number(1)?, number(2)?)
            } else if rest.len() == 1 {
                Vec3A::splat(r)
            } else {
                return Err(at(format!(
                    "`{}` needs three numbers (r g b) or one",
                    line.trim()
                )));
            };
            if c.min_element() < lo || c.max_element() > hi {
                return Err(at(format!(
                    "material '{}': `{}` must be within [{lo}, {hi}] in every channel",
                    m.name,
                    line.trim()
                )));
            }
            Ok(c)
        };
        let map = |srgb: bool| -> Result<TextureRef, SceneError> {
            let s = parse_map_options(&rest).map_err(|e| at(format!("`{key}`: {e}")))?;
            if s.file.is_empty() {
                return Err(at(format!("`{key}` names no file")));
            }
            Ok(TextureRef {
                file: resolve(n, &s.file)?,
                line: n,
                srgb,
                scale: s.scale,
                offset: s.offset,
                clamp: s.clamp,
                ignored_options: s.ignored,
                pattern: None,
            })
        };
        match key {
            "Kd" => m.kd = Some(colour(0.0, 1.0)?),
            "Ks" => m.ks = Some(colour(0.0, 1.0)?),
            "Tf" => m.tf = Some(colour(0.0, 1.0)?),
            "Ke" => m.ke = colour(0.0, 1e30)?,
            "Ka" | "map_Ka" => {} // ambient light has no meaning in a physically based renderer
            "Ns" => {
                let v = number(0)?;
                if v < 0.0 {
                    return Err(at(format!("material '{}': Ns {v} must be ≥ 0", m.name)));
                }
                m.ns = Some(v);
            }
            "Ni" => m.ni = Some((number(0)?, n)),
            "d" => {
                // `d -halo f` is not modelled.
                if rest.first() == Some(&"-halo") {
                    m.unmodelled.push((n, line.to_string()));
                    continue;
                }
                let v = number(0)?;
                if !(0.0..=1.0).contains(&v) {
                    return Err(at(format!(
                        "material '{}': d {v} must be in [0, 1]",
                        m.name
                    )));
                }
                m.dissolve = Some(v);
            }
            "Tr" => {
                let v = number(0)?;
                if !(0.0..=1.0).contains(&v) {
                    return Err(at(format!(
                        "material '{}': Tr {v} must be in [0, 1]",
                        m.name
                    )));
                }
                m.transparency = Some(v);
            }
            "illum" => {
                let v = number(0)?;
                if !(0.0..=10.0).contains(&v) || v.fract() != 0.0 {
                    return Err(at(format!(
                        "material '{}': illum {v} must be an integer in 0..=10",
                        m.name
                    )));
                }
                m.illum = Some((v as u32, n));
            }
            "map_Kd" => m.map_kd = Some(map(true)?),
            "map_Ks" => m.map_ks = Some(map(true)?),
            "map_d" => m.map_d = Some(map(false)?),
            // The sharpness of reflections of a reflection map: no such map is modelled.
            "sharpness" => {}
            _ => m.unmodelled.push((n, line.to_string())),
        }
    }
    Ok(out)
}

/// Reflectance of faces with no material, or of a material with no `Kd`.
pub const DEFAULT_KD: f32 = 0.5;
/// The index of refraction of a dielectric with no `Ni`.
pub const DEFAULT_NI: f32 = 1.5;

/// GGX roughness `α` for a Phong exponent `Ns`: `α = √(2 / (Ns + 2))`, the exponent of a
/// Blinn–Phong lobe matched to a microfacet distribution's width (Walter et al. 2007, with
/// Beckmann's `α` used for GGX), within [0.001, 1]. `Ns` 0 gives 1 (very rough), 10 gives 0.41,
/// 100 gives 0.14, 1000 gives 0.045.
pub fn alpha_from_ns(ns: f32) -> f32 {
    (2.0 / (ns.max(0.0) + 2.0)).sqrt().clamp(1e-3, 1.0)
}

/// The tint of a dielectric's transmitted light from `Tf`: its hue, scaled so its largest
/// channel is 1. Applied at every crossing at full strength, a grey filter would darken glass
/// far beyond what files mean by it (the McGuire water box's water, `Tf 0.1`, would pass 1 % of
/// the light through its two surfaces); its strength is noted as not modelled.
fn transmission_tint(tf: Option<Vec3A>, dielectric: bool, notes: &mut Vec<String>) -> Vec3A {
    let Some(tf) = tf else {
        return Vec3A::ONE;
    };
    if !dielectric {
        return Vec3A::ONE;
    }
    let most = tf.max_element();
    if !(most > 0.0) {
        notes.push("`Tf 0 0 0` (an opaque filter): the glass stays clear".into());
        return Vec3A::ONE;
    }
    if most < 1.0 {
        notes.push(format!(
            "the strength of `Tf` ({most}): only its hue tints the transmitted light"
        ));
    }
    tf / most
}

/// What a material renders as: its statements interpreted (`scenes/README.md` says how), with
/// warnings for what it asks for and is not modelled (one warning a material).
pub(crate) fn interpret(
    m: &MtlMaterial,
    file: &str,
    warnings: &mut Vec<String>,
) -> Result<MaterialDesc, SceneError> {
    let mut notes: Vec<String> = m
        .unmodelled
        .iter()
        .map(|(line, s)| format!("`{s}` (line {line})"))
        .collect();
    for t in [&m.map_kd, &m.map_ks, &m.map_d].into_iter().flatten() {
        for o in &t.ignored_options {
            notes.push(format!("map option `{o}` (line {})", t.line));
        }
    }
    let illum = m.illum.map(|(v, _)| v);
    let has_ks = m.ks.is_some_and(|k| k.max_element() > 0.0) || m.map_ks.is_some();
    let model = match illum {
        Some(3 | 5 | 8) => SurfaceModel::Mirror,
        Some(4 | 6 | 7 | 9) => {
            let eta = match m.ni {
                Some((v, _)) if v > 0.0 => v,
                Some((v, line)) => {
                    return Err(SceneError::at(
                        file,
                        line,
                        format!(
                            "material '{}': Ni {v} must be > 0 (its illum makes it glass: Ni is its index of refraction)",
                            m.name
                        ),
                    ));
                }
                None => {
                    notes.push(format!(
                        "no `Ni` for a glass (illum {}): index of refraction {DEFAULT_NI}",
                        illum.unwrap_or(0)
                    ));
                    DEFAULT_NI
                }
            };
            SurfaceModel::Dielectric { eta }
        }
        Some(2) | None if has_ks => SurfaceModel::Glossy {
            alpha: alpha_from_ns(m.ns.unwrap_or(0.0)),
        },
        Some(10) => {
            notes.push("`illum 10` (shadow matte)".into());
            SurfaceModel::Diffuse
        }
        _ => SurfaceModel::Diffuse,
    };
    let dielectric = matches!(model, SurfaceModel::Dielectric { .. });
    let mut kd = match m.kd {
        Some(kd) => kd,
        None if m.map_kd.is_some() || dielectric => Vec3A::ONE,
        None => {
            warnings.push(format!(
                "{file}:{}: material '{}' has no Kd; using {DEFAULT_KD}",
                m.line, m.name
            ));
            Vec3A::splat(DEFAULT_KD)
        }
    };
    let mut ks = m.ks.unwrap_or(Vec3A::ZERO);
    if matches!(model, SurfaceModel::Mirror) && !has_ks {
        notes.push("a mirror (illum 3, 5 or 8) with no `Ks`: it reflects nothing".into());
    }
    // Light in = light out at most: a material whose Kd + Ks passes 1 is scaled down.
    if matches!(model, SurfaceModel::Glossy { .. } | SurfaceModel::Mirror) {
        let total = (kd + ks).max_element();
        if total > 1.0 && m.map_kd.is_none() && m.map_ks.is_none() {
            kd /= total;
            ks /= total;
            warnings.push(format!(
                "{file}:{}: material '{}': Kd + Ks reaches {total:.3}, more light than it receives; both scaled by 1/{total:.3}",
                m.line, m.name
            ));
        }
    }
    let opacity = if dielectric {
        // Glass is transparent by refraction; its `d` is not a cut-out.
        1.0
    } else {
        m.dissolve
            .or(m.transparency.map(|t| 1.0 - t))
            .unwrap_or(1.0)
    };
    let map_d = if dielectric { None } else { m.map_d.clone() };
    if opacity <= 0.0 && map_d.is_none() {
        notes.push("fully transparent (d 0 or Tr 1): nothing of it renders".into());
    }
    if m.ke.max_element() > 0.0 && (opacity < 1.0 || map_d.is_some()) {
        notes.push("transparency on an emitter: it emits from its whole surface".into());
    }
    let tf = transmission_tint(m.tf, dielectric, &mut notes);
    if !notes.is_empty() {
        warnings.push(format!(
            "{file}:{}: material '{}': not modelled, ignored: {}",
            m.line,
            m.name,
            notes.join("; ")
        ));
    }
    Ok(MaterialDesc {
        name: m.name.clone(),
        model,
        two_sided: true,
        kd,
        map_kd: m.map_kd.clone(),
        ks,
        map_ks: m.map_ks.clone(),
        tf,
        ke: m.ke,
        opacity: if m.ke.max_element() > 0.0 {
            1.0
        } else {
            opacity
        },
        map_d: if m.ke.max_element() > 0.0 {
            None
        } else {
            map_d
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(_: usize, name: &str) -> Result<String, SceneError> {
        Ok(format!("tex/{name}"))
    }

    #[test]
    fn statements_are_read_and_checked_with_their_lines() {
        let mtl = "# a library\nnewmtl wood\nKd 0.5\nKs 0.1 0.2 0.3\nNs 40 # shiny\nmap_Kd -s 2 2 -o 0.5 0.5 -bm 1 wood grain.png\nd 0.5\nillum 2\nPr 0.3\nnewmtl glass\nNi 1.5\nillum 7\nTf 0.9 0.9 0.9\n";
        let m = parse("m.mtl", mtl, &resolve).unwrap();
        assert_eq!(m.len(), 2);
        let wood = &m[0];
        assert_eq!((wood.name.as_str(), wood.line), ("wood", 2));
        assert_eq!(wood.kd, Some(Vec3A::splat(0.5)));
        assert_eq!(wood.ks, Some(Vec3A::new(0.1, 0.2, 0.3)));
        assert_eq!(wood.ns, Some(40.0));
        let t = wood.map_kd.as_ref().unwrap();
        assert_eq!(t.file, "tex/wood grain.png");
        assert_eq!((t.scale, t.offset, t.line), ([2.0, 2.0], [0.5, 0.5], 6));
        assert_eq!(t.ignored_options, ["-bm 1"]);
        assert_eq!(wood.dissolve, Some(0.5));
        assert_eq!(wood.unmodelled, [(9, "Pr 0.3".to_string())]);
        assert_eq!(m[1].ni, Some((1.5, 11)));
        assert_eq!(m[1].illum, Some((7, 12)));

        for (bad, line, needle) in [
            ("newmtl a\nKd 0 0\n", 2, "three numbers"),
            ("newmtl a\nKd 0.5 1.2 0.5\n", 2, "within [0, 1]"),
            ("newmtl a\nKe 1 -1 1\n", 2, "within"),
            ("newmtl a\nNs -3\n", 2, "≥ 0"),
            ("Kd 1 1 1\n", 1, "before any"),
            ("newmtl a\nillum 2.5\n", 2, "integer"),
            ("newmtl a\nmap_Kd -q 1 x.png\n", 2, "unknown map option"),
            ("newmtl a\nd nan\n", 2, "not"),
        ] {
            let e = parse("m.mtl", bad, &resolve).unwrap_err();
            assert_eq!(e.line, Some(line), "{bad:?}: {e}");
            assert!(e.message.contains(needle), "{bad:?}: {e}");
        }
        assert_eq!(
            texture_files("newmtl a\nmap_Kd -clamp on a b.png # x\nbump n.png\nKd 1 1 1\n"),
            [(2, "a b.png".to_string()), (3, "n.png".to_string())]
        );
    }

    fn one(mtl: &str) -> (MaterialDesc, Vec<String>) {
        let raw = parse("m.mtl", mtl, &resolve).unwrap();
        let mut w = Vec::new();
        (interpret(&raw[0], "m.mtl", &mut w).unwrap(), w)
    }

    #[test]
    fn illum_and_statements_choose_the_model() {
        assert_eq!(
            one("newmtl a\nKd 0.5 0.5 0.5\n").0.model,
            SurfaceModel::Diffuse
        );
        assert_eq!(
            one("newmtl a\nKd 0.5 0.5 0.5\nKs 0.2 0.2 0.2\nNs 98\nillum 2\n")
                .0
                .model,
            SurfaceModel::Glossy { alpha: 0.14142135 }
        );
        assert_eq!(
            one("newmtl a\nKd 0.5 0.5 0.5\nKs 0.2 0.2 0.2\nillum 1\n")
                .0
                .model,
            SurfaceModel::Diffuse
        );
        assert_eq!(
            one("newmtl a\nKs 0.9 0.9 0.9\nillum 5\n").0.model,
            SurfaceModel::Mirror
        );
        let (glass, w) = one("newmtl a\nNi 1.33\nTf 0.35 0.6 0.7\nd 0.3\nillum 7\n");
        assert_eq!(glass.model, SurfaceModel::Dielectric { eta: 1.33 });
        assert_eq!(
            (glass.tf, glass.opacity),
            (Vec3A::new(0.5, 0.6 / 0.7, 1.0), 1.0)
        );
        assert!(w[0].contains("only its hue"), "{w:?}");
        let (clear, w) = one("newmtl a\nNi 1.5\nillum 4\n");
        assert_eq!(clear.tf, Vec3A::ONE);
        assert!(w.is_empty(), "{w:?}");
        // Too bright: scaled to conserve energy, with a warning.
        let (m, w) = one("newmtl a\nKd 0.8 0.8 0.8\nKs 0.5 0.5 0.5\nNs 10\n");
        assert!(((m.kd + m.ks).max_element() - 1.0).abs() < 1e-6);
        assert!(w[0].contains("Kd + Ks reaches 1.300"), "{w:?}");
        // What is not modelled is listed once per material.
        let (_, w) = one("newmtl a\nKd 1 1 1\nbump b.png\nPr 0.5\n");
        assert_eq!(w.len(), 1);
        assert!(
            w[0].contains("`bump b.png` (line 3); `Pr 0.5` (line 4)"),
            "{w:?}"
        );
        let (cut, _) = one("newmtl a\nKd 1 1 1\nTr 0.25\n");
        assert_eq!(cut.opacity, 0.75);
        let e = parse("m.mtl", "newmtl a\nNi 0\nillum 4\n", &resolve)
            .and_then(|r| interpret(&r[0], "m.mtl", &mut Vec::new()))
            .unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!((alpha_from_ns(0.0) - 1.0).abs() < 1e-6 && alpha_from_ns(1e9) == 1e-3);
    }
}
