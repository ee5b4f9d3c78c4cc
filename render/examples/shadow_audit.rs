//! Audit the shadow rays of a render against an exact reference: every sample of a scene is
//! rendered with the renderer's visibility test and, with the very same random numbers, with
//! others — the exact f64 reference ([`ExactVisibility`]) and Mitsuba 3's way of starting a ray
//! (the origin moved along the normal by `(1 + max|p|) · 1500 · 2⁻²⁴`, the shadow ray stopped
//! `10 ×` that fraction short) — so the differences between the images are the visibility
//! decisions alone, with no sampling noise between them. Prints, per region of the image (the
//! material the camera ray hits first), the relative difference of each against the exact
//! reference with its standard error, and counts of shadow rays on which the tests disagree,
//! split by whether the blocking triangle shares a vertex with the triangle the ray starts on.
//!
//! ```sh
//! cargo run --release -p tessera-render --example shadow_audit -- SCENE.toml [SPP] [MAX_DEPTH]
//! ```

// `!(x > 0.0)` is deliberate: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use glam::Vec3A;
use rayon::prelude::*;
use tessera_job::{PathStats, RenderSettings, SamplerKind};
use tessera_render::geometry::offset_ray_origin;
use tessera_render::integrator::direct::SurfacePoint;
use tessera_render::integrator::visibility::SHADOW_EPSILON;
use tessera_render::integrator::{BvhVisibility, ExactVisibility, Visibility, radiance_with};
use tessera_render::light::{Emitter, EmitterSample};
use tessera_render::sampler::Sampler;
use tessera_render::{LightSamplers, Scene};

/// Mitsuba 3's ray start (`Interaction::offset_p`, `spawn_ray_to`): the origin moved along the
/// geometric normal by `(1 + max|p|) · RayEpsilon`, `RayEpsilon = 1500 · 2⁻²⁴`, the ray stopped
/// `ShadowEpsilon = 10 · RayEpsilon` of its length short of the target (not offset).
struct MitsubaLikeVisibility;

const MITSUBA_RAY_EPSILON: f32 = 1500.0 / (1u32 << 24) as f32;

impl Visibility for MitsubaLikeVisibility {
    fn occluded(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        r: &EmitterSample,
        _emitter: &Emitter,
        wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool {
        stats.rays += 1;
        let mag = (1.0 + sp.p.abs().max_element()) * MITSUBA_RAY_EPSILON;
        let from = sp.p + sp.n * mag.copysign(sp.n.dot(wi));
        let d = r.p - from;
        let len = d.length();
        !(len > 0.0)
            || scene
                .bvh
                .occluded(from, d / len, len * (1.0 - 10.0 * MITSUBA_RAY_EPSILON))
    }
}

/// Counts of the renderer's shadow-ray decisions against the exact ones.
#[derive(Default)]
struct Counts {
    rays: AtomicU64,
    occluded_exact: AtomicU64,
    occluded_renderer: AtomicU64,
    /// The renderer says blocked, the exact test says not.
    false_shadow: AtomicU64,
    false_shadow_adjacent: AtomicU64,
    /// The renderer says free, the exact test says blocked.
    leak: AtomicU64,
    leak_adjacent: AtomicU64,
    /// The renderer's blocker shares a vertex with the ray's own triangle.
    renderer_blocker_adjacent: AtomicU64,
    exact_blocker_adjacent: AtomicU64,
    /// The same decisions for the Mitsuba-like test.
    mitsuba_false_shadow: AtomicU64,
    mitsuba_leak: AtomicU64,
    mitsuba_leak_adjacent: AtomicU64,
}

/// Returns the exact answer, counting how the renderer's and the Mitsuba-like test decided.
struct Audit<'a> {
    exact: &'a ExactVisibility,
    counts: &'a Counts,
}

fn shares_vertex(scene: &Scene, a: u32, b: u32) -> bool {
    let (ta, tb) = (
        scene.mesh.triangles[a as usize],
        scene.mesh.triangles[b as usize],
    );
    let (pa, pb) = (
        scene.mesh.vertices(a as usize),
        scene.mesh.vertices(b as usize),
    );
    ta.iter().any(|i| tb.contains(i)) || pa.iter().any(|v| pb.contains(v))
}

