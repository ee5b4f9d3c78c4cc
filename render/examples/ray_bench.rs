//! Rays per second of the BVH alone, on rays read from a file: the same rays another renderer
//! traces (`scripts/ray_bench.py` writes them with Mitsuba 3 and times Mitsuba on them), so
//! the two traversals are compared on identical work, with no integrator around them.
//!
//! The file holds little-endian f32 records of 7: origin, unit direction, `t_max` (infinite
//! for an unbounded ray). `closest` finds each ray's closest hit, `occluded` only whether the
//! segment is blocked. The rays are split into chunks of 1024 in file order over `THREADS`
//! threads; the best of `ROUNDS` timed passes is printed with the hit count (and, for
//! `closest`, the sum of the hit distances) to check that both renderers found the same hits.
//!
//! ```sh
//! cargo run --release -p tessera-render --example ray_bench -- SCENE.toml RAYS.f32 closest|occluded [THREADS] [ROUNDS]
//! ```

use std::time::Instant;

use glam::Vec3A;
use rayon::prelude::*;
use tessera_render::Scene;

/// One ray of the file.
struct Ray {
    origin: Vec3A,
    dir: Vec3A,
    t_max: f32,
}

fn read_rays(path: &str) -> Result<Vec<Ray>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    if bytes.len() % 28 != 0 {
        return Err(format!(
            "{path}: {} bytes is not a whole number of 7-float records",
            bytes.len()
        ));
    }
    Ok(bytes
        .chunks_exact(28)
        .map(|r| {
            let f = |k: usize| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap());
            Ray {
                origin: Vec3A::new(f(0), f(1), f(2)),
                dir: Vec3A::new(f(3), f(4), f(5)),
                t_max: f(6),
            }
        })
        .collect())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: ray_bench SCENE.toml RAYS.f32 closest|occluded [THREADS] [ROUNDS]";
    let (Some(scene_path), Some(rays_path), Some(kind)) = (args.get(1), args.get(2), args.get(3))
    else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let closest = match kind.as_str() {
        "closest" => true,
        "occluded" => false,
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    };
    // An optional count: argument `k`, or `default` where it is left out.
    let count = |k: usize, name: &str, default: usize| -> usize {
        args.get(k)
            .map_or(Ok(default), |s| s.parse())
            .unwrap_or_else(|e| {
                eprintln!("{name}: {e}");
                std::process::exit(2)
            })
    };
    let (threads, rounds) = (count(4, "THREADS", 0), count(5, "ROUNDS", 5));
    let fail = |e: String| -> ! {
        eprintln!("{e}");
        std::process::exit(1)
    };
    let bundle = tessera_scene::bundle::read(std::path::Path::new(scene_path))
        .unwrap_or_else(|e| fail(format!("{scene_path}: {e}")));
    let scene = Scene::load(&bundle).unwrap_or_else(|e| fail(format!("{scene_path}: {e}")));
    let rays = read_rays(rays_path).unwrap_or_else(|e| fail(e));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap_or_else(|e| fail(e.to_string()));
    let trace = |chunk: &[Ray]| -> (u64, f64) {
        let (mut hits, mut t_sum) = (0u64, 0.0f64);
        for r in chunk {
            if closest {
                if let Some(h) = scene.closest(r.origin, r.dir, r.t_max) {
                    hits += 1;
                    t_sum += h.t as f64;
                }
            } else if scene.occluded(r.origin, r.dir, r.t_max) {
                hits += 1;
            }
        }
        (hits, t_sum)
    };
    let mut best = f64::INFINITY;
    let mut result = (0, 0.0);
    for _ in 0..rounds.max(1) {
        let start = Instant::now();
        result = pool.install(|| {
            rays.par_chunks(1024)
                .map(trace)
                .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
        });
        best = best.min(start.elapsed().as_secs_f64());
    }
    println!(
        "{kind} rays {} seconds {best:.4} Mrays/s {:.3} hits {} t_sum {:.6e}",
        rays.len(),
        rays.len() as f64 / best / 1e6,
        result.0,
        result.1
    );
}
