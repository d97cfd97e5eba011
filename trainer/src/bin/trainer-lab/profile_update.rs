//! `trainer-lab profile-update`: where one D3rQ pixel update's time goes. Three tables from one run:
//! the update's phases as the learner runs them ([`Agent::update_marked`]), each encoder conv and
//! the critic trunk timed alone at the update's shapes (forward, and backward to input and
//! weights), and this CPU's peaks measured with libtorch the same run (f32 and bf16 matmul), so
//! each layer's GFLOP/s can be set against what the machine does at best; and one line that
//! sets the whole update's work ([`trainer::agent::update_work`]) against its time and those
//! peaks.

use std::path::PathBuf;
use std::time::Instant;
use trainer::obs_shape::ObsShape;

use anyhow::{Context, Result};
use clap::Args;
use tch::{Device, Kind, Tensor};

use trainer::agent::{update_work, Agent, AgentSpec, UpdateWork, UPDATE_PHASES};
use trainer::config::{cpu_has_native_bf16, Config, Precision, UserLayers};
use trainer::device;
use trainer::nets::layers::to_channels_last;
use trainer::nets::{conv_layers, ConvLayer};

use super::bench_update::{bench_batch, load_average, parse_variant, stats, sync};
use super::native_layers::native_layers;

/// Options of the profile.
#[derive(Debug, Args)]
pub struct ProfileArgs {
    /// Batch size.
    #[arg(long, default_value_t = 256, value_parser = trainer::binaries::bounded::count(1, 65_536))]
    batch: usize,
    /// Timed updates (after the warm-up); each layer and peak is timed this many times too.
    #[arg(long, default_value_t = 5, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    updates: usize,
    /// Untimed updates first.
    #[arg(long, default_value_t = 2, value_parser = trainer::binaries::bounded::count(0, 10_000))]
    warmup: usize,
    /// Critic kind.
    #[arg(long, default_value = "distributional", value_parser = ["distributional", "scalar"])]
    critic: String,
    /// Compute variant as bench-update names them (f32, bf16, f32-cl, bf16-cl, f32-native, bf16-native, +mlp16); default:
    /// what the training defaults resolve to on this CPU.
    #[arg(long)]
    variant: Option<String>,
    /// libtorch intra-op threads (0: libtorch's default).
    #[arg(long, default_value_t = 0, value_parser = trainer::binaries::bounded::threads())]
    threads: usize,
    /// Compute device.
    #[arg(long, default_value = "auto", value_parser = ["cpu", "cuda", "auto"])]
    device: String,
    /// Also write every row of the three tables to this CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
}

/// One row of any of the tables.
struct Row {
    table: &'static str,
    name: String,
    ms: f64,
    /// Floating-point operations of the row's work, when it is a layer or a peak.
    gflop: Option<f64>,
}

/// Median milliseconds of `n` runs of `f` (after one untimed run).
fn time_ms(n: usize, device: Device, mut f: impl FnMut()) -> f64 {
    f();
    sync(device);
    let ms: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let t0 = Instant::now();
            f();
            sync(device);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    stats(&ms).0
}

/// The f32 matmul the peak is measured with, `n`³.
const PEAK_N: i64 = 2048;

