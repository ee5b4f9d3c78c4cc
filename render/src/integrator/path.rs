//! The path: emission on the camera ray's first hit; at every vertex `L_direct` and a
//! continuation sampled from the BSDF, until Russian roulette ends it. With MIS on (the
//! default), emission found by a BSDF-sampled ray counts too, under the power-heuristic weight
//! against the emitter strategy that could have found it; after a Dirac bounce (a mirror, a
//! refraction) it counts whole, as no emitter sample could. With MIS off (the seed's
//! estimator), such emission counts only after a Dirac bounce.

use glam::Vec3A;
use tessera_job::{PathStats, RenderSettings};

use super::direct::{estimate_direct, power_heuristic};
use super::roulette::{RR_START_DEPTH, russian_roulette};
use super::surface::SurfacePoint;
use super::visibility::{BvhVisibility, Visibility};
use crate::geometry::offset_ray_origin;
use crate::light::LightSamplers;
use crate::sampler::{Block, Sampler};
use crate::scene::Scene;

/// The random numbers one path vertex uses: a block of dimensions of its sample's stream in
/// this order whatever the path hits — which emitter (1D), the point on it (2D), which lobe of
/// the BSDF (1D), the direction in it (2D), Russian roulette (1D) — so a sample's stream layout
/// never depends on its path. Where the sampler computes a block's numbers together in the
/// lanes of SIMD vectors (`sobol` with AVX2: [`Sampler::blocks_pay`]) all are computed as the
/// vertex starts; else the emitter, point and direction numbers are, and the lobe and roulette
/// numbers only if used (a Lambertian surface has one lobe; roulette starts at depth 3).
/// Either way their arithmetic overlaps the ray's traversal (computed where used they cost a
/// Cornell box render 8 %).
#[derive(Clone, Copy, Debug)]
struct VertexSamples {
    first: u32,
    /// The block's numbers: all of them where `whole`, else the emitter's, the point's and the
    /// direction's (the lobe's and the roulette's are not computed).
    numbers: Block,
    whole: bool,
}

impl VertexSamples {
    const LOBE: u32 = 2;
    const ROULETTE: u32 = 4;

    /// The next vertex's numbers, all of them where `whole` (what [`Sampler::blocks_pay`]
    /// says, asked once a path).
    #[inline]
    fn next(sampler: &mut Sampler, whole: bool) -> VertexSamples {
        let first = sampler.reserve(Block::DIMENSIONS);
        let numbers = if whole {
            sampler.get_block_at(first)
        } else {
            Block {
                d0: sampler.get_1d_at(first),
                d1: sampler.get_2d_at(first + 1),
                d2: 0.0,
                d3: sampler.get_2d_at(first + 3),
                d4: 0.0,
            }
        };
        VertexSamples {
            first,
            numbers,
            whole,
        }
    }

    #[inline]
    fn light(self) -> f32 {
        self.numbers.d0
    }

    #[inline]
    fn point(self) -> (f32, f32) {
        self.numbers.d1
    }

    #[inline]
    fn lobe(self, s: &Sampler) -> f32 {
        if self.whole {
            self.numbers.d2
        } else {
            s.get_1d_at(self.first + Self::LOBE)
        }
    }

    #[inline]
    fn bsdf(self) -> (f32, f32) {
        self.numbers.d3
    }

    #[inline]
    fn roulette(self, s: &Sampler) -> f32 {
        if self.whole {
            self.numbers.d4
        } else {
            s.get_1d_at(self.first + Self::ROULETTE)
        }
    }
}

/// What the vertex a continuation ray leaves from says about the emission it may find.
#[derive(Clone, Copy, Debug)]
struct Scattered {
    /// The vertex and its normal (turned to the side of its `wo`): the light sampler's pmf
    /// there is what the emitter strategy would have used.
    p: Vec3A,
    n: Vec3A,
    /// The BSDF sample's density per steradian.
    pdf: f32,
    /// From a Dirac lobe.
    delta: bool,
}

/// A path being traced: the radiance gathered so far, the throughput, the next ray.
#[derive(Clone, Copy, Debug)]
struct PathState {
    /// Radiance estimate so far.
    l: Vec3A,
    /// Path throughput β: the product of the continuation weights `f_r |cosθ| / pdf` (and the
    /// roulette's `1 / P`).
    beta: Vec3A,
    /// Path segments traced so far that hit a surface (the camera ray is the first).
    depth: u32,
    origin: Vec3A,
    /// Unit direction of the next segment.
    dir: Vec3A,
    /// `None` for the camera ray.
    from: Option<Scattered>,
}

