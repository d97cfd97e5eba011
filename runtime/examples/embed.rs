//! Embedding the runtime in your own control process.
//!
//! The process owns its loop: it builds each observation itself (here: a synthetic camera
//! whose frames go into a 3-frame stack kept in place, no allocation per tick), calls
//! `Policy::act`, and "actuates". The loop runs at a fixed rate on absolute deadlines with
//! the runtime's scheduler, and reports per-stage latencies at the end.
//!
//! ```text
//! cargo run --release -p runtime --example embed -- [MODEL.onnx] [--hz 50] [--ticks 500]
//! ```
//! With no model it uses the DrQ-v2-shaped reference actor from ../shared/onnx-reference.

use runtime::schedule::{FixedRateScheduler, MonotonicClock, DEFAULT_SPIN};
use runtime::stats::{LatencyRecorder, LoopReport};
use runtime::{ElemType, Policy};
use std::time::{Duration, Instant};

/// A stand-in camera: renders an `h × w` RGB frame that changes with time.
struct Camera {
    h: usize,
    w: usize,
}

impl Camera {
    fn render(&self, t: usize, frame: &mut [u8]) {
        for y in 0..self.h {
            for x in 0..self.w {
                let o = (y * self.w + x) * 3;
                frame[o] = ((x + t) % 256) as u8;
                frame[o + 1] = ((y * 2 + t) % 256) as u8;
                frame[o + 2] = ((x ^ y) % 256) as u8;
            }
        }
    }
}

/// Stacks the last `k` frames as `[3k][h][w]` (the policy's planar layout), newest last.
fn push_frame(stack: &mut [u8], frame: &[u8], k: usize, h: usize, w: usize) {
    let plane = h * w;
    // Shift the older frames down by one frame (3 planes) and write the new one at the end.
    stack.copy_within(3 * plane.., 0);
    let newest = &mut stack[3 * (k - 1) * plane..];
    for px in 0..plane {
        for c in 0..3 {
            newest[c * plane + px] = frame[px * 3 + c];
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/onnx-reference/drqv2_actor_u8_a6.onnx"
    )
    .to_string();
    let (mut hz, mut ticks) = (50.0f64, 500usize);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--hz" => hz = args.next().ok_or("--hz needs a value")?.parse()?,
            "--ticks" => ticks = args.next().ok_or("--ticks needs a value")?.parse()?,
            path => model = path.to_string(),
        }
    }

    let mut policy = Policy::load(&model)?;
    let info = policy.info().clone();
    println!(
        "{}: {:?} {:?} -> {} actions ({} engine)",
        model, info.input_type, info.input_shape, info.action_dim, info.engine
    );
    if info.input_type != ElemType::U8 || info.input_shape.len() != 4 {
        return Err("this example drives pixel policies (u8[1, 3k, H, W])".into());
    }
    let (k, h, w) = (
        info.input_shape[1] / 3,
        info.input_shape[2],
        info.input_shape[3],
    );

    // Everything the loop touches is allocated here, before it starts.
    let camera = Camera { h, w };
    let mut frame = vec![0u8; h * w * 3];
    let mut stack = vec![0u8; info.obs_len()];
    let mut command = vec![0.0f32; info.action_dim];
    let mut render = LatencyRecorder::with_capacity("render", ticks);
    let mut infer = LatencyRecorder::with_capacity("infer", ticks);
    let mut tick_rec = LatencyRecorder::with_capacity("whole tick", ticks);
    let mut jitter = LatencyRecorder::with_capacity("jitter", ticks);

    let period = Duration::from_secs_f64(1.0 / hz);
    let mut sched = FixedRateScheduler::new(MonotonicClock::new(), period, DEFAULT_SPIN);
    for t in 0..ticks {
        let start = Instant::now();
        camera.render(t, &mut frame);
        push_frame(&mut stack, &frame, k, h, w);
        let rendered = Instant::now();
        let action = policy.act(&stack)?;
        command.copy_from_slice(action); // "actuate": hand the action to the motors
        let done = Instant::now();
        render.record(rendered - start);
        infer.record(done - rendered);
        tick_rec.record(done - start);
        let next = sched.wait_next();
        if !next.overrun {
            jitter.record(next.lateness);
        }
    }
    let report = LoopReport::new(
        &[&render, &infer, &tick_rec],
        &jitter,
        ticks as u64,
        sched.overruns(),
        sched.skipped(),
        period,
    );
    print!("{}", report.to_table());
    println!("last command {command:?}");
    Ok(())
}
