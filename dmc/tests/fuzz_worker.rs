//! Fuzzing the worker side of the process backend's wire protocol (`dmc::worker::serve`, what
//! a `dmc worker` / `trainer env-worker` child runs on its stdin): a hello then commands, as
//! the module docs of `dmc::worker` lay them out, mutated. The hello's sizes (frame side,
//! frame stack, action repeat, camera) are mutated field by field, the command stream byte
//! by byte. Every mutant must end in `Ok` or a `WorkerError`, never a panic, an abort (an
//! allocation of what a hello merely declares) or a hang. ≈ 30 s here; hours by hand with
//! `D3RQ_FUZZ_SECONDS` (see the fuzzkit crate).

use std::io::Cursor;

use fuzzkit::{Campaign, CappedAlloc, Mutator, Outcome};

#[global_allocator]
static ALLOC: CappedAlloc = CappedAlloc::new(1 << 30);

const PROTOCOL_VERSION: u32 = dmc::worker::PROTOCOL_VERSION;

fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}

fn put_str(b: &mut Vec<u8>, s: &str) {
    put_u32(b, s.len() as u32);
    b.extend_from_slice(s.as_bytes());
}

/// The hello's fields after the two strings, in order.
#[derive(Clone, Copy)]
struct Sizes {
    size: u32,
    frame_stack: u32,
    action_repeat: u32,
    look: u8,
    has_camera: u8,
    camera: u32,
}

fn hello(task: &str, sizes: Sizes) -> Vec<u8> {
    let mut b = b"DMCW".to_vec();
    put_u32(&mut b, PROTOCOL_VERSION);
    put_str(&mut b, task);
    put_str(&mut b, dmc::env::default_xml_dir().to_str().unwrap());
    put_u32(&mut b, sizes.size);
    put_u32(&mut b, sizes.frame_stack);
    put_u32(&mut b, sizes.action_repeat);
    b.push(sizes.look);
    b.push(sizes.has_camera);
    put_u32(&mut b, sizes.camera);
    b
}

/// reset (seeded), `steps` steps of a 1-D action, shutdown.
fn commands(steps: usize, action: f32) -> Vec<u8> {
    let mut b = vec![1, 1];
    put_u32(&mut b, 7);
    for _ in 0..steps {
        b.push(2);
        put_u32(&mut b, 1);
        b.extend_from_slice(&action.to_le_bytes());
    }
    b.push(3);
    b
}

const SMALL: Sizes = Sizes {
    size: 24,
    frame_stack: 3,
    action_repeat: 2,
    look: 2,
    has_camera: 0,
    camera: 0,
};

/// An input is a hello then commands; the structured mutation rebuilds the hello with one
/// size field changed (the byte mutations cover the strings and the command stream).
fn structured(m: &mut Mutator, input: &[u8]) -> Option<Vec<u8>> {
    let task = *m.pick(&["cartpole_balance", "cartpole_swingup", "pendulum_swingup"]);
    let mut s = SMALL;
    let big = |m: &mut Mutator| m.interesting_int() as u32;
    match m.below(6) {
        0 => s.size = big(m),
        1 => s.frame_stack = big(m),
        2 => s.action_repeat = big(m),
        3 => s.look = m.below(256) as u8,
        4 => {
            s.has_camera = 1;
            s.camera = big(m);
        }
        _ => s.size = 1 + m.below(64) as u32,
    }
    let cmds_at = hello("cartpole_balance", SMALL).len().min(input.len());
    let mut out = hello(task, s);
    out.extend_from_slice(&input[cmds_at..]);
    Some(out)
}

#[test]
fn worker_protocol_mutants_are_served_or_refused() {
    let mut good = hello("cartpole_balance", SMALL);
    good.extend(commands(3, 0.5));
    let mut nan = hello("cartpole_swingup", SMALL);
    nan.extend(commands(2, f32::NAN));
    let corpus = vec![good, nan];
    let report = Campaign::new("worker-wire", 30).allocator(&ALLOC).run(
        &corpus,
        Some(&structured),
        |bytes| {
            let mut out = Vec::new();
            Outcome::of(dmc::worker::serve(Cursor::new(bytes), &mut out))
        },
    );
    report.assert_clean();
}
