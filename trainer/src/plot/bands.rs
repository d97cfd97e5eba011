//! Learning curves of several groups on one chart: each group's mean as a line with a shaded
//! band of ± one standard deviation over its seeds (what `trainer compare` draws). Published
//! references are dashed.

use std::path::Path;

use plotters::prelude::*;

use super::{write_png, PlotError};

/// One group's curve.
#[derive(Debug)]
pub struct Band<'a> {
    /// Legend name.
    pub name: &'a str,
    /// (frame, mean, std), sorted by frame.
    pub points: Vec<(u64, f64, f64)>,
    /// Drawn dashed (a published reference).
    pub dashed: bool,
}

const W: u32 = 1040;
const H: u32 = 600;
const COLORS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(90, 90, 90),
];

fn draw(title: &str, bands: &[Band<'_>], max_frame: u64, buf: &mut [u8]) -> Result<(), String> {
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let values = || bands.iter().flat_map(|b| b.points.iter());
    let y_max = values().map(|p| p.1 + p.2).fold(10.0f64, f64::max);
    let y_min = values().map(|p| p.1 - p.2).fold(0.0f64, f64::min);
    let x_max = max_frame.max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .margin_right(28) // room for the last x tick label
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0u64..x_max, y_min..y_max * 1.05)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("frames")
        .y_desc("evaluation return (mean ± std over seeds)")
        .x_labels(8)
        .x_label_formatter(&|f| crate::compare::table::frame_label(*f))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, band) in bands.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        if band.points.iter().any(|p| p.2 > 0.0) {
            let upper = band.points.iter().map(|&(f, m, s)| (f, m + s));
            let lower = band.points.iter().rev().map(|&(f, m, s)| (f, m - s));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    upper.chain(lower).collect::<Vec<_>>(),
                    color.mix(0.18).filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
        let line = band.points.iter().map(|&(f, m, _)| (f, m));
        let style = color.stroke_width(2);
        let series = if band.dashed {
            chart.draw_series(DashedLineSeries::new(line, 8, 5, style))
        } else {
            chart.draw_series(LineSeries::new(line, style))
        };
        let dashed = band.dashed;
        series
            .map_err(|e| e.to_string())?
            .label(band.name)
            .legend(move |(x, y)| {
                if dashed {
                    PathElement::new(vec![(x, y), (x + 8, y)], color.stroke_width(2))
                } else {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                }
            });
        if !band.dashed {
            chart
                .draw_series(
                    band.points
                        .iter()
                        .map(|&(f, m, _)| Circle::new((f, m), 3, color.filled())),
                )
                .map_err(|e| e.to_string())?;
        }
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.85))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Draws `bands` from frame 0 to `max_frame` into `path` (PNG, written atomically).
pub fn write_bands(
    path: &Path,
    title: &str,
    bands: &[Band<'_>],
    max_frame: u64,
) -> Result<(), PlotError> {
    let mut buf = vec![0u8; (W * H * 3) as usize];
    draw(title, bands, max_frame, &mut buf).map_err(PlotError::Draw)?;
    write_png(path, &buf, W, H)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_bands_and_dashed_references() {
        let dir = std::env::temp_dir().join(format!("d3rq-bands-{}", std::process::id()));
        let path = dir.join("compare.png");
        let ours = Band {
            name: "D3rQ, pixels, cartpole_balance",
            points: vec![(0, 300.0, 0.0), (10_000, 400.0, 0.0), (20_000, 900.0, 0.0)],
            dashed: false,
        };
        let paper = Band {
            name: "DrQ-v2 (published), cartpole_balance",
            points: vec![(0, 250.0, 80.0), (20_000, 375.0, 120.0)],
            dashed: true,
        };
        write_bands(&path, "cartpole_balance", &[ours, paper], 20_000).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 8000, "a drawn chart: {} bytes", bytes.len());
        write_bands(&path, "nothing", &[], 0).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
