//! The convergence plot: log–log RMSE against seconds, one labelled curve per variant, for all
//! pixels (left) and with the directly visible emitters left out (right). Drawn with plotters
//! into an RGB buffer with the DejaVu Sans font shipped in `assets/fonts/` (no system fonts
//! needed), saved as PNG atomically.

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

/// One variant's points: (seconds, RMSE).
pub struct Series {
    pub name: String,
    pub all: Vec<(f64, f64)>,
    pub nolight: Vec<(f64, f64)>,
}

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A tick label with two significant digits: 0.0012, 0.05, 3, 120.
fn tick(v: f64) -> String {
    if v.is_nan() || v <= 0.0 {
        return format!("{v}");
    }
    let decimals = (1 - v.log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

fn range(points: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = points
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::MAX, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
    if lo > hi {
        (1e-3, 1.0)
    } else {
        (lo / 1.5, hi * 1.5)
    }
}

pub fn rmse_against_seconds(path: &Path, title: &str, series: &[Series]) -> Result<()> {
    register_font();
    let (w, h) = (1400u32, 640u32);
    let mut buffer = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let root = root
            .titled(title, ("sans-serif", 26))
            .map_err(|e| anyhow!("{e}"))?;
        let panels = root.split_evenly((1, 2));
        let xs = range(series.iter().flat_map(|s| s.all.iter().map(|p| p.0)));
        let ys = range(
            series
                .iter()
                .flat_map(|s| s.all.iter().chain(&s.nolight).map(|p| p.1)),
        );
        for (panel, (label, pick)) in panels.iter().zip([
            (
                "all pixels",
                (|s: &Series| s.all.clone()) as fn(&Series) -> Vec<(f64, f64)>,
            ),
            ("directly visible emitters left out", |s: &Series| {
                s.nolight.clone()
            }),
        ]) {
            let mut chart = ChartBuilder::on(panel)
                .caption(label, ("sans-serif", 20))
                .margin(16)
                .x_label_area_size(50)
                .y_label_area_size(80)
                .build_cartesian_2d((xs.0..xs.1).log_scale(), (ys.0..ys.1).log_scale())
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_labels(8)
                .y_labels(8)
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| tick(*v))
                .light_line_style(WHITE)
                .x_desc("render time (seconds)")
                .y_desc("RMSE against the reference")
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 17))
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            for (i, s) in series.iter().enumerate() {
                let color = Palette99::pick(i).to_rgba();
                let points = pick(s);
                chart
                    .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
                    .map_err(|e| anyhow!("{e}"))?
                    .label(s.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
                    });
                chart
                    .draw_series(
                        points
                            .into_iter()
                            .map(|p| Circle::new(p, 3, color.filled())),
                    )
                    .map_err(|e| anyhow!("{e}"))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 15))
                .position(SeriesLabelPosition::LowerLeft)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    tessera_job::exr::write_atomically(path, |out| {
        let mut encoder = png::Encoder::new(out, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&buffer)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })?;
    Ok(())
}
