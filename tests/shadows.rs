//! Shadow rays on a fine mesh agree with an exact reference (issue: a 0.04 % disagreement with
//! Mitsuba 3 on the Stanford bunny). A bumpy sphere of 20,480 triangles — valleys full of
//! concave creases, where a shadow ray leaving one triangle may truly be blocked by its
//! neighbour — stands on a floor under one area light. Every sample is rendered twice with the
//! same random numbers: its shadow rays decided by the renderer (error-bound offsets, the BVH)
//! and by the exact f64 reference, so the difference between the images is the visibility
//! decisions alone. Tolerances are in standard errors of that paired difference; the same test
//! sees the leak of a normal-offset ray start (Mitsuba 3's), which proves it has the power to.

mod common;

use std::fmt::Write as _;

use common::*;
use tessera_job::{RenderSettings, SamplerKind};
use tessera_render::Scene;
use tessera_render::integrator::visibility_reference::NormalOffsetVisibility;
use tessera_render::integrator::{BvhVisibility, ExactVisibility};
use tessera_render::render::paired_difference;

/// An icosphere subdivided `levels` times, its radius displaced by a product of sines.
fn bumpy_sphere(levels: u32) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: usize, b: usize, v: &mut Vec<[f64; 3]>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push([
                    (v[a][0] + v[b][0]) / 2.0,
                    (v[a][1] + v[b][1]) / 2.0,
                    (v[a][2] + v[b][2]) / 2.0,
                ]);
                v.len() - 1
            })
        };
        let mut next = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let (ab, bc, ca) = (
                midpoint(a, b, &mut v),
                midpoint(b, c, &mut v),
                midpoint(c, a, &mut v),
            );
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    let v = v
        .into_iter()
        .map(|p| {
            let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            let d = [p[0] / len, p[1] / len, p[2] / len];
            let r = 0.5
                * (1.0
                    + 0.15
                        * (9.0 * d[0] + 1.0).sin()
                        * (11.0 * d[1] + 2.0).sin()
                        * (13.0 * d[2] + 3.0).sin());
            [d[0] * r, d[1] * r + 0.6, d[2] * r]
        })
        .collect();
    (v, f)
}

fn scene(dir: &TempDir) -> Scene {
    let (v, f) = bumpy_sphere(5);
    let mut obj = String::from("mtllib s.mtl\nusemtl bumps\n");
    for p in &v {
        writeln!(obj, "v {} {} {}", p[0], p[1], p[2]).unwrap();
    }
    for t in &f {
        writeln!(obj, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
    }
    let n = v.len();
    obj += "usemtl floor\nv -4 0 -4\nv -4 0 4\nv 4 0 4\nv 4 0 -4\n";
    writeln!(obj, "f {} {} {} {}", n + 1, n + 2, n + 3, n + 4).unwrap();
    // Facing down, above and to one side, so that light grazes across the bumps.
    obj += "usemtl light\nv 0.6 2.2 -0.4\nv 1.2 2.2 -0.4\nv 1.2 2.2 0.2\nv 0.6 2.2 0.2\n";
    writeln!(obj, "f {} {} {} {}", n + 5, n + 6, n + 7, n + 8).unwrap();
    let mtl = "newmtl bumps\nKd 0.8 0.8 0.8\nnewmtl floor\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0 0 0\nKe 20 20 20\n";
    let toml = "[camera]\neye = [0.3, 1.1, 2.2]\ntarget = [0.0, 0.6, 0.0]\nup = [0.0, 1.0, 0.0]\nvfov = 32.0\n\
                [film]\nwidth = 40\nheight = 40\n[[mesh]]\nobj = \"s.obj\"\n";
    load(&dir.write(&[("scene.toml", toml), ("s.obj", &obj), ("s.mtl", mtl)]))
}

#[test]
fn shadow_rays_on_a_fine_mesh_agree_with_the_exact_reference() {
    let dir = TempDir::new("shadows");
    let scene = scene(&dir);
    assert_eq!(scene.triangle_count(), 20480 + 4);
    let exact = ExactVisibility::new(&scene);
    let settings = RenderSettings {
        spp: 128,
        seed: 3,
        sampler: SamplerKind::Independent,
        max_depth: Some(2),
        ..scene.settings
    };
    let bumps = scene
        .materials
        .iter()
        .position(|m| m.name == "bumps")
        .unwrap() as u32;
    let renderer = paired_difference(&scene, &settings, &exact, &BvhVisibility)[&Some(bumps)];
    let (rel, se) = renderer.relative_difference();
    eprintln!(
        "bumps: renderer against exact {:+.5} ± {:.5} % over {} samples",
        100.0 * rel,
        100.0 * se,
        renderer.samples
    );
    assert!(renderer.samples > 100_000);
    // Within 4 standard errors of the paired difference, and below 1e-5 relative in any case
    // (the bunny's disagreement with Mitsuba 3 was 4e-4).
    assert!(rel.abs() <= 4.0 * se && rel.abs() < 1e-5, "{rel} ± {se}");
    // The same comparison sees a normal-offset ray start leak light through the creases.
    let offset = paired_difference(&scene, &settings, &exact, &NormalOffsetVisibility::MITSUBA)
        [&Some(bumps)];
    let (rel, se) = offset.relative_difference();
    eprintln!(
        "bumps: Mitsuba 3's normal offset against exact {:+.5} ± {:.5} %",
        100.0 * rel,
        100.0 * se
    );
    assert!(rel > 4.0 * se, "the test must see the leak: {rel} ± {se}");
}
