//! Third-party Mitsuba 3 scenes (`scenes/mitsuba`, each with its source and licence) read from
//! their own XML and rendered by tessera, against Mitsuba 3 rendering the very same files
//! (`tests/data/mitsuba/xml_references.sh`: 16,384 spp in 16 independent passes, `scalar_rgb`,
//! whose pixel filter is the discretised one tessera samples). Both render at a small film: the
//! first `<film>`'s `width` and `height` are replaced in the scene's text, the one edit both
//! sides make. Tolerances as `tests/common/reference.rs` states them: the image mean per channel
//! within 4 combined standard errors, every 8×8 block within 5. Fixed seed, independent sampler.

mod common;

use common::reference::check_against;
use common::*;
use tessera_job::{Bundle, SamplerKind};
use tessera_render::Scene;

/// The scene text with its first film's `width` and `height` replaced (as
/// `xml_references.py`'s `small_film`).
fn small_film(text: &str, width: u32, height: u32) -> String {
    let start = text.find("<film").expect("a <film>");
    let end = start + text[start..].find("</film>").expect("</film>");
    let mut film = text[start..end].to_string();
    for (name, value) in [("width", width), ("height", height)] {
        let key = format!("<integer name=\"{name}\" value=\"");
        let at = film
            .find(&key)
            .unwrap_or_else(|| panic!("the film's {name}"))
            + key.len();
        let close = at + film[at..].find('"').unwrap();
        film.replace_range(at..close, &value.to_string());
    }
    format!("{}{film}{}", &text[..start], &text[end..])
}

fn check(name: &str, width: u32, height: u32, spp: u32) {
    let path = repo().join("scenes/mitsuba").join(name).join("scene.xml");
    let mut bundle: Bundle = tessera_scene::bundle::read(&path).unwrap();
    let text = String::from_utf8(bundle.files[&bundle.scene_file].clone()).unwrap();
    let file = bundle.scene_file.clone();
    bundle
        .files
        .insert(file, small_film(&text, width, height).into_bytes());
    let scene = Scene::load(&bundle).unwrap_or_else(|e| panic!("{name}: {e}"));
    for w in &scene.warnings {
        println!("{w}");
    }
    let mut settings = scene.settings;
    settings.spp = spp;
    settings.seed = 7;
    settings.sampler = SamplerKind::Independent;
    let film = render(&scene, &settings);
    check_against(
        &film,
        &format!("scenes/mitsuba/{name} ({spp} spp)"),
        &format!("mitsuba-{name}-mitsuba3"),
    );
}

/// Veach's MIS plates: four glossy (rough conductor) plates of increasing roughness under four
/// spherical lights of decreasing size and increasing radiance, `max_depth` 3.
#[test]
fn veach_mis_matches_mitsuba() {
    check("veach-mis", 128, 72, 2048);
}

/// Bitterli's Cornell box: diffuse walls and boxes, one area light (cubes and rectangles).
#[test]
fn bitterli_cornell_box_matches_mitsuba() {
    check("cornell-box", 64, 64, 1024);
}

/// Veach's bidirectional scene: a lamp behind glass, a rough metal, OBJ meshes.
#[test]
fn veach_bidir_matches_mitsuba() {
    check("veach-bidir", 64, 64, 2048);
}

/// "Modern Hall" (staircase2): a Mitsuba 0.5 file (upgraded), rough plastic and rough metal,
/// JPEG textures, thirteen area lights, glass.
#[test]
fn modern_hall_matches_mitsuba() {
    check("staircase2", 128, 72, 1024);
}

/// The spaceship's cockpit (its front section): a rough dielectric canopy (GGX), rough plastic
/// (`nonlinear`) and rough metal given by `eta` and `k`, a Mitsuba 0.5 file, `max_depth` 10.
#[test]
fn spaceship_cockpit_matches_mitsuba() {
    check("spaceship-cockpit", 128, 72, 1024);
}

/// Veach's "ajar" room (its teapots left out): lit only through a door ajar, JPEG textures
/// (one named with a space), a checkerboard on a rough conductor's reflectance with a `to_uv`.
#[test]
fn veach_ajar_matches_mitsuba() {
    check("veach-ajar", 128, 72, 2048);
}

/// A tiny scene file in a temporary folder, loaded.
fn inline_scene(dir: &TempDir, body: &str) -> Scene {
    let xml = format!(
        r#"<scene version="3.0.0">
        <sensor type="perspective"><float name="fov" value="1"/>
            <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
            <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/><rfilter type="box"/></film>
        </sensor>
        {body}
        </scene>"#
    );
    let path = dir.write(&[("scene.xml", &xml)]);
    load(&path)
}

fn centre(scene: &Scene, spp: u32) -> [f64; 3] {
    let mut settings = scene.settings;
    settings.spp = spp;
    let film = render(scene, &settings);
    let i = 4 * film.width as usize + 4;
    film.pixel_at(i).mean()
}

/// A point light over a diffuse plane, seen head-on through a 1° field of view: the plane's
/// radiance is `ρ/π · I / d²` (no noise: one delta light, direct light only).
#[test]
fn a_point_light_gives_its_inverse_square_irradiance() {
    let dir = TempDir::new("mitsuba-point");
    let plane = r#"<shape type="rectangle"><transform name="to_world"><scale value="10"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape>
        <integrator type="direct"/>"#;
    let point = format!(
        r#"{plane}<emitter type="point"><point name="position" x="0" y="0" z="2"/><rgb name="intensity" value="8"/></emitter>"#
    );
    let expected = 0.5 / std::f64::consts::PI * 8.0 / 4.0;
    let got = centre(&inline_scene(&dir, &point), 4)[0];
    assert!((got / expected - 1.0).abs() < 1e-3, "{got} vs {expected}");
    // A spot pointing down: full intensity on its axis; pointing away: nothing.
    let spot = |target: &str| {
        format!(
            r#"{plane}<emitter type="spot"><rgb name="intensity" value="8"/><transform name="to_world"><lookat origin="0, 0, 2" target="{target}" up="0, 1, 0"/></transform></emitter>"#
        )
    };
    let got = centre(&inline_scene(&dir, &spot("0, 0, 0")), 4)[0];
    assert!((got / expected - 1.0).abs() < 1e-3, "{got} vs {expected}");
    let away = centre(&inline_scene(&dir, &spot("3, 0, 0")), 4)[0];
    assert_eq!(away, 0.0);
}

/// `hide_emitters`: the camera sees through an area emitter (here to the black void behind
/// it); without it, the emitter's radiance.
#[test]
fn hide_emitters_lets_the_camera_see_through_emitters() {
    let dir = TempDir::new("mitsuba-hide");
    let scene = |hide: bool| {
        format!(
            r#"<integrator type="path"><boolean name="hide_emitters" value="{hide}"/></integrator>
            <shape type="rectangle"><emitter type="area"><rgb name="radiance" value="3"/></emitter></shape>"#
        )
    };
    assert_eq!(centre(&inline_scene(&dir, &scene(false)), 4), [3.0; 3]);
    assert_eq!(centre(&inline_scene(&dir, &scene(true)), 4), [0.0; 3]);
}
