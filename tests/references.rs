//! The materials against independent renderers: one small scene per feature an OBJ/MTL file
//! can ask for (tests/data/materials, made by its `make_scenes.py`), each compared with a
//! reference at 16,384 spp (`references.sh`) from Mitsuba 3 or Blender's Cycles: Cycles for the
//! cut-out (Mitsuba's shadow rays ignore opacity) and the glass (Mitsuba 3 renders that scene
//! 0.15 % darker than both Cycles and tessera, z ≈ 2.5 at 65,536 spp). Each reference comes with
//! its own per-pixel variance of the mean (`.var.exr`, from 16 independent passes), so a
//! comparison's standard error counts both renderers' noise.
//!
//! Fixed seed, independent sampler (honest standard errors). Tolerances in standard errors:
//! the image mean per channel within `MEAN_Z`, every 8×8-pixel block mean within `BLOCK_Z`
//! (64 blocks × 3 channels per scene: |z| > 5 has probability about 1e-4 for correct
//! renderers). Run with `--nocapture` to see each feature's bias ± standard error.

mod common;

use common::reference::check_against;
use common::*;
use tessera_job::{LightSamplerKind, RenderSettings, SamplerKind};

fn check(feature: &str, reference_name: &str, spp: u32) {
    check_scene(
        &format!("tests/data/materials/{feature}/scene.toml"),
        reference_name,
        spp,
    );
}

/// The scene at `scene_file` (relative to the repository) against reference `reference_name`.
fn check_scene(scene_file: &str, reference_name: &str, spp: u32) {
    let feature = scene_file;
    let scene = load(&repo().join(scene_file));
    let settings = RenderSettings {
        spp,
        seed: 7,
        sampler: SamplerKind::Independent,
        light_sampler: LightSamplerKind::Power,
        max_depth: None,
        mis: true,
        environment_sampling: Default::default(),
    };
    let film = render(&scene, &settings);
    check_against(&film, &format!("{feature} ({spp} spp)"), reference_name);
}

/// `map_Kd` (PNG, sRGB, bilinear, repeated three times across the floor with `vt` beyond 1).
#[test]
fn textured_floor_matches_mitsuba() {
    check("textured", "materials-textured-mitsuba3", 1024);
}

/// `illum 5` (`Ks` 0.9): a perfect mirror reflecting the room, a red block and the emitter.
/// 4,096 spp: the floor lit by the emitter's image in the mirror is found by BSDF sampling
/// only, a skewed estimate whose variance 1,024 spp underestimates in some blocks.
#[test]
fn mirror_matches_mitsuba() {
    check("mirror", "materials-mirror-mitsuba3", 4096);
}

/// `illum 7` (`Ni` 1.5): a faceted glass sphere before a textured wall: refraction,
/// Fresnel, total internal reflection, and the caustic (found by BSDF sampling only, hence
/// 4,096 spp as for the mirror).
#[test]
fn glass_sphere_matches_cycles() {
    check("glass", "materials-glass-cycles", 4096);
}

/// Interpolated `vn` normals on a coarse diffuse sphere. Mitsuba 3 reflects light arriving
/// below a facet's geometric plane if it is above the shading normal's; tessera does not (the
/// light came through the object). That makes Mitsuba 0.044 ± 0.009 % brighter in red (the
/// ball's colour) at 8,192 spp, which this test's standard error (0.024 %) does not resolve.
#[test]
fn smooth_normals_match_mitsuba() {
    check("smooth", "materials-smooth-mitsuba3", 1024);
}

/// `Kd` + `Ks` with `Ns` (GGX) lit by a small and a large emitter: both MIS strategies matter.
#[test]
fn glossy_floor_matches_mitsuba() {
    check("glossy", "materials-glossy-mitsuba3", 1024);
}

/// `map_d` (PNG alpha): holes in a panel for camera rays, shadow rays and bounces.
#[test]
fn cutout_matches_cycles() {
    check("cutout", "materials-cutout-cycles", 1024);
}

/// An HDRI with a small, very bright sun (rooitou park, rotated 60° about +y: the envmap's
/// layout and `rotate_y` against Mitsuba's `envmap` and `to_world`), over a diffuse, a glossy
/// and a glass sphere on a diffuse floor.
#[test]
fn sky_sunny_hdri_matches_mitsuba() {
    check_scene("scenes/sky/hdri-a.toml", "sky-hdri-a-mitsuba3", 4096);
}

/// An overcast HDRI (Potsdamer Platz), no rotation.
#[test]
fn sky_overcast_hdri_matches_mitsuba() {
    check_scene("scenes/sky/hdri-b.toml", "sky-hdri-b-mitsuba3", 1024);
}

/// A constant sky (Mitsuba's `constant`).
#[test]
fn constant_sky_matches_mitsuba() {
    check_scene("scenes/sky/constant.toml", "sky-constant-mitsuba3", 1024);
}

/// A delta sun (Mitsuba's `directional`, its direction negated) under a dim constant sky.
#[test]
fn sun_matches_mitsuba() {
    check_scene("scenes/sky/sun.toml", "sky-sun-mitsuba3", 1024);
}
