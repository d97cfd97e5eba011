//! PNG plots, drawn with plotters into a buffer and written atomically with the png crate: the
//! learning curve (evaluation return with the mean action and training episode returns against
//! frames); in `panels`, small side-by-side line charts (the precision check); in `bands`,
//! several groups' mean ± std curves on one chart (`trainer compare`).

use std::path::Path;

use plotters::prelude::*;

use crate::fsio::{write_atomically, WriteError};

mod bands;
mod panels;
pub use bands::{write_bands, Axes, Band};
pub use panels::{write_panels, Panel};

/// A frame count as the axes and tables print it: `20000` → `20k`, `1500` → `1.5k`, `800` →
/// `800`.
pub fn frame_label(frame: u64) -> String {
    if frame >= 1000 && frame.is_multiple_of(100) {
        let k = frame as f64 / 1000.0;
        if frame.is_multiple_of(1000) {
            format!("{}k", frame / 1000)
        } else {
            format!("{k}k")
        }
    } else {
        frame.to_string()
    }
}

/// Curve data.
#[derive(Debug, Default)]
pub struct Curve<'a> {
    /// Title line.
    pub title: &'a str,
    /// (frame, mean eval return).
    pub eval: &'a [(u64, f64)],
    /// (frame, training episode return).
    pub train: &'a [(u64, f64)],
}

/// Why the plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters failed (e.g. no usable font).
    #[error("drawing the learning curve: {0}")]
    Draw(String),
    /// Writing the file failed.
    #[error(transparent)]
    Write(#[from] WriteError),
}

const W: u32 = 960;
const H: u32 = 540;

fn draw(curve: &Curve<'_>, buf: &mut [u8]) -> Result<(), String> {
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let max_frame = curve
        .eval
        .iter()
        .chain(curve.train)
        .map(|p| p.0)
        .max()
        .unwrap_or(1)
        .max(1);
    let max_ret = curve
        .eval
        .iter()
        .chain(curve.train)
        .map(|p| p.1)
        .fold(10.0f64, f64::max);
    let min_ret = curve
        .eval
        .iter()
        .chain(curve.train)
        .map(|p| p.1)
        .fold(0.0f64, f64::min);
    let mut chart = ChartBuilder::on(&root)
        .caption(curve.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0u64..max_frame, min_ret..max_ret * 1.05)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("frames")
        .y_desc("episode return")
        .draw()
        .map_err(|e| e.to_string())?;
    let train_color = RGBColor(150, 180, 220);
    chart
        .draw_series(
            curve
                .train
                .iter()
                .map(|&(f, r)| Circle::new((f, r), 2, train_color.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("train episode")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, train_color.filled()));
    chart
        .draw_series(LineSeries::new(
            curve.eval.iter().copied(),
            RED.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("eval (mean action)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .draw_series(
            curve
                .eval
                .iter()
                .map(|&(f, r)| Circle::new((f, r), 3, RED.filled())),
        )
        .map_err(|e| e.to_string())?;
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Draws `curve` into `path` (PNG, written atomically).
pub fn write_curve(path: &Path, curve: &Curve<'_>) -> Result<(), PlotError> {
    let mut buf = vec![0u8; (W * H * 3) as usize];
    draw(curve, &mut buf).map_err(PlotError::Draw)?;
    write_png(path, &buf, W, H)
}

/// Writes an RGB buffer of `width × height` to `path` as PNG, atomically.
fn write_png(path: &Path, buf: &[u8], width: u32, height: u32) -> Result<(), PlotError> {
    write_atomically(path, |w| {
        let mut enc = png::Encoder::new(w, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(buf)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png() {
        let dir = std::env::temp_dir().join(format!("d3rq-plot-{}", std::process::id()));
        let path = dir.join("curve.png");
        let eval = [(0u64, 10.0), (10_000, 200.0), (20_000, 450.5)];
        let train = [(1000u64, 5.0), (2000, 30.0), (15_000, 300.0)];
        write_curve(
            &path,
            &Curve {
                title: "cartpole_swingup",
                eval: &eval,
                train: &train,
            },
        )
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(
            bytes.len() > 5000,
            "a drawn curve, not a blank image: {} bytes",
            bytes.len()
        );
        // Also with no data yet.
        write_curve(
            &path,
            &Curve {
                title: "empty",
                eval: &[],
                train: &[],
            },
        )
        .unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
