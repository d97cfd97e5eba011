//! A grid of small line charts (two per row) sharing the x label, each with named series: what
//! `trainer-lab precision-check` draws (one panel per measure, candidate against other batches).

use std::path::Path;

use plotters::prelude::*;

use super::{write_png, PlotError};

/// One chart: a title and its (name, points) series.
#[derive(Debug)]
pub struct Panel<'a> {
    /// Chart title (what is measured).
    pub title: &'a str,
    /// Series as (legend name, (x, y) points).
    pub series: Vec<(&'a str, Vec<(f64, f64)>)>,
}

const PANEL_W: u32 = 480;
const PANEL_H: u32 = 360;
const TITLE_H: u32 = 40;

/// (columns, rows) of the grid for `n` panels.
fn grid(n: usize) -> (u32, u32) {
    let cols = n.clamp(1, 2) as u32;
    (cols, (n.max(1) as u32).div_ceil(cols))
}
const COLORS: [RGBColor; 3] = [RED, RGBColor(40, 90, 200), RGBColor(40, 150, 60)];

fn draw(
    title: &str,
    x_label: &str,
    panels: &[Panel<'_>],
    buf: &mut [u8],
    size: (u32, u32),
) -> Result<(), String> {
    let (cols, rows) = grid(panels.len());
    let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| e.to_string())?;
    let areas = root.split_evenly((rows as usize, cols as usize));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let points = || panel.series.iter().flat_map(|(_, p)| p.iter());
        let x_max = points().map(|p| p.0).fold(1.0f64, f64::max);
        let y_max = points()
            .map(|p| p.1)
            .filter(|y| y.is_finite())
            .fold(0.0f64, f64::max)
            .max(1e-6);
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, ("sans-serif", 16))
            .margin(8)
            .margin_right(24) // room for the last x tick label
            .x_label_area_size(32)
            .y_label_area_size(52)
            .build_cartesian_2d(0f64..x_max, 0f64..y_max * 1.1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .x_labels(5)
            .y_labels(6)
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (name, pts)) in panel.series.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draws `panels`, two per row, under `title` into `path` (PNG, written atomically).
pub fn write_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel<'_>],
) -> Result<(), PlotError> {
    let (cols, rows) = grid(panels.len());
    let (w, h) = (PANEL_W * cols, PANEL_H * rows + TITLE_H);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    draw(title, x_label, panels, &mut buf, (w, h)).map_err(PlotError::Draw)?;
    write_png(path, &buf, w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png_of_two_panels() {
        let dir = std::env::temp_dir().join(format!("d3rq-panels-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("panels.png");
        let line = |k: f64| (1..=4).map(|i| (i as f64, k * i as f64)).collect();
        let panels = [
            Panel {
                title: "weights",
                series: vec![("a", line(1.0)), ("b", line(2.0))],
            },
            Panel {
                title: "Q",
                series: vec![("a", line(0.1)), ("b", line(0.3))],
            },
        ];
        write_panels(&path, "test", "update", &panels).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(
            bytes.len() > 5000,
            "drawn, not blank: {} bytes",
            bytes.len()
        );
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let info = decoder.read_info().unwrap().info().clone();
        assert_eq!((info.width, info.height), (2 * PANEL_W, PANEL_H + TITLE_H));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