impl Visibility for Audit<'_> {
    fn occluded(
        &self,
        scene: &Scene,
        sp: &SurfacePoint,
        r: &EmitterSample,
        emitter: &Emitter,
        wi: Vec3A,
        stats: &mut PathStats,
    ) -> bool {
        let c = self.counts;
        let add = |counter: &AtomicU64| {
            counter.fetch_add(1, Ordering::Relaxed);
        };
        add(&c.rays);
        let mut scratch = PathStats::default();
        let renderer = BvhVisibility.occluded(scene, sp, r, emitter, wi, &mut scratch);
        let mitsuba = MitsubaLikeVisibility.occluded(scene, sp, r, emitter, wi, &mut scratch);
        stats.rays += 1;
        let exact_blocker = self.exact.blocker(sp.prim, sp.b, emitter.triangle, r.b);
        let exact = exact_blocker.is_some();
        // The renderer's blocker: the closest hit along its own shadow ray.
        let renderer_blocker = renderer.then(|| {
            let from = offset_ray_origin(sp.p, sp.p_error, sp.n, wi);
            let to = offset_ray_origin(r.p, r.p_error, emitter.normal, -wi);
            let d = to - from;
            let len = d.length();
            scene
                .bvh
                .closest(from, d / len, len * (1.0 - SHADOW_EPSILON))
                .map(|h| h.prim)
        });
        let renderer_adjacent = renderer_blocker
            .flatten()
            .is_some_and(|b| shares_vertex(scene, b, sp.prim));
        let exact_adjacent = exact_blocker.is_some_and(|b| shares_vertex(scene, b, sp.prim));
        if exact {
            add(&c.occluded_exact);
        }
        if renderer {
            add(&c.occluded_renderer);
        }
        if renderer_adjacent {
            add(&c.renderer_blocker_adjacent);
        }
        if exact_adjacent {
            add(&c.exact_blocker_adjacent);
        }
        if renderer && !exact {
            add(&c.false_shadow);
            if renderer_adjacent {
                add(&c.false_shadow_adjacent);
            }
        }
        if !renderer && exact {
            add(&c.leak);
            if exact_adjacent {
                add(&c.leak_adjacent);
            }
        }
        if mitsuba && !exact {
            add(&c.mitsuba_false_shadow);
        }
        if !mitsuba && exact {
            add(&c.mitsuba_leak);
            if exact_adjacent {
                add(&c.mitsuba_leak_adjacent);
            }
        }
        exact
    }
}