/// One sample of the radiance arriving at the camera along the ray (`origin`, unit `dir`).
pub fn radiance(
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    origin: Vec3A,
    dir: Vec3A,
    sampler: &mut Sampler,
    stats: &mut PathStats,
) -> Vec3A {
    radiance_with(
        &BvhVisibility,
        scene,
        lights,
        settings,
        origin,
        dir,
        sampler,
        stats,
    )
}

/// The weight of emission `le` found at `hit` by the continuation from `from` (`None`: the
/// camera ray): whole for the camera ray and after a Dirac bounce; with MIS the power heuristic
/// against the emitter strategy; without MIS none (the emitter strategy counted it).
#[inline]
fn emission_weight(
    scene: &Scene,
    lights: &LightSamplers,
    mis: bool,
    from: Option<Scattered>,
    prim: u32,
    hit_point: Vec3A,
    dir: Vec3A,
) -> f32 {
    let Some(from) = from else {
        return 1.0;
    };
    if from.delta {
        return 1.0;
    }
    if !mis {
        return 0.0;
    }
    let Some(s) = scene.emitter_index(prim) else {
        return 0.0;
    };
    let e = &scene.emitters[s];
    let cos_theta_r = e.normal.dot(-dir);
    if !(cos_theta_r > 0.0) {
        return 0.0;
    }
    let pmf = lights.pmf_triangle(&scene.emitters, from.p, from.n, s);
    let dist2 = (hit_point - from.p).length_squared();
    let pdf_light = pmf / e.area * dist2 / cos_theta_r;
    power_heuristic(from.pdf, pdf_light)
}

/// `Le` of the emitters at infinity found by a ray that escaped the scene in unit direction
/// `dir`, each weighted as [`emission_weight`] weighs a triangle's: whole on the camera ray
/// (where an environment may be hidden) and after a Dirac bounce; with MIS by the power
/// heuristic of the BSDF's density against that light's `pmf · pdf(ω)`; without MIS not at
/// all (its emitter samples counted it).
#[inline]
fn escaped_radiance(
    scene: &Scene,
    lights: &LightSamplers,
    mis: bool,
    from: Option<Scattered>,
    dir: Vec3A,
) -> Vec3A {
    let whole = from.is_none_or(|f| f.delta);
    if !whole && !mis {
        return Vec3A::ZERO;
    }
    let mut l = Vec3A::ZERO;
    for (i, light) in scene.sky.lights.iter().enumerate() {
        if light.is_delta() {
            continue;
        }
        let (le, pdf) = light.radiance_and_pdf(dir, from.is_none(), lights.environment_sampling);
        if !(le.max_element() > 0.0) {
            continue;
        }
        let w = match from {
            Some(f) if !whole => power_heuristic(f.pdf, lights.pmf_infinite(i) * pdf),
            _ => 1.0,
        };
        l += le * w;
    }
    l
}