/// The update's phases: medians over `args.updates` updates, and the whole update; and the
/// f32 matmul peak timed right after each update, so that on a shared machine whose speed
/// drifts the update is set against the peak of the same moments.
fn phases(spec: AgentSpec, args: &ProfileArgs, device: Device) -> Result<Vec<Row>> {
    tch::manual_seed(0);
    let mut agent = Agent::new(spec, device);
    let peak_a = Tensor::randn([PEAK_N, PEAK_N], (Kind::Float, device));
    let peak_b = Tensor::randn([PEAK_N, PEAK_N], (Kind::Float, device));
    let mut peak_ms = Vec::new();
    let batches = [
        bench_batch(&spec, args.batch, device),
        bench_batch(&spec, args.batch, device),
    ];
    let mut per_phase: Vec<Vec<f64>> = vec![Vec::new(); UPDATE_PHASES.len()];
    let mut whole = Vec::new();
    for i in 0..args.warmup + args.updates {
        let timed = i >= args.warmup;
        sync(device);
        let start = Instant::now();
        let mut last = start;
        let mut k = 0;
        let stats = agent.update_marked(&batches[i % 2], 0.5, &mut |_| {
            sync(device);
            let now = Instant::now();
            if timed && k < per_phase.len() {
                per_phase[k].push((now - last).as_secs_f64() * 1e3);
            }
            last = now;
            k += 1;
        })?;
        stats.critic_loss.f_double_value(&[])?;
        if timed {
            whole.push(start.elapsed().as_secs_f64() * 1e3);
            let t0 = Instant::now();
            let _ = peak_a.matmul(&peak_b);
            sync(device);
            peak_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    let mut rows: Vec<Row> = UPDATE_PHASES
        .iter()
        .zip(&per_phase)
        .map(|(name, ms)| Row {
            table: "phase",
            name: name.to_string(),
            ms: stats(ms).0,
            gflop: None,
        })
        .collect();
    rows.push(Row {
        table: "phase",
        name: "whole update".into(),
        ms: stats(&whole).0,
        gflop: None,
    });
    rows.push(Row {
        table: "peak",
        name: format!("matmul f32 {PEAK_N}×{PEAK_N}×{PEAK_N}, between the updates"),
        ms: stats(&peak_ms).0,
        gflop: Some(2.0 * (PEAK_N * PEAK_N * PEAK_N) as f64 / 1e9),
    });
    Ok(rows)
}

/// Each encoder conv and the critic trunk alone, at the update's shapes and compute kind.
fn layers(spec: AgentSpec, args: &ProfileArgs, device: Device) -> Vec<Row> {
    let ObsShape::Pixels { height, width, .. } = spec.obs else {
        return Vec::new();
    };
    let channels = spec.obs.dims()[0] as i64;
    let b = args.batch as i64;
    let kind = spec.precision.kind();
    let layout = |t: Tensor| {
        if spec.channels_last {
            to_channels_last(&t)
        } else {
            t
        }
    };
    let mut rows = Vec::new();
    let convs = conv_layers(channels, height as i64, width as i64);
    for (i, conv) in convs.iter().enumerate() {
        let ConvLayer {
            c_in,
            height,
            width,
            stride,
            c_out,
            out_height,
            out_width,
        } = *conv;
        let gflop = conv.forward_flops(b) / 1e9;
        let x = layout(Tensor::randn([b, c_in, height, width], (kind, device)));
        let w = layout(Tensor::randn([c_out, c_in, 3, 3], (kind, device))).set_requires_grad(true);
        let bias = Tensor::zeros([c_out], (kind, device)).set_requires_grad(true);
        let shape = format!("[{b}, {c_in}, {height}, {width}] → {c_out}×{out_height}×{out_width}");
        let fwd = time_ms(args.updates, device, || {
            let _ = tch::no_grad(|| x.conv2d(&w, Some(&bias), [stride], [0], [1], 1));
        });
        rows.push(Row {
            table: "layer",
            name: format!("conv {} forward {shape}", i + 1),
            ms: fwd,
            gflop: Some(gflop),
        });
        // The first conv's input is the observation: no gradient flows to it.
        let x = if i == 0 { x } else { x.set_requires_grad(true) };
        let g = layout(Tensor::randn(
            [b, c_out, out_height, out_width],
            (kind, device),
        ));
        let inputs: Vec<&Tensor> = if i == 0 {
            vec![&w, &bias]
        } else {
            vec![&x, &w, &bias]
        };
        let bwd = time_ms(args.updates, device, || {
            let y = x.conv2d(&w, Some(&bias), [stride], [0], [1], 1);
            let loss = (y * &g).sum(Kind::Float);
            let _ = Tensor::run_backward(&[&loss], &inputs, false, false);
        }) - fwd;
        let what = if i == 0 { "weights" } else { "input + weights" };
        rows.push(Row {
            table: "layer",
            name: format!("conv {} backward ({what}) {shape}", i + 1),
            ms: bwd,
            gflop: Some(if i == 0 { gflop } else { 2.0 * gflop }),
        });
    }
    // The critic trunk Linear(repr → feature), the one large matmul.
    let repr = convs.last().map_or(0, |c| c.out_len());
    let feature = spec.feature_dim;
    let mlp = spec.mlp_precision.kind();
    let gflop = 2.0 * (b * repr * feature) as f64 / 1e9;
    let h = Tensor::randn([b, repr], (mlp, device)).set_requires_grad(true);
    let w = Tensor::randn([feature, repr], (mlp, device)).set_requires_grad(true);
    let fwd = time_ms(args.updates, device, || {
        let _ = tch::no_grad(|| h.linear::<&Tensor>(&w, None));
    });
    rows.push(Row {
        table: "layer",
        name: format!("critic trunk Linear forward [{b}, {repr}] → {feature}"),
        ms: fwd,
        gflop: Some(gflop),
    });
    let bwd = time_ms(args.updates, device, || {
        let loss = h.linear::<&Tensor>(&w, None).sum(Kind::Float);
        let _ = Tensor::run_backward(&[&loss], &[&h, &w], false, false);
    }) - fwd;
    rows.push(Row {
        table: "layer",
        name: format!("critic trunk Linear backward (input + weights) [{b}, {repr}] → {feature}"),
        ms: bwd,
        gflop: Some(2.0 * gflop),
    });
    rows
}

/// This machine's matmul throughput in f32 and bf16 (2048³), the yardstick for the layers.
/// Where the CPU has no native bf16, libtorch emulates it at well under 1 GFLOP/s (measured on
/// an AVX2-only CPU: one 2048³ bf16 matmul took 62 s), so bf16 is measured there at 512³.
fn peaks(args: &ProfileArgs, device: Device) -> Vec<Row> {
    let bf16_n = if device == Device::Cpu && !cpu_has_native_bf16() {
        512
    } else {
        2048
    };
    [
        (Kind::Float, "f32", PEAK_N),
        (Kind::BFloat16, "bf16", bf16_n),
    ]
    .into_iter()
    .map(|(kind, name, n)| {
        let a = Tensor::randn([n, n], (kind, device));
        let b = Tensor::randn([n, n], (kind, device));
        let ms = time_ms(args.updates, device, || {
            let _ = a.matmul(&b);
        });
        Row {
            table: "peak",
            name: format!("matmul {name} {n}×{n}×{n}"),
            ms,
            gflop: Some(2.0 * (n * n * n) as f64 / 1e9),
        }
    })
    .collect()
}

/// The update's work against its time and this run's peaks, one line.
fn work_line(work: &UpdateWork, ms: f64, peak_f32: f64, peak_bf16: f64, device: Device) -> String {
    let rate = work.total() / (ms / 1e3);
    let bf16 = if device == Device::Cpu && !cpu_has_native_bf16() {
        "bf16 is emulated on this CPU (no AVX512-BF16 or AMX): no yardstick".to_string()
    } else {
        format!(
            "{:.0} % of its bf16 peak ({peak_bf16:.0})",
            100.0 * rate / peak_bf16
        )
    };
    format!(
        "whole update: {:.1} GFLOP (encoder {:.1}, trunks {:.1}, MLPs {:.1}) in {ms:.0} ms = \
         {rate:.0} GFLOP/s: {:.0} % of the f32 matmul peak timed between the updates ({peak_f32:.0} GFLOP/s); {bf16}",
        work.total(),
        work.encoder,
        work.trunks,
        work.mlps,
        100.0 * rate / peak_f32
    )
}

/// One table of timed layers, each against the matmul peak of `kind` (f32 or bf16).
fn print_layers<'a>(title: &str, rows: impl Iterator<Item = &'a Row>, peak: f64, kind: &str) {
    println!(
        "\n| {title} | ms (median) | GFLOP | GFLOP/s | of {kind} matmul peak |\n|---|---|---|---|---|"
    );
    for r in rows {
        let g = gflops(r).unwrap_or(f64::NAN);
        println!(
            "| {} | {:.1} | {:.2} | {:.0} | {:.0} % |",
            r.name,
            r.ms,
            r.gflop.unwrap_or(f64::NAN),
            g,
            100.0 * g / peak
        );
    }
}

fn gflops(r: &Row) -> Option<f64> {
    r.gflop.map(|g| g / (r.ms / 1e3))
}

/// Runs the profile and prints the tables.
pub fn run(args: ProfileArgs) -> Result<()> {
    let layers_cfg = UserLayers {
        sets: vec![
            "obs=pixels".into(),
            format!("critic={}", args.critic),
            format!("batch_size={}", args.batch),
            format!("device={}", args.device),
        ],
        ..Default::default()
    };
    let mut config = Config::resolve(&layers_cfg)?;
    if let Some(v) = &args.variant {
        parse_variant(v)?.apply(&mut config);
    }
    device::set_threads(args.threads);
    let device = device::select_device(config.device)?;
    let obs = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };
    let spec = AgentSpec::from_config(&config, obs, 1);
    println!(
        "profile-update: batch {}, pixels, {} critic, encoder {:?}{}{}, MLPs {:?}, {device:?} ({} threads); {} updates after {} warm-up; load average before {}",
        args.batch,
        args.critic,
        spec.precision,
        if spec.channels_last { " channels-last" } else { "" },
        if spec.native_convs { " (native conv kernels)" } else { "" },
        spec.mlp_precision,
        tch::get_num_threads(),
        args.updates,
        args.warmup,
        load_average()
    );
    let mut rows = phases(spec, &args, device)?;
    rows.extend(layers(spec, &args, device));
    if spec.native_convs {
        let d = spec.obs.dims();
        let convs = conv_layers(d[0] as i64, d[1] as i64, d[2] as i64);
        let mut timer = |f: &mut dyn FnMut()| time_ms(args.updates, device, f);
        rows.extend(
            native_layers(&convs, args.batch as i64, spec.precision, &mut timer)?
                .into_iter()
                .map(|r| Row {
                    table: "native",
                    name: r.name,
                    ms: r.ms,
                    gflop: Some(r.gflop),
                }),
        );
    }
    rows.extend(peaks(&args, device));
    println!("load average after {}\n", load_average());

    let whole = rows
        .iter()
        .find(|r| r.name == "whole update")
        .map_or(f64::NAN, |r| r.ms);
    println!("| phase of one update | ms (median) | share |\n|---|---|---|");
    for r in rows.iter().filter(|r| r.table == "phase") {
        println!(
            "| {} | {:.1} | {:.1} % |",
            r.name,
            r.ms,
            100.0 * r.ms / whole
        );
    }
    let peak = |name: &str, between: bool| {
        rows.iter()
            .find(|r| {
                r.table == "peak"
                    && r.name.starts_with(name)
                    && r.name.contains("between") == between
            })
            .and_then(gflops)
            .unwrap_or(f64::NAN)
    };
    // The layers are set against the peak timed beside them, the update against the one timed
    // between the updates.
    let (peak_f32, peak_bf16) = (peak("matmul f32", false), peak("matmul bf16", false));
    // Each layer against the peak of the kind it computes in.
    let (layer_peak, peak_kind) = if spec.precision == Precision::Bf16 {
        (peak_bf16, "bf16")
    } else {
        (peak_f32, "f32")
    };
    println!(
        "\n{}",
        work_line(
            &update_work(&spec, args.batch as i64),
            whole,
            peak("matmul f32", true),
            peak_bf16,
            device
        )
    );
    // The layers alone are libtorch's whatever the update used.
    let kernels = if spec.native_convs {
        " (libtorch's kernels; the update above used the native ones)"
    } else {
        ""
    };
    print_layers(
        &format!("layer, alone at the update's shapes{kernels}"),
        rows.iter().filter(|r| r.table == "layer"),
        layer_peak,
        peak_kind,
    );
    if rows.iter().any(|r| r.table == "native") {
        print_layers(
            "layer alone on the native kernels (what the update ran)",
            rows.iter().filter(|r| r.table == "native"),
            layer_peak,
            peak_kind,
        );
    }
    println!("\n| this CPU's peak (libtorch, same run) | ms (median) | GFLOP/s |\n|---|---|---|");
    for r in rows.iter().filter(|r| r.table == "peak") {
        println!(
            "| {} | {:.1} | {:.0} |",
            r.name,
            r.ms,
            gflops(r).unwrap_or(f64::NAN)
        );
    }
    if let Some(path) = &args.csv {
        let mut w =
            csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
        w.write_record(["table", "name", "ms", "gflop", "gflop_per_s"])?;
        for r in &rows {
            w.write_record([
                r.table.to_string(),
                r.name.clone(),
                format!("{:.3}", r.ms),
                r.gflop.map_or(String::new(), |g| format!("{g:.4}")),
                gflops(r).map_or(String::new(), |g| format!("{g:.1}")),
            ])?;
        }
        w.flush()
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
