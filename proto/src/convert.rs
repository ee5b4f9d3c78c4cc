//! Wire ↔ job model, each conversion written once: settings, counters, batches and bundles.
//! Conversions from the wire are `TryFrom` and refuse what the job model cannot hold, with a
//! message naming the field.

use std::collections::BTreeMap;

use tessera_job::{BatchId, Bundle, PathStats, Tile, WorkItem};

/// A wire message the job model cannot hold.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct WireError(pub String);

impl From<&tessera_job::RenderSettings> for crate::RenderSettings {
    fn from(s: &tessera_job::RenderSettings) -> Self {
        use tessera_job::{LightSamplerKind as L, SamplerKind as S};
        crate::RenderSettings {
            spp: s.spp,
            seed: s.seed,
            light_sampler: match s.light_sampler {
                L::Uniform => crate::LightSampler::Uniform,
                L::Power => crate::LightSampler::Power,
                L::Spatial => crate::LightSampler::Spatial,
            } as i32,
            sampler: match s.sampler {
                S::Independent => crate::Sampler::Independent,
                S::Sobol => crate::Sampler::Sobol,
            } as i32,
            max_depth: s.max_depth.unwrap_or(0),
        }
    }
}

impl TryFrom<crate::RenderSettings> for tessera_job::RenderSettings {
    type Error = WireError;

    fn try_from(s: crate::RenderSettings) -> Result<Self, WireError> {
        use tessera_job::{LightSamplerKind as L, SamplerKind as S};
        let light_sampler = match crate::LightSampler::try_from(s.light_sampler) {
            Ok(crate::LightSampler::Uniform) => L::Uniform,
            Ok(crate::LightSampler::Power) => L::Power,
            Ok(crate::LightSampler::Spatial) => L::Spatial,
            _ => {
                return Err(WireError(format!(
                    "settings.light_sampler: unknown value {}",
                    s.light_sampler
                )));
            }
        };
        let sampler = match crate::Sampler::try_from(s.sampler) {
            Ok(crate::Sampler::Independent) => S::Independent,
            Ok(crate::Sampler::Sobol) => S::Sobol,
            _ => {
                return Err(WireError(format!(
                    "settings.sampler: unknown value {}",
                    s.sampler
                )));
            }
        };
        let settings = tessera_job::RenderSettings {
            spp: s.spp,
            seed: s.seed,
            light_sampler,
            sampler,
            max_depth: (s.max_depth > 0).then_some(s.max_depth),
        };
        settings
            .validate()
            .map_err(|e| WireError(format!("settings.{e}")))?;
        Ok(settings)
    }
}

impl From<&PathStats> for crate::RenderStats {
    fn from(s: &PathStats) -> Self {
        crate::RenderStats {
            rays: s.rays,
            segments: s.segments,
            paths: s.paths,
            non_finite: s.non_finite,
        }
    }
}

impl From<crate::RenderStats> for PathStats {
    fn from(s: crate::RenderStats) -> Self {
        PathStats {
            rays: s.rays,
            segments: s.segments,
            paths: s.paths,
            non_finite: s.non_finite,
            ..PathStats::default()
        }
    }
}

impl From<&WorkItem> for crate::Batch {
    fn from(w: &WorkItem) -> Self {
        crate::Batch {
            tile: w.id.tile,
            pass: w.id.pass,
            x: w.tile.x,
            y: w.tile.y,
            width: w.tile.width,
            height: w.tile.height,
            sample_begin: w.samples.start,
            sample_end: w.samples.end,
        }
    }
}

impl TryFrom<&crate::Batch> for WorkItem {
    type Error = WireError;

    /// A batch with a non-empty tile and sample range (whether it fits the job's film and
    /// sample count is for the receiver to check).
    fn try_from(b: &crate::Batch) -> Result<Self, WireError> {
        if b.width == 0 || b.height == 0 || b.sample_begin >= b.sample_end {
            return Err(WireError(format!(
                "batch (tile {}, pass {}): an empty tile or sample range",
                b.tile, b.pass
            )));
        }
        Ok(WorkItem {
            id: BatchId {
                tile: b.tile,
                pass: b.pass,
            },
            tile: Tile {
                x: b.x,
                y: b.y,
                width: b.width,
                height: b.height,
            },
            samples: b.sample_begin..b.sample_end,
        })
    }
}

impl From<&Bundle> for crate::FetchBundleReply {
    fn from(b: &Bundle) -> Self {
        crate::FetchBundleReply {
            name: b.name.clone(),
            scene_file: b.scene_file.clone(),
            files: b
                .files
                .iter()
                .map(|(path, contents)| crate::BundleFile {
                    path: path.clone(),
                    contents: contents.clone(),
                })
                .collect(),
        }
    }
}

impl From<crate::FetchBundleReply> for Bundle {
    fn from(r: crate::FetchBundleReply) -> Self {
        Bundle {
            name: r.name,
            scene_file: r.scene_file,
            files: r
                .files
                .into_iter()
                .map(|f| (f.path, f.contents))
                .collect::<BTreeMap<_, _>>(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tessera_job::{LightSamplerKind, RenderSettings, SamplerKind};

    #[test]
    fn settings_round_trip_and_bad_ones_are_named() {
        for &light_sampler in LightSamplerKind::ALL {
            for &sampler in SamplerKind::ALL {
                for max_depth in [None, Some(1), Some(9)] {
                    let s = RenderSettings {
                        spp: 77,
                        seed: 1 << 40,
                        light_sampler,
                        sampler,
                        max_depth,
                    };
                    let wire = crate::RenderSettings::from(&s);
                    assert_eq!(RenderSettings::try_from(wire), Ok(s));
                }
            }
        }
        let mut wire = crate::RenderSettings::from(&RenderSettings::default());
        wire.light_sampler = 99;
        let e = RenderSettings::try_from(wire).unwrap_err();
        assert!(e.0.contains("light_sampler"), "{e}");
        let mut wire = crate::RenderSettings::from(&RenderSettings::default());
        wire.spp = 0;
        assert!(
            RenderSettings::try_from(wire)
                .unwrap_err()
                .0
                .contains("spp")
        );
    }

    #[test]
    fn batches_and_bundles_round_trip() {
        let w = WorkItem {
            id: BatchId { tile: 3, pass: 2 },
            tile: Tile {
                x: 32,
                y: 64,
                width: 16,
                height: 8,
            },
            samples: 32..48,
        };
        assert_eq!(WorkItem::try_from(&crate::Batch::from(&w)), Ok(w));
        let empty = crate::Batch {
            sample_end: 0,
            ..Default::default()
        };
        assert!(WorkItem::try_from(&empty).is_err());
        let mut files = BTreeMap::new();
        files.insert("a.obj".to_string(), b"v 1 2 3".to_vec());
        let b = Bundle {
            name: "n".into(),
            scene_file: "s.toml".into(),
            files,
        };
        assert_eq!(Bundle::from(crate::FetchBundleReply::from(&b)), b);
    }
}
