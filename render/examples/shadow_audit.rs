//! Audit the shadow rays of a render against an exact reference: every sample of a scene is
//! rendered with the renderer's visibility test and, with the very same random numbers, with
//! others — the exact f64 reference ([`ExactVisibility`]) and Mitsuba 3's way of starting a ray
//! ([`NormalOffsetVisibility::MITSUBA`]) — so the differences between the images are the visibility
//! decisions alone, with no sampling noise between them. Prints, per region of the image (the
//! material the camera ray hits first), the relative difference of each against the exact
//! reference with its standard error, and counts of shadow rays on which the tests disagree,
//! split by whether the blocking triangle shares a vertex with the triangle the ray starts on.
//!
//! ```sh
//! cargo run --release -p tessera-render --features testing --example shadow_audit -- SCENE.toml [SPP] [MAX_DEPTH]
//! ```

use std::sync::atomic::{AtomicU64, Ordering};

use glam::Vec3A;
use tessera_job::{PathStats, RenderSettings, SamplerKind};
use tessera_render::Scene;
use tessera_render::geometry::offset_ray_origin;
use tessera_render::integrator::surface::SurfacePoint;
use tessera_render::integrator::visibility::SHADOW_EPSILON;
use tessera_render::integrator::visibility_reference::NormalOffsetVisibility;
use tessera_render::integrator::{BvhVisibility, ExactVisibility, Visibility};
use tessera_render::light::{Emitter, EmitterSample};
use tessera_render::render::paired_difference;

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
        let mitsuba =
            NormalOffsetVisibility::MITSUBA.occluded(scene, sp, r, emitter, wi, &mut scratch);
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
    let counts = Counts::default();
    let audit = Audit {
        exact: &exact,
        counts: &counts,
    };
    // Exact first, the others second: their differences to it, on the same samples.
    let tessera = paired_difference(&scene, &settings, &audit, &BvhVisibility);
    let mitsuba = paired_difference(&scene, &settings, &exact, &NormalOffsetVisibility::MITSUBA);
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
    for (region, t) in &tessera {
        let Some(m) = region else { continue };
        if t.first <= 0.0 {
            continue;
        }
        let (r, rse) = t.relative_difference();
        let (mr, mse) = mitsuba[region].relative_difference();
        let z = |v: f64, se: f64| if se > 0.0 { v / se } else { 0.0 };
        println!(
            "  {:<14} {:>9} samples  tessera {:+.4} ± {:.4} % (z {:+.1})   mitsuba-like offset {:+.4} ± {:.4} % (z {:+.1})",
            scene.materials[*m as usize].name,
            t.samples,
            100.0 * r,
            100.0 * rse,
            z(r, rse),
            100.0 * mr,
            100.0 * mse,
            z(mr, mse)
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
