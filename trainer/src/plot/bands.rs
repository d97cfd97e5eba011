//! Curves of several groups on one chart: each group's value as a line with a shaded band
//! around it — ± one standard deviation over its seeds (`trainer compare`), or a confidence
//! interval (`trainer report`'s IQM and performance profiles). Published references are
//! dashed.

use std::path::Path;

use plotters::prelude::*;

use super::{write_png, PlotError};

/// One group's curve.
#[derive(Debug)]
pub struct Band<'a> {
    /// Legend name.
    pub name: &'a str,
    /// (x, value, band low, band high), sorted by x.
    pub points: Vec<(u64, f64, f64, f64)>,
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

/// What a chart says on its axes.
#[derive(Debug, Clone, Copy)]
pub struct Axes<'a> {
    /// The title above it.
    pub title: &'a str,
    /// The x axis (frames are labelled `20k`).
    pub x: &'a str,
    /// The y axis.
    pub y: &'a str,
}

fn draw(axes: &Axes<'_>, bands: &[Band<'_>], max_frame: u64, buf: &mut [u8]) -> Result<(), String> {
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let values = || bands.iter().flat_map(|b| b.points.iter());
    let y_max = values().map(|p| p.3.max(p.1)).fold(0.0f64, f64::max);
    let y_max = if y_max > 1.5 { y_max.max(10.0) } else { 1.0 };
    let y_min = values().map(|p| p.2.min(p.1)).fold(0.0f64, f64::min);
    let x_max = max_frame.max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(axes.title, ("sans-serif", 22))
        .margin(12)
        .margin_right(28) // room for the last x tick label
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0u64..x_max, y_min..y_max * 1.05)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(axes.x)
        .y_desc(axes.y)
        .x_labels(8)
        .x_label_formatter(&|f| super::frame_label(*f))
        .y_label_formatter(&|v| {
            if y_max > 1.5 {
                format!("{v:.0}")
            } else {
                format!("{v:.1}")
            }
        })
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, band) in bands.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        if band.points.iter().any(|p| p.3 > p.2) {
            let upper = band.points.iter().map(|&(f, _, _, high)| (f, high));
            let lower = band.points.iter().rev().map(|&(f, _, low, _)| (f, low));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    upper.chain(lower).collect::<Vec<_>>(),
                    color.mix(0.18).filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
        let line = band.points.iter().map(|&(f, m, _, _)| (f, m));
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
                        .map(|&(f, m, _, _)| Circle::new((f, m), 3, color.filled())),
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

/// Draws `bands` from x = 0 to `max_x` into `path` (PNG, written atomically).
pub fn write_bands(
    path: &Path,
    axes: &Axes<'_>,
    bands: &[Band<'_>],
    max_x: u64,
) -> Result<(), PlotError> {
    let mut buf = vec![0u8; (W * H * 3) as usize];
    draw(axes, bands, max_x, &mut buf).map_err(PlotError::Draw)?;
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
            points: vec![
                (0, 300.0, 300.0, 300.0),
                (10_000, 400.0, 400.0, 400.0),
                (20_000, 900.0, 900.0, 900.0),
            ],
            dashed: false,
        };
        let paper = Band {
            name: "DrQ-v2 (published), cartpole_balance",
            points: vec![(0, 250.0, 170.0, 330.0), (20_000, 375.0, 255.0, 495.0)],
            dashed: true,
        };
        let axes = Axes {
            title: "cartpole_balance",
            x: "frames",
            y: "evaluation return",
        };
        write_bands(&path, &axes, &[ours, paper], 20_000).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 8000, "a drawn chart: {} bytes", bytes.len());
        write_bands(
            &path,
            &Axes {
                title: "nothing",
                ..axes
            },
            &[],
            0,
        )
        .unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
