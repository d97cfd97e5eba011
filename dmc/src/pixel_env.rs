//! [`PixelEnv`]: a task observed through its camera, as DrQ-v2 wraps dm_control —
//! 84×84 RGB frames, a stack of the last 3 (channels first, oldest first, the first
//! frame repeated at reset), action repeat 2, agent actions in [-1, 1].

use std::path::Path;

use mujoco::{Camera, RenderOptions, Renderer};

use crate::action::ActionScale;
use crate::env::Env;
use crate::error::{Error, Result};
use crate::state_env::{repeat_step, AgentStep};
use crate::task::TaskDef;

/// How frames are rendered. Rendering dominates a pixel env's cost on a CPU, and these
/// trade fidelity to dm_control's pixels for speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Look {
    /// dm_control's pixels exactly: the model's offscreen buffer, shadows, 4x multisampling.
    #[default]
    DmControl,
    /// dm_control's settings without shadows.
    NoShadows,
    /// A frame-sized buffer, no multisampling, no shadows ([`RenderOptions::fast`]).
    Fast,
}

impl Look {
    /// The renderer settings for `size`×`size` frames.
    pub fn render_options(self, size: u32) -> RenderOptions {
        match self {
            Look::DmControl => RenderOptions::new(size, size),
            Look::NoShadows => RenderOptions {
                shadows: false,
                ..RenderOptions::new(size, size)
            },
            Look::Fast => RenderOptions::fast(size, size),
        }
    }

    /// Parses "dm_control", "no_shadows" or "fast".
    pub fn parse(s: &str) -> Option<Look> {
        match s {
            "dm_control" | "default" => Some(Look::DmControl),
            "no_shadows" => Some(Look::NoShadows),
            "fast" => Some(Look::Fast),
            _ => None,
        }
    }
}

/// The largest frame stack [`PixelEnv::new`] builds (DrQ-v2 stacks 3).
pub const MAX_FRAME_STACK: usize = 64;
/// The largest action repeat [`PixelEnv::new`] accepts (an episode is 1000 control steps).
pub const MAX_ACTION_REPEAT: usize = 1000;

/// `len` zero bytes, or an error naming `what` when the memory is not there.
fn zeroed_bytes(len: usize, what: &str) -> Result<Vec<u8>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| {
        Error::PixelOptions(format!(
            "{what} needs {} MB, which cannot be allocated: ask for a smaller size or stack",
            len >> 20
        ))
    })?;
    v.resize(len, 0);
    Ok(v)
}

/// How a pixel environment renders and stacks.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelOptions {
    /// Frame width and height (84 in DrQ-v2).
    pub size: u32,
    /// Frames per observation (3).
    pub frame_stack: usize,
    /// Control steps per agent step (2).
    pub action_repeat: usize,
    /// How frames look; dm_control's by default.
    pub look: Look,
    /// The camera; `None` takes the task's (0; quadruped 2).
    pub camera: Option<usize>,
}

impl Default for PixelOptions {
    fn default() -> Self {
        PixelOptions {
            size: 84,
            frame_stack: 3,
            action_repeat: 2,
            look: Look::DmControl,
            camera: None,
        }
    }
}

impl PixelOptions {
    /// The renderer settings these options ask for.
    pub fn render_options(&self) -> RenderOptions {
        self.look.render_options(self.size)
    }
}

/// A task with stacked-frame pixel observations `u8[3·stack, size, size]`.
pub struct PixelEnv {
    env: Env,
    renderer: Renderer,
    camera: Camera,
    scale: ActionScale,
    options: PixelOptions,
    action: Vec<f64>,
    /// The renderer's output, RGB rows top first (HWC).
    rgb: Vec<u8>,
    /// The last `frame_stack` frames, channels first, in a ring; `newest` indexes it.
    frames: Vec<Vec<u8>>,
    newest: usize,
    /// The stacked observation handed out, oldest frame first.
    stacked: Vec<u8>,
}

impl PixelEnv {
    /// The task `def` with models from `xml_dir`. Creates a GL context: make the env on
    /// the thread that will step it (or move it there before the first step).
    pub fn new(def: &'static TaskDef, xml_dir: &Path, options: PixelOptions) -> Result<PixelEnv> {
        let stack = options.frame_stack.max(1);
        if stack > MAX_FRAME_STACK || options.action_repeat > MAX_ACTION_REPEAT {
            return Err(Error::PixelOptions(format!(
                "frame_stack {} and action_repeat {} must be at most {MAX_FRAME_STACK} and {MAX_ACTION_REPEAT} (DrQ-v2 uses 3 and 2)",
                options.frame_stack, options.action_repeat
            )));
        }
        let env = Env::new(def, xml_dir)?;
        let renderer = Renderer::new(env.physics().model(), options.render_options())?;
        let camera = Camera::Fixed(options.camera.unwrap_or(def.pixel_camera));
        let scale = ActionScale::new(env.action_spec());
        let frame_len = options.render_options().frame_len();
        // The renderer has refused sides beyond what OSMesa renders; a large side times a
        // large stack can still be more memory than there is, which is an error, not an abort.
        let mut frames = Vec::with_capacity(stack);
        for _ in 0..stack {
            frames.push(zeroed_bytes(frame_len, "a frame")?);
        }
        let stacked = zeroed_bytes(frame_len * stack, "the stacked observation")?;
        Ok(PixelEnv {
            action: vec![0.0; scale.len()],
            rgb: zeroed_bytes(frame_len, "a frame")?,
            frames,
            newest: 0,
            stacked,
            env,
            renderer,
            camera,
            scale,
            options: PixelOptions {
                frame_stack: stack,
                action_repeat: options.action_repeat.max(1),
                ..options
            },
        })
    }

