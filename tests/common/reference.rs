//! A render against an independent renderer's reference image: the reference's mean
//! (`NAME.exr`) and the variance of that mean per pixel (`NAME.var.exr`, from its independent
//! passes) in `tests/data/references`, so a comparison's standard error counts both renderers'
//! noise. Tolerances in standard errors: the image mean per channel within `MEAN_Z`, every
//! 8×8-pixel block mean within `BLOCK_Z` (|z| > 5 has probability about 1e-4 per block and
//! channel for correct renderers).

use tessera_job::Film;
use tessera_job::exr::{self, RgbImage};

use super::repo;

const MEAN_Z: f64 = 4.0;
const BLOCK_Z: f64 = 5.0;
const BLOCK: usize = 8;

pub struct Reference {
    pub mean: RgbImage,
    pub variance_of_mean: RgbImage,
}

pub fn reference(name: &str) -> Reference {
    let dir = repo().join("tests/data/references");
    let read =
        |file: String| exr::read_rgb(&dir.join(&file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    Reference {
        mean: read(format!("{name}.exr")),
        variance_of_mean: read(format!("{name}.var.exr")),
    }
}

/// Mean, and variance of that mean, of ours and of the reference over a set of pixels.
#[derive(Default)]
struct Region {
    ours: [f64; 3],
    ours_var: [f64; 3],
    reference: [f64; 3],
    reference_var: [f64; 3],
}

impl Region {
    fn add(&mut self, film: &Film, r: &Reference, i: usize) {
        let (m, v) = (film.pixel_at(i).mean(), film.pixel_at(i).variance_of_mean());
        for c in 0..3 {
            self.ours[c] += m[c];
            self.ours_var[c] += v[c];
            self.reference[c] += r.mean.rgb[i][c] as f64;
            self.reference_var[c] += r.variance_of_mean.rgb[i][c] as f64;
        }
    }

    /// `(ours − reference) / reference` and its standard error, and the z score, per channel.
    fn compare(&self, c: usize) -> (f64, f64, f64) {
        let diff = self.ours[c] - self.reference[c];
        let se = (self.ours_var[c] + self.reference_var[c]).sqrt();
        let z = if se > 0.0 { diff / se } else { 0.0 };
        (diff / self.reference[c], se / self.reference[c], z)
    }
}

/// Compare `film` with reference `reference_name`; `label` names the render in the report
/// (printed) and in a failure.
pub fn check_against(film: &Film, label: &str, reference_name: &str) {
    let r = reference(reference_name);
    let feature = label;
    let (w, h) = (r.mean.width, r.mean.height);
    assert_eq!((film.width as usize, film.height as usize), (w, h));

    let mut image = Region::default();
    for i in 0..w * h {
        image.add(film, &r, i);
    }
    let mut report = format!("{feature} vs {reference_name}:");
    for c in 0..3 {
        let (rel, se, z) = image.compare(c);
        report += &format!(
            " {}: {:+.3} ± {:.3} % (z {:+.2})",
            ["R", "G", "B"][c],
            100.0 * rel,
            100.0 * se,
            z
        );
        assert!(
            z.abs() < MEAN_Z,
            "{report}\nimage mean, channel {c}: z = {z}"
        );
    }

    let mut worst = (0.0f64, 0, 0, 0);
    for by in 0..h / BLOCK {
        for bx in 0..w / BLOCK {
            let mut block = Region::default();
            for y in by * BLOCK..(by + 1) * BLOCK {
                for x in bx * BLOCK..(bx + 1) * BLOCK {
                    block.add(film, &r, y * w + x);
                }
            }
            for c in 0..3 {
                let z = block.compare(c).2;
                if z.abs() > worst.0.abs() {
                    worst = (z, bx, by, c);
                }
            }
        }
    }
    report += &format!(
        "; worst {BLOCK}×{BLOCK} block z {:+.2} (block {}, {}, channel {})",
        worst.0, worst.1, worst.2, worst.3
    );
    println!("{report}");
    assert!(
        worst.0.abs() < BLOCK_Z,
        "{report}\nblock ({}, {}) channel {}: z = {}",
        worst.1,
        worst.2,
        worst.3,
        worst.0
    );
}
