//! Which material each pixel of a scene shows: for every pixel, the material every one of a
//! 4×4 grid of camera rays through it first hits, or none if they differ (an edge) or miss.
//! Writes one line per material (`index name`) to stdout and the mask as raw bytes (row-major,
//! one byte a pixel: the material's index, 255 for mixed or empty pixels) to `OUT`, for
//! comparing renders region by region.
//!
//! ```sh
//! cargo run --release -p tessera-render --example region_mask -- SCENE.toml OUT.mask
//! ```

use tessera_render::Scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(out)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: region_mask SCENE.toml OUT.mask");
        std::process::exit(2);
    };
    let bundle = tessera_scene::bundle::read(std::path::Path::new(path)).expect("scene");
    let scene = Scene::load(&bundle).expect("scene");
    let eye = scene.camera.eye();
    let mut mask = Vec::with_capacity(scene.pixel_count() as usize);
    for y in 0..scene.height {
        for x in 0..scene.width {
            let hit = |k: u32| {
                let (u, v) = ((k % 4) as f32 * 0.25 + 0.125, (k / 4) as f32 * 0.25 + 0.125);
                let dir = scene.camera.direction(x as f32 + u, y as f32 + v);
                scene
                    .bvh
                    .closest(eye, dir, f32::INFINITY)
                    .map(|h| scene.mesh.material_of[h.prim as usize])
            };
            let first = hit(0);
            let same = (1..16).all(|k| hit(k) == first);
            mask.push(match first {
                Some(m) if same && m < 255 => m as u8,
                _ => 255,
            });
        }
    }
    for (i, m) in scene.materials.iter().enumerate() {
        println!("{i} {}", m.name);
    }
    std::fs::write(out, mask).expect("write the mask");
}
