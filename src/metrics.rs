//! Error figures of an image against a reference: MSE over all pixels and channels, relMSE,
//! mean bias, optionally leaving masked pixels out.

/// Figures over the pixels kept (all three channels of each).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorFigures {
    pub mse: f64,
    /// `mean((x − r)² / (r² + 0.01))`.
    pub rel_mse: f64,
    /// `mean(x) − mean(r)`.
    pub bias: f64,
    pub pixels: usize,
}

impl ErrorFigures {
    pub fn rmse(&self) -> f64 {
        self.mse.sqrt()
    }

    /// `1 / (MSE · seconds)`: higher is better; constant in spp for a plain Monte Carlo estimator.
    pub fn efficiency(&self, seconds: f64) -> f64 {
        1.0 / (self.mse * seconds)
    }
}

/// Compare `image` with `reference` (same size, row-major); `exclude[i]` leaves pixel i out.
pub fn compare(
    image: &[[f32; 3]],
    reference: &[[f32; 3]],
    exclude: Option<&[bool]>,
) -> ErrorFigures {
    assert_eq!(
        image.len(),
        reference.len(),
        "image and reference differ in size"
    );
    let (mut se, mut rel, mut diff, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for (i, (x, r)) in image.iter().zip(reference).enumerate() {
        if exclude.is_some_and(|m| m[i]) {
            continue;
        }
        n += 1;
        for c in 0..3 {
            let d = x[c] as f64 - r[c] as f64;
            se += d * d;
            rel += d * d / (r[c] as f64 * r[c] as f64 + 0.01);
            diff += d;
        }
    }
    let count = (3 * n.max(1)) as f64;
    ErrorFigures {
        mse: se / count,
        rel_mse: rel / count,
        bias: diff / count,
        pixels: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_of_a_known_difference() {
        let r = vec![[1.0f32; 3]; 4];
        let mut x = r.clone();
        x[0] = [3.0, 1.0, 1.0];
        let all = compare(&x, &r, None);
        assert_eq!(all.mse, 4.0 / 12.0);
        assert_eq!(all.bias, 2.0 / 12.0);
        let masked = compare(&x, &r, Some(&[true, false, false, false]));
        assert_eq!((masked.mse, masked.pixels), (0.0, 3));
    }
}
