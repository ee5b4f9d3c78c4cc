//! The one canonical identity of a job. The coordinator's job id, the journal's header (what a
//! resume must match) and the workers' compatibility check all come from [`JobSpec::identity`],
//! so a new setting that changes pixels is added in one place and cannot be forgotten by one of
//! them.

use sha2::{Digest, Sha256};

use crate::settings::RenderSettings;

/// The version of the estimator's output. Bump it whenever a change makes any job render
/// different bits (a formula, a draw order, a rounding): journals and workers of another
/// estimator version are refused rather than merged into one image. `tessera-render` pins the
/// bits of a small render to this number in a test, so a change that forgets the bump fails.
pub const ESTIMATOR_VERSION: u32 = 7;

/// What a job is: the scene's bytes, its film, the settings, and the plan's shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobSpec {
    /// The scene bundle's content hash.
    pub bundle_hash: [u8; 32],
    pub width: u32,
    pub height: u32,
    pub settings: RenderSettings,
    /// Tile side in pixels.
    pub tile_size: u32,
    /// Samples per pixel in one batch.
    pub batch_spp: u32,
    /// The frame of a shot (`None`: a still). An animated scene's frame picks its camera; a
    /// numbered series' frame names its file. Two frames are two images even when their
    /// scenes are the same bytes.
    pub frame: Option<u32>,
}

impl JobSpec {
    /// Every field that identifies the job, in a fixed order, as (name, value): all that changes
    /// a pixel (the scene's bytes, the film, every setting but the sample count, the
    /// estimator's version) and the plan's shape. The sample count is left out on purpose: a
    /// job resumed with more samples is the same job, extended.
    pub fn identity(&self) -> Vec<(&'static str, String)> {
        let s = &self.settings;
        let mut fields = vec![
            ("estimator version", ESTIMATOR_VERSION.to_string()),
            ("scene bundle (content hash)", hex(&self.bundle_hash)),
            ("width", self.width.to_string()),
            ("height", self.height.to_string()),
            ("seed", s.seed.to_string()),
            ("light_sampler", s.light_sampler.name().to_string()),
            ("sampler", s.sampler.name().to_string()),
            ("max_depth", s.max_depth_name()),
            ("mis", s.mis_name().to_string()),
            (
                "environment_sampling",
                s.environment_sampling.name().to_string(),
            ),
            ("tile", self.tile_size.to_string()),
            ("batch_spp", self.batch_spp.to_string()),
        ];
        // A still's identity is what it was before shots existed: its journals still resume.
        if let Some(frame) = self.frame {
            fields.push(("frame", frame.to_string()));
        }
        fields
    }

    /// The id of the image the job makes: [`id`](Self::id) without the tile size and the batch
    /// length, which change how the work is cut but not one bit of the result. An EXR is
    /// stamped with it, so that a farm and `tessera render` of the same image agree byte for
    /// byte, and a later run can tell its own image from another.
    pub fn image_id(&self) -> String {
        let mut h = Sha256::new();
        h.update(b"tessera-image-v1");
        for (name, value) in self.identity() {
            if matches!(name, "tile" | "batch_spp") {
                continue;
            }
            for part in [name.as_bytes(), value.as_bytes()] {
                h.update((part.len() as u64).to_le_bytes());
                h.update(part);
            }
        }
        hex(&h.finalize()[..12])
    }

    /// The id of the job in a long-lived coordinator's queue: [`id`](Self::id) and the sample
    /// count. Two submissions of one scene at different sample counts are two jobs (two
    /// images); the same submission twice is one.
    pub fn queued_id(&self) -> String {
        let mut h = Sha256::new();
        h.update(b"tessera-queued-v1");
        for part in [self.id(), self.settings.spp.to_string()] {
            h.update((part.len() as u64).to_le_bytes());
            h.update(part.as_bytes());
        }
        hex(&h.finalize()[..12])
    }

    /// The job's id: the first 12 bytes, in hex, of a hash of [`identity`](Self::identity).
    pub fn id(&self) -> String {
        let mut h = Sha256::new();
        h.update(b"tessera-job-v2");
        for (name, value) in self.identity() {
            for part in [name.as_bytes(), value.as_bytes()] {
                h.update((part.len() as u64).to_le_bytes());
                h.update(part);
            }
        }
        hex(&h.finalize()[..12])
    }
}

/// The first 12 hex digits of a job id: what people read and type (commands accept any unique
/// prefix).
pub fn short_id(id: &str) -> &str {
    id.get(..12).unwrap_or(id)
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> JobSpec {
        JobSpec {
            bundle_hash: [7; 32],
            width: 64,
            height: 48,
            settings: RenderSettings::default(),
            tile_size: 32,
            batch_spp: 16,
            frame: None,
        }
    }

    #[test]
    fn every_setting_but_the_sample_count_changes_the_id() {
        let a = spec();
        let more_samples = JobSpec {
            settings: RenderSettings {
                spp: 4096,
                ..a.settings
            },
            ..a.clone()
        };
        assert_eq!(a.id(), more_samples.id());
        let changed = [
            JobSpec {
                bundle_hash: [8; 32],
                ..a.clone()
            },
            JobSpec {
                width: 65,
                ..a.clone()
            },
            JobSpec {
                settings: RenderSettings {
                    seed: 1,
                    ..a.settings
                },
                ..a.clone()
            },
            JobSpec {
                settings: RenderSettings {
                    light_sampler: crate::LightSamplerKind::Spatial,
                    ..a.settings
                },
                ..a.clone()
            },
            JobSpec {
                settings: RenderSettings {
                    sampler: crate::SamplerKind::Independent,
                    ..a.settings
                },
                ..a.clone()
            },
            JobSpec {
                settings: RenderSettings {
                    max_depth: Some(3),
                    ..a.settings
                },
                ..a.clone()
            },
            JobSpec {
                settings: RenderSettings {
                    mis: false,
                    environment_sampling: Default::default(),
                    ..a.settings
                },
                ..a.clone()
            },
            JobSpec {
                frame: Some(1),
                ..a.clone()
            },
            JobSpec {
                tile_size: 16,
                ..a.clone()
            },
            JobSpec {
                batch_spp: 8,
                ..a.clone()
            },
        ];
        for c in &changed {
            assert_ne!(a.id(), c.id(), "{c:?}");
        }
        // The image: the same whatever the tile and the batch (the last two), and never the
        // job's id.
        let (cut, image) = changed.split_at(changed.len() - 2);
        for c in cut {
            assert_ne!(a.image_id(), c.image_id(), "{c:?}");
        }
        for c in image {
            assert_eq!(a.image_id(), c.image_id(), "{c:?}");
        }
        assert_eq!(a.image_id(), more_samples.image_id());
        assert_ne!(a.image_id(), a.id());
        assert_eq!(a.id().len(), 24);
        assert_eq!(a.identity()[0].1, ESTIMATOR_VERSION.to_string());
    }
}
