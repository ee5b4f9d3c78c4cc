//! Counters a render reports: rays traced, path segments, paths and their lengths. Workers send
//! them with their sums; the coordinator adds them up for its report.

/// Counters of a render (of a batch, a tile, a whole job).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PathStats {
    /// Closest-hit rays plus shadow rays.
    pub rays: u64,
    /// Path segments that hit a surface (camera ray included).
    pub segments: u64,
    /// Camera paths (samples).
    pub paths: u64,
    /// Samples whose estimate was not finite and was replaced by zero: must stay 0.
    pub non_finite: u64,
    /// The longest path, in segments.
    pub max_segments: u64,
    /// Paths by length: bucket k counts paths of [2^k, 2^(k+1)) segments (bucket 0: 0 or 1).
    pub length_histogram: [u64; 16],
}

impl PathStats {
    pub fn add(&mut self, o: &PathStats) {
        self.rays += o.rays;
        self.segments += o.segments;
        self.paths += o.paths;
        self.non_finite += o.non_finite;
        self.max_segments = self.max_segments.max(o.max_segments);
        for (a, b) in self.length_histogram.iter_mut().zip(&o.length_histogram) {
            *a += b;
        }
    }

    /// Count one finished path of `segments` segments.
    pub fn record_path(&mut self, segments: u64) {
        self.paths += 1;
        self.max_segments = self.max_segments.max(segments);
        let bucket = (63 - segments.max(1).leading_zeros()) as usize;
        self.length_histogram[bucket.min(15)] += 1;
    }

    /// The histogram in words: `1: n, 2-3: n, 4-7: n, …` (empty buckets left out), and the max.
    pub fn histogram_text(&self) -> String {
        let mut parts: Vec<String> = self
            .length_histogram
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(k, n)| match k {
                0 => format!("0-1: {n}"),
                _ => format!("{}-{}: {n}", 1u64 << k, (1u64 << (k + 1)) - 1),
            })
            .collect();
        parts.push(format!("max {}", self.max_segments));
        parts.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_fall_in_power_of_two_buckets() {
        let mut s = PathStats::default();
        for n in [0, 1, 2, 3, 4, 9] {
            s.record_path(n);
        }
        assert_eq!(s.paths, 6);
        assert_eq!(&s.length_histogram[..4], &[2, 2, 1, 1]);
        assert_eq!(s.histogram_text(), "0-1: 2, 2-3: 2, 4-7: 1, 8-15: 1, max 9");
    }
}