/// Per region: Σ L and Σ of each test's difference to the exact one (and of its square), in
/// the mean of the three channels.
#[derive(Default, Clone, Copy)]
struct Sums {
    samples: u64,
    exact: f64,
    renderer_diff: f64,
    renderer_diff2: f64,
    mitsuba_diff: f64,
    mitsuba_diff2: f64,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: shadow_audit SCENE.toml [SPP] [MAX_DEPTH]");
    let spp: u32 = args.get(2).map_or(16, |s| s.parse().expect("SPP"));
    let max_depth: Option<u32> = match args.get(3).map(String::as_str) {
        None => Some(2),
        Some("rr") => None,
        Some(d) => Some(d.parse().expect("MAX_DEPTH")),
    };
    let bundle = tessera_scene::bundle::read(std::path::Path::new(path)).expect("scene");
    let scene = Scene::load(&bundle).expect("scene");
    let exact = ExactVisibility::new(&scene);
    let settings = RenderSettings {
        spp,
        max_depth,
        sampler: SamplerKind::Independent,
        ..scene.settings
    };
    let lights = LightSamplers::new(settings.light_sampler, &scene.emitters);
    let counts = Counts::default();
    let audit = Audit {
        exact: &exact,
        counts: &counts,
    };
    let regions: Mutex<BTreeMap<String, Sums>> = Mutex::new(BTreeMap::new());
    let eye = scene.camera.eye();
    let mean3 = |v: Vec3A| (v.x as f64 + v.y as f64 + v.z as f64) / 3.0;
    (0..scene.height).into_par_iter().for_each(|y| {
        let mut local: BTreeMap<String, Sums> = BTreeMap::new();
        for x in 0..scene.width {
            let pixel = y as u64 * scene.width as u64 + x as u64;
            for index in 0..spp {
                let ray = |visibility: &dyn Fn(&mut Sampler, Vec3A, &mut PathStats) -> Vec3A| {
                    let mut sampler = Sampler::new(settings.sampler, settings.seed, pixel, index);
                    let (u, v) = sampler.get_2d();
                    let dir = scene.camera.direction(x as f32 + u, y as f32 + v);
                    (
                        dir,
                        visibility(&mut sampler, dir, &mut PathStats::default()),
                    )
                };
                let (dir, l_renderer) = ray(&|s, dir, st| {
                    radiance_with(&BvhVisibility, &scene, &lights, &settings, eye, dir, s, st)
                });
                let (_, l_mitsuba) = ray(&|s, dir, st| {
                    radiance_with(
                        &MitsubaLikeVisibility,
                        &scene,
                        &lights,
                        &settings,
                        eye,
                        dir,
                        s,
                        st,
                    )
                });
                let (_, l_exact) = ray(&|s, dir, st| {
                    radiance_with(&audit, &scene, &lights, &settings, eye, dir, s, st)
                });
                let region = scene
                    .bvh
                    .closest(eye, dir, f32::INFINITY)
                    .map_or("(background)".to_string(), |h| {
                        scene.material(h.prim).name.clone()
                    });
                let s = local.entry(region).or_default();
                let (le, lr, lm) = (mean3(l_exact), mean3(l_renderer), mean3(l_mitsuba));
                s.samples += 1;
                s.exact += le;
                s.renderer_diff += lr - le;
                s.renderer_diff2 += (lr - le) * (lr - le);
                s.mitsuba_diff += lm - le;
                s.mitsuba_diff2 += (lm - le) * (lm - le);
            }
        }
        let mut all = regions.lock().unwrap();
        for (k, v) in local {
            let s = all.entry(k).or_default();
            s.samples += v.samples;
            s.exact += v.exact;
            s.renderer_diff += v.renderer_diff;
            s.renderer_diff2 += v.renderer_diff2;
            s.mitsuba_diff += v.mitsuba_diff;
            s.mitsuba_diff2 += v.mitsuba_diff2;
        }
    });
    println!(
        "{}: {} triangles, {}x{}, {} spp, max_depth {}, independent sampler, seed {}",
        path,
        scene.triangle_count(),
        scene.width,
        scene.height,
        spp,
        settings.max_depth_name(),
        settings.seed
    );
    println!("difference of the image mean against exact visibility, per region (same samples):");
    for (region, s) in regions.lock().unwrap().iter() {
        if s.exact <= 0.0 {
            continue;
        }
        let n = s.samples as f64;
        let rel = |d: f64, d2: f64| {
            let mean = d / n;
            let var = (d2 / n - mean * mean).max(0.0) * n / (n - 1.0).max(1.0);
            let se = (var / n).sqrt();
            let m = s.exact / n;
            (
                100.0 * mean / m,
                100.0 * se / m,
                if se > 0.0 { mean / se } else { 0.0 },
            )
        };
        let (r, rse, rz) = rel(s.renderer_diff, s.renderer_diff2);
        let (m, mse, mz) = rel(s.mitsuba_diff, s.mitsuba_diff2);
        println!(
            "  {region:<14} {:>9} samples  tessera {r:+.4} ± {rse:.4} % (z {rz:+.1})   mitsuba-like offset {m:+.4} ± {mse:.4} % (z {mz:+.1})",
            s.samples
        );
    }
    let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
    println!("shadow rays: {}", g(&counts.rays));
    println!(
        "  blocked: exact {}, tessera {}; blocker shares a vertex with the ray's own triangle: exact {}, tessera {}",
        g(&counts.occluded_exact),
        g(&counts.occluded_renderer),
        g(&counts.exact_blocker_adjacent),
        g(&counts.renderer_blocker_adjacent)
    );
    println!(
        "  tessera against exact: {} false shadows ({} by a triangle sharing a vertex), {} leaks ({} past a triangle sharing a vertex)",
        g(&counts.false_shadow),
        g(&counts.false_shadow_adjacent),
        g(&counts.leak),
        g(&counts.leak_adjacent)
    );
    println!(
        "  mitsuba-like offset against exact: {} false shadows, {} leaks ({} past a triangle sharing a vertex)",
        g(&counts.mitsuba_false_shadow),
        g(&counts.mitsuba_leak),
        g(&counts.mitsuba_leak_adjacent)
    );
}