/// [`radiance`] with the shadow rays' test `visibility`.
#[allow(clippy::too_many_arguments)]
pub fn radiance_with(
    visibility: &impl Visibility,
    scene: &Scene,
    lights: &LightSamplers,
    settings: &RenderSettings,
    origin: Vec3A,
    dir: Vec3A,
    sampler: &mut Sampler,
    stats: &mut PathStats,
) -> Vec3A {
    let max_depth = settings.max_depth.unwrap_or(u32::MAX);
    let mis = settings.mis;
    let whole_blocks = sampler.blocks_pay();
    let mut path = PathState {
        l: Vec3A::ZERO,
        beta: Vec3A::ONE,
        depth: 0,
        origin,
        dir,
        from: None,
    };
    loop {
        let u = VertexSamples::next(sampler, whole_blocks);

        // Find the next vertex.
        stats.rays += 1;
        let hit = match path.from {
            None => scene.closest_seen_by_camera(path.origin, path.dir),
            Some(_) => scene.closest(path.origin, path.dir, f32::INFINITY),
        };
        let Some(hit) = hit else {
            if !scene.sky.is_empty() {
                path.l += path.beta * escaped_radiance(scene, lights, mis, path.from, path.dir);
            }
            break;
        };
        path.depth += 1;
        stats.segments += 1;
        let wo = -path.dir;
        let material = scene.material(hit.prim);

        // Emission: whole on the camera ray and after a Dirac bounce; weighted by MIS after a
        // BSDF sample.
        if material.is_emissive() {
            let le = scene.emitted(hit.prim, wo);
            if le.max_element() > 0.0 {
                let at = path.origin + path.dir * hit.t;
                let w = emission_weight(scene, lights, mis, path.from, hit.prim, at, path.dir);
                if w > 0.0 {
                    path.l += path.beta * le * w;
                }
            }
        }
        if path.depth >= max_depth {
            break;
        }
        let sp = SurfacePoint::at(scene, hit.prim, hit.b, wo);
        let bsdf = material.bsdf(&scene.textures, sp.uv, sp.front);
        if bsdf.is_black() {
            break;
        }
        let wo_local = sp.frame.to_local(wo);

        // Sample one emitter for direct lighting (not at a purely Dirac BSDF: it cannot reflect
        // an emitter sample).
        if bsdf.has_smooth() {
            path.l += path.beta
                * estimate_direct(
                    visibility,
                    scene,
                    lights,
                    &sp,
                    &bsdf,
                    wo_local,
                    mis,
                    u.light(),
                    u.point(),
                    stats,
                );
        }

        // Sample the BSDF for the continuation: β *= f_r |cosθ| / pdf.
        let lobe = if bsdf.chooses_a_lobe() {
            u.lobe(sampler)
        } else {
            0.0
        };
        let Some(bs) = bsdf.sample(wo_local, lobe, u.bsdf()) else {
            break;
        };
        // `path.depth < max_depth` here (the check after the emission above ended the path
        // otherwise), so the continuation's segment is at most the last one. Traced, it adds only
        // the emission it finds: without MIS that counts only after a Dirac bounce, so after a
        // smooth one the path is complete.
        if path.depth + 1 == max_depth && !mis && !bs.delta {
            break;
        }
        let wi = sp.frame.to_world(bs.wi).normalize();
        if !sp.sides_agree(wi, bs.wi) {
            break;
        }
        path.beta *= bs.weight;
        if !(path.beta.max_element() > 0.0) {
            break;
        }

        // Possibly terminate the path with Russian roulette.
        if path.depth >= RR_START_DEPTH {
            let Some(survive) = russian_roulette(path.beta, u.roulette(sampler)) else {
                break;
            };
            path.beta /= survive;
        }
        path.from = Some(Scattered {
            p: sp.p,
            n: sp.n,
            pdf: bs.pdf,
            delta: bs.delta,
        });
        path.dir = wi;
        path.origin = offset_ray_origin(sp.p, sp.p_error, sp.n, wi);
    }
    path.l
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::render_tile;
    use tessera_job::{LightSamplerKind, SamplerKind, Tile};

    fn cornell() -> Scene {
        Scene::load(&tessera_scene::bundle::embedded_default()).unwrap()
    }

    /// Every light sampler, both samplers, bounded and unbounded paths, with and without MIS.
    fn variants() -> Vec<RenderSettings> {
        let mut out = Vec::new();
        for &light_sampler in LightSamplerKind::ALL {
            for &sampler in SamplerKind::ALL {
                for (max_depth, mis) in [(None, true), (Some(3), true), (None, false)] {
                    out.push(RenderSettings {
                        spp: 4,
                        seed: 11,
                        light_sampler,
                        sampler,
                        max_depth,
                        mis,
                        environment_sampling: Default::default(),
                    });
                }
            }
        }
        out
    }

    const TILE: Tile = Tile {
        x: 96,
        y: 100,
        width: 24,
        height: 20,
    };

    /// The bits the estimator renders for a small job, per [`tessera_job::ESTIMATOR_VERSION`].
    /// If this fails, the estimator's output changed: bump `ESTIMATOR_VERSION` (so journals and
    /// workers of the old one are refused) and put the new version and digest here.
    /// The first 8 bytes (hex) of a SHA-256 of the sums `scene` renders in `tile`, samples
    /// 0..4, under each of `settings` in turn.
    fn digest(
        scene: &Scene,
        tile: &Tile,
        settings: impl IntoIterator<Item = RenderSettings>,
    ) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        for s in settings {
            let lights = scene.light_samplers(&s);
            let sums = render_tile(scene, &lights, &s, tile, 0..4, &mut PathStats::default());
            h.update(tessera_job::sums::encode_sums(&sums));
        }
        h.finalize()[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    #[test]
    fn the_estimator_version_pins_the_bits() {
        let digest = digest(&cornell(), &TILE, variants());
        assert_eq!(
            (tessera_job::ESTIMATOR_VERSION, digest.as_str()),
            (7, "eb57395948bc066e"),
            "the estimator's output changed: bump ESTIMATOR_VERSION and pin the new digest"
        );
    }

    /// The same pin over a whole image (the default settings, samples 0..4 of every pixel of
    /// the embedded Cornell box): changes that touch few pixels, like which of two triangles
    /// a ray through their shared edge hits, show here where a small tile may miss them.
    #[test]
    fn the_estimator_version_pins_the_bits_of_a_whole_image() {
        let scene = cornell();
        let tile = Tile {
            x: 0,
            y: 0,
            width: scene.width,
            height: scene.height,
        };
        let digest = digest(&scene, &tile, [RenderSettings::default()]);
        assert_eq!(
            (tessera_job::ESTIMATOR_VERSION, digest.as_str()),
            (7, "76c19843ff771e4e"),
            "the estimator's output changed: bump ESTIMATOR_VERSION and pin the new digest"
        );
    }

    /// A PNG of `w` × `h` texels (row-major from the top), encoded in memory.
    fn png(w: u32, h: u32, texels: &[[u8; 4]]) -> Vec<u8> {
        let image =
            image::RgbaImage::from_fn(w, h, |x, y| image::Rgba(texels[(y * w + x) as usize]));
        let mut bytes = std::io::Cursor::new(Vec::new());
        image.write_to(&mut bytes, image::ImageFormat::Png).unwrap();
        bytes.into_inner()
    }

    /// OBJ text built face by face: `v` (and `vt`, `vn`) lines with the face that uses them.
    #[derive(Default)]
    struct Obj {
        text: String,
        /// How many `v`, `vt` and `vn` lines so far (OBJ numbers each kind on its own).
        vertices: usize,
        uvs: usize,
        normals: usize,
    }

    impl Obj {
        fn usemtl(&mut self, name: &str) {
            self.text += &format!("usemtl {name}\n");
        }

        /// A polygon, counter-clockwise seen from the side its normal (and an emitter's light)
        /// points to, with texture coordinates `uv` or none.
        fn face(&mut self, corners: &[[f32; 3]], uv: Option<&[[f32; 2]]>) {
            let mut f = String::from("f");
            for (i, p) in corners.iter().enumerate() {
                self.vertices += 1;
                self.text += &format!("v {} {} {}\n", p[0], p[1], p[2]);
                match uv {
                    Some(uv) => {
                        self.uvs += 1;
                        self.text += &format!("vt {} {}\n", uv[i][0], uv[i][1]);
                        f += &format!(" {}/{}", self.vertices, self.uvs);
                    }
                    None => f += &format!(" {}", self.vertices),
                }
            }
            self.text += &(f + "\n");
        }

        /// A UV sphere (counter-clockwise seen from outside) with its shading normals.
        fn sphere(&mut self, centre: [f32; 3], r: f32, rings: usize, segments: usize) {
            let (first, first_normal) = (self.vertices, self.normals);
            for i in 0..=rings {
                let theta = std::f32::consts::PI * i as f32 / rings as f32;
                for j in 0..segments {
                    let phi = std::f32::consts::TAU * j as f32 / segments as f32;
                    let d = [
                        theta.sin() * phi.cos(),
                        theta.cos(),
                        theta.sin() * phi.sin(),
                    ];
                    self.text += &format!(
                        "v {} {} {}\nvn {} {} {}\n",
                        centre[0] + r * d[0],
                        centre[1] + r * d[1],
                        centre[2] + r * d[2],
                        d[0],
                        d[1],
                        d[2]
                    );
                    self.vertices += 1;
                    self.normals += 1;
                }
            }
            // Corner k of the sphere: its `v` and `vn` numbers.
            let at = |i: usize, j: usize| i * segments + j % segments + 1;
            for i in 0..rings {
                for j in 0..segments {
                    let quad = [at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)];
                    // At a pole two corners coincide: a triangle (no degenerate face).
                    let corners: Vec<usize> = match i {
                        0 => vec![quad[0], quad[2], quad[3]],
                        _ if i + 1 == rings => vec![quad[0], quad[1], quad[2]],
                        _ => quad.to_vec(),
                    };
                    let corners: Vec<String> = corners
                        .iter()
                        .map(|k| format!("{}//{}", first + k, first_normal + k))
                        .collect();
                    self.text += &format!("f {}\n", corners.join(" "));
                }
            }
        }
    }

    /// A small open box holding every material model tessera renders: Lambertian walls (one
    /// with an sRGB `map_Kd`), a glossy floor whose `Kd` is that texture too, a mirror, a glass
    /// sphere with smooth normals, a cut-out panel whose `map_d` has opaque, clear and partly
    /// clear texels, a veil of constant opacity `d 0.6`, and two emitters of different colour and
    /// power (so the light samplers' choices differ). The panel and the veil stand where the
    /// ceiling light reaches the side the camera sees and cover much of the film: a cut-out's
    /// pass or stop is a coin toss, and only many of them make a small change to it show.
    fn every_material() -> Scene {
        let mtl = "newmtl white\nKd 0.7 0.7 0.7\n\
                   newmtl red\nKd 0.6 0.1 0.1\n\
                   newmtl green\nKd 0.1 0.6 0.1\n\
                   newmtl checker\nmap_Kd checker.png\n\
                   newmtl floor\nKd 0.5 0.5 0.5\nKs 0.4 0.4 0.4\nNs 80\nmap_Kd -s 2 2 checker.png\nillum 2\n\
                   newmtl mirror\nKd 0.1 0.1 0.1\nKs 0.8 0.8 0.8\nillum 5\n\
                   newmtl glass\nNi 1.5\nTf 0.9 0.95 1\nillum 7\n\
                   newmtl board\nKd 0.8 0.3 0.2\nmap_d holes.png\n\
                   newmtl veil\nKd 0.2 0.3 0.8\nd 0.6\n\
                   newmtl light\nKd 0 0 0\nKe 12 12 10\n\
                   newmtl lamp\nKd 0 0 0\nKe 1 3 6\n";
        let mut obj = Obj::default();
        obj.text += "mtllib m.mtl\n";
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        obj.usemtl("white");
        obj.face(
            &[
                [-1.0, 2.0, -1.0],
                [-1.0, 2.0, 1.0],
                [1.0, 2.0, 1.0],
                [1.0, 2.0, -1.0],
            ],
            None,
        );
        obj.usemtl("red");
        obj.face(
            &[
                [1.0, 0.0, -1.0],
                [1.0, 2.0, -1.0],
                [1.0, 2.0, 1.0],
                [1.0, 0.0, 1.0],
            ],
            None,
        );
        obj.usemtl("green");
        obj.face(
            &[
                [-1.0, 0.0, -1.0],
                [-1.0, 0.0, 1.0],
                [-1.0, 2.0, 1.0],
                [-1.0, 2.0, -1.0],
            ],
            None,
        );
        obj.usemtl("checker");
        obj.face(
            &[
                [-1.0, 0.0, 1.0],
                [1.0, 0.0, 1.0],
                [1.0, 2.0, 1.0],
                [-1.0, 2.0, 1.0],
            ],
            Some(&[[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]]),
        );
        obj.usemtl("floor");
        obj.face(
            &[
                [-1.0, 0.0, -1.0],
                [1.0, 0.0, -1.0],
                [1.0, 0.0, 1.0],
                [-1.0, 0.0, 1.0],
            ],
            Some(&square),
        );
        obj.usemtl("mirror");
        obj.face(
            &[
                [-0.99, 0.2, -0.3],
                [-0.99, 0.2, 0.8],
                [-0.99, 1.5, 0.8],
                [-0.99, 1.5, -0.3],
            ],
            None,
        );
        obj.usemtl("glass");
        obj.sphere([0.35, 0.4, 0.2], 0.4, 6, 10);
        obj.usemtl("board");
        obj.face(
            &[
                [-0.9, 0.05, -0.1],
                [0.0, 0.05, -0.1],
                [0.0, 1.3, -0.1],
                [-0.9, 1.3, -0.1],
            ],
            Some(&square),
        );
        obj.usemtl("veil");
        obj.face(
            &[
                [-0.3, 0.9, 0.4],
                [0.9, 0.9, 0.4],
                [0.9, 1.8, 0.4],
                [-0.3, 1.8, 0.4],
            ],
            None,
        );
        obj.usemtl("light");
        obj.face(
            &[
                [-0.3, 1.99, -0.3],
                [0.3, 1.99, -0.3],
                [0.3, 1.99, 0.3],
                [-0.3, 1.99, 0.3],
            ],
            None,
        );
        obj.usemtl("lamp");
        obj.face(
            &[
                [0.99, 1.2, 0.0],
                [0.99, 1.2, 0.5],
                [0.99, 1.6, 0.5],
                [0.99, 1.6, 0.0],
            ],
            None,
        );
        // sRGB colours, and an alpha mask in diagonal stripes: opaque, clear, and two partly
        // clear (where a ray's pass is a coin toss, which the cut-out test decides).
        let checker: Vec<[u8; 4]> = (0..16)
            .map(|i| {
                if (i + i / 4) % 2 == 0 {
                    [230, 200, 40, 255]
                } else {
                    [30, 60, 200, 255]
                }
            })
            .collect();
        let holes: Vec<[u8; 4]> = (0..16)
            .map(|i| [255, 255, 255, [255, 0, 96, 192][(i + i / 4) % 4]])
            .collect();
        let toml = "[camera]\neye = [0.0, 1.0, -3.4]\ntarget = [0.0, 0.9, 0.0]\n\
                    up = [0.0, 1.0, 0.0]\nvfov = 40.0\n[film]\nwidth = 32\nheight = 32\n\
                    [[mesh]]\nobj = \"s.obj\"\n";
        let files = [
            ("scene.toml", toml.as_bytes().to_vec()),
            ("s.obj", obj.text.into_bytes()),
            ("m.mtl", mtl.as_bytes().to_vec()),
            ("checker.png", png(4, 4, &checker)),
            ("holes.png", png(4, 4, &holes)),
        ];
        let bundle = tessera_job::Bundle {
            name: "every-material".into(),
            scene_file: "scene.toml".into(),
            files: files.into_iter().map(|(n, b)| (n.to_string(), b)).collect(),
        };
        let scene = Scene::load(&bundle).unwrap();
        assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
        scene
    }

    /// [`the_estimator_version_pins_the_bits`] for what the Lambertian Cornell box cannot
    /// reach: every BSDF model, textures, both kinds of cut-out, emitters found directly and
    /// after Dirac bounces, MIS on and off (bounded and not), every light sampler and both
    /// samplers, over the whole film of [`every_material`]. Each of these changes, tried once,
    /// failed it: `× 1.0001` on the GGX lobe, on glass's refracted weight, on the mirror's
    /// weight, on a texture's colour, on a cut-out's opacity (texture and constant) and its
    /// stop threshold, on the power heuristic and on the BSDF-side MIS density. If it fails,
    /// bump `ESTIMATOR_VERSION` and pin both digests anew.
    #[test]
    fn the_estimator_version_pins_the_bits_of_every_material() {
        use crate::material::{Param, Surface};
        let scene = every_material();
        // The exhaustive match makes a new model a compile error here until the scene has it.
        // Mitsuba's models (issue 34) are not in this pinned scene yet (adding them changes
        // the digest and the estimator version); their unit tests pin them against Mitsuba.
        let mut models = [false; 5];
        for m in &scene.materials {
            models[match m.surface {
                Surface::Diffuse { .. } => 0,
                Surface::Glossy { .. } => 1,
                Surface::Mirror { .. } => 2,
                Surface::Dielectric { .. } => 3,
                Surface::Conductor { .. }
                | Surface::Plastic { .. }
                | Surface::RoughDielectric { .. }
                | Surface::ThinDielectric { .. } => 4,
            }] = true;
        }
        assert_eq!(
            models,
            [true, true, true, true, false],
            "every model in the scene"
        );
        assert!(scene.materials.iter().any(|m| matches!(
            m.surface,
            Surface::Glossy {
                kd: Param::Texture(_),
                ..
            }
        )));
        assert!(
            scene
                .materials
                .iter()
                .any(|m| matches!(m.cutout, Some((_, Some(_)))))
        );
        assert!(
            scene
                .materials
                .iter()
                .any(|m| m.cutout == Some((0.6, None)))
        );
        assert!(scene.emitters.len() == 4 && scene.has_cutouts);
        let tile = Tile {
            x: 0,
            y: 0,
            width: scene.width,
            height: scene.height,
        };
        let mut settings = Vec::new();
        for &light_sampler in LightSamplerKind::ALL {
            for &sampler in SamplerKind::ALL {
                for (max_depth, mis) in [
                    (None, true),
                    (Some(3), true),
                    (None, false),
                    (Some(3), false),
                ] {
                    settings.push(RenderSettings {
                        spp: 4,
                        seed: 3,
                        light_sampler,
                        sampler,
                        max_depth,
                        mis,
                        environment_sampling: Default::default(),
                    });
                }
            }
        }
        let digest = digest(&scene, &tile, settings);
        assert_eq!(
            (tessera_job::ESTIMATOR_VERSION, digest.as_str()),
            (7, "d1583f938f368fad"),
            "the estimator's output changed: bump ESTIMATOR_VERSION and pin the new digest"
        );
    }
}
