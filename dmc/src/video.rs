//! Writing frames: a PNG of one frame, a GIF of an episode. Files are written to a
//! temporary name and renamed, so a kill never leaves half a file.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::error::{Error, Result};

fn write_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes `path` atomically: `fill` writes into a temporary file beside it, which is
/// then renamed over `path`.
pub fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| write_error(path, e))?;
    }
    let tmp = path.with_extension(format!(
        "{}.tmp{}",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id()
    ));
    let result = (|| {
        let mut w = BufWriter::new(File::create(&tmp).map_err(|e| write_error(path, e))?);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| write_error(path, e.error()))?;
        file.sync_all().map_err(|e| write_error(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| write_error(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes an RGB frame (rows top first) as a PNG.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    if rgb.len() as u128 != width as u128 * height as u128 * 3 {
        return Err(write_error(
            path,
            format!("frame has {} bytes, expected {width}x{height}x3", rgb.len()),
        ));
    }
    write_atomically(path, |w| {
        let mut encoder = png::Encoder::new(w, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| write_error(path, e))?;
        writer
            .write_image_data(rgb)
            .map_err(|e| write_error(path, e))?;
        writer.finish().map_err(|e| write_error(path, e))
    })
}

/// Collects RGB frames and writes them as an animated GIF.
#[derive(Debug, Clone)]
pub struct GifRecorder {
    width: u16,
    height: u16,
    delay_cs: u16,
    frames: Vec<Vec<u8>>,
}

impl GifRecorder {
    /// A recorder for `width`×`height` frames shown `frame_seconds` each.
    pub fn new(width: u32, height: u32, frame_seconds: f64) -> GifRecorder {
        GifRecorder {
            width: width.min(u16::MAX as u32) as u16,
            height: height.min(u16::MAX as u32) as u16,
            delay_cs: (frame_seconds * 100.0).round().clamp(1.0, u16::MAX as f64) as u16,
            frames: Vec::new(),
        }
    }

    /// Adds a frame (RGB, rows top first); frames of the wrong size are ignored.
    pub fn push(&mut self, rgb: &[u8]) {
        if rgb.len() == self.width as usize * self.height as usize * 3 {
            self.frames.push(rgb.to_vec());
        }
    }

    /// Number of frames collected.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame was collected.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Writes the GIF (looping forever).
    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomically(path, |w| {
            let mut encoder = gif::Encoder::new(w, self.width, self.height, &[])
                .map_err(|e| write_error(path, e))?;
            encoder
                .set_repeat(gif::Repeat::Infinite)
                .map_err(|e| write_error(path, e))?;
            for rgb in &self.frames {
                // Speed 10: NeuQuant's quick setting, plenty for 84x84 previews.
                let mut frame = gif::Frame::from_rgb_speed(self.width, self.height, rgb, 10);
                frame.delay = self.delay_cs;
                encoder
                    .write_frame(&frame)
                    .map_err(|e| write_error(path, e))?;
            }
            Ok(())
        })?;
        Ok(())
    }
}

/// Pictures of a task from its pixel camera, for what renders nothing to act: a state
/// policy's evaluation GIF (the trainer's state envs) and `runtime run --gif` of a state
/// policy (rendered after the episode from the recorded joint positions).
pub struct TaskCamera {
    renderer: mujoco::Renderer,
    camera: mujoco::Camera,
    rgb: Vec<u8>,
    side: u32,
}

impl TaskCamera {
    /// A `side` × `side` view of `env`'s task from the camera its pixel observations use.
    pub fn new(env: &crate::Env, side: u32) -> Result<TaskCamera> {
        let renderer = mujoco::Renderer::new(
            env.physics().model(),
            mujoco::RenderOptions::new(side, side),
        )?;
        Ok(TaskCamera {
            renderer,
            camera: mujoco::Camera::Fixed(env.def().pixel_camera),
            rgb: vec![0; (side * side * 3) as usize],
            side,
        })
    }

    /// Width and height of the pictures.
    pub fn side(&self) -> u32 {
        self.side
    }

    /// The picture of `physics` as it is now (RGB, row-major).
    pub fn render(&mut self, physics: &mut crate::Physics) -> Result<&[u8]> {
        self.renderer
            .render(physics.data_mut(), self.camera, &mut self.rgb)?;
        Ok(&self.rgb)
    }

    /// Renders `physics` at each of the joint positions recorded in `qpos_log` (`nq` values
    /// each) into `gif`.
    pub fn render_positions(
        &mut self,
        physics: &mut crate::Physics,
        qpos_log: &[f64],
        gif: &mut GifRecorder,
    ) -> Result<()> {
        let nq = physics.model().nq();
        for qpos in qpos_log.chunks_exact(nq.max(1)) {
            let data = physics.data_mut();
            data.set_qpos(qpos)?;
            data.forward()?;
            self.renderer.render(data, self.camera, &mut self.rgb)?;
            gif.push(&self.rgb);
        }
        Ok(())
    }
}