    /// Starts an episode (see [`Env::reset`] for the seed semantics); the first frame
    /// fills the whole stack.
    pub fn reset(&mut self, seed: Option<u32>) -> Result<AgentStep<'_, u8>> {
        self.env.reset(seed)?;
        self.render_frame()?;
        self.transpose_into_newest();
        let newest = self.newest;
        for i in 0..self.frames.len() {
            if i != newest {
                let (src, dst) = two(&mut self.frames, newest, i);
                dst.copy_from_slice(src);
            }
        }
        self.restack();
        Ok(AgentStep {
            observation: &self.stacked,
            reward: 0.0,
            discount: 1.0,
            last: false,
        })
    }

    /// One agent step with `action` in [-1, 1]: `action_repeat` control steps, then one
    /// frame. The same as [`PixelEnv::apply_action`], [`PixelEnv::render_frame`] and
    /// [`PixelEnv::stack_frame`] in turn.
    pub fn step(&mut self, action: &[f32]) -> Result<AgentStep<'_, u8>> {
        let (reward, discount, last) = self.apply_action(action)?;
        self.render_frame()?;
        self.stack_frame();
        Ok(AgentStep {
            observation: &self.stacked,
            reward,
            discount,
            last,
        })
    }

    /// The physics half of a step: `action_repeat` control steps of `action` (in
    /// [-1, 1]); returns the summed reward, the discount and whether the episode ended.
    /// The observation is stale until [`PixelEnv::render_frame`] and
    /// [`PixelEnv::stack_frame`] run (a control loop times the three apart).
    pub fn apply_action(&mut self, action: &[f32]) -> Result<(f64, f64, bool)> {
        self.scale
            .apply(&self.env.name(), action, &mut self.action)?;
        repeat_step(&mut self.env, &self.action, self.options.action_repeat)
    }

    /// Renders the current state into [`PixelEnv::newest_rgb`] (RGB, rows top first).
    pub fn render_frame(&mut self) -> Result<()> {
        let data = self.env.physics_mut().data_mut();
        Ok(self.renderer.render(data, self.camera, &mut self.rgb)?)
    }

    /// Pushes the rendered frame onto the stack (channels first, oldest first).
    pub fn stack_frame(&mut self) {
        self.newest = (self.newest + 1) % self.frames.len();
        self.transpose_into_newest();
        self.restack();
    }

    /// Converts the rendered RGB rows (HWC) into the newest slot, channels first.
    fn transpose_into_newest(&mut self) {
        let plane = self.rgb.len() / 3;
        let frame = &mut self.frames[self.newest];
        for (p, px) in self.rgb.chunks_exact(3).enumerate() {
            frame[p] = px[0];
            frame[plane + p] = px[1];
            frame[2 * plane + p] = px[2];
        }
    }

    fn restack(&mut self) {
        let n = self.frames.len();
        let len = self.frames[0].len();
        for k in 0..n {
            // Oldest first: slot newest+1 (mod n) is the oldest.
            let slot = (self.newest + 1 + k) % n;
            self.stacked[k * len..(k + 1) * len].copy_from_slice(&self.frames[slot]);
        }
    }

    /// The current stacked observation.
    pub fn observation(&self) -> &[u8] {
        &self.stacked
    }

    /// The newest frame alone, channels first `u8[3, size, size]` (what a replay stores).
    pub fn newest_frame(&self) -> &[u8] {
        &self.frames[self.newest]
    }

    /// The newest frame as rendered, RGB rows top first (for PNG and GIF output).
    pub fn newest_rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// The observation shape `[3·stack, size, size]`.
    pub fn observation_shape(&self) -> [usize; 3] {
        let s = self.options.size as usize;
        [3 * self.frames.len(), s, s]
    }

    /// Number of action dimensions.
    pub fn action_len(&self) -> usize {
        self.scale.len()
    }

    /// The options in effect.
    pub fn options(&self) -> &PixelOptions {
        &self.options
    }

    /// The wrapped environment.
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The wrapped environment, mutable.
    pub fn env_mut(&mut self) -> &mut Env {
        &mut self.env
    }
}

/// Borrows element `a` shared and element `b` mutably (a != b).
fn two(v: &mut [Vec<u8>], a: usize, b: usize) -> (&[u8], &mut [u8]) {
    if a < b {
        let (lo, hi) = v.split_at_mut(b);
        (&lo[a], &mut hi[0])
    } else {
        let (lo, hi) = v.split_at_mut(a);
        (&hi[0], &mut lo[b])
    }
}
