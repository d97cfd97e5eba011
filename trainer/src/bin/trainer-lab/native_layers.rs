//! The encoder's convolutions alone on the native kernels ([`trainer::nets::native_conv`]) at
//! the update's shapes: forward (with its ReLU), weight gradient, and input gradient (through
//! the ReLU that made the input), so `profile-update` shows the kernels the update ran, not
//! only libtorch's.

use tch::{Device, Kind, Tensor};

use trainer::nets::native_conv::{self, ConvShape};
use trainer::nets::ConvLayer;

/// One timed kernel: its name, median ms and GFLOP.
pub struct NativeRow {
    /// What ran, with its shape.
    pub name: String,
    /// Median milliseconds.
    pub ms: f64,
    /// Its floating-point operations, in GFLOP.
    pub gflop: f64,
}

/// Each conv's forward, weight gradient and (after conv 1) input gradient on the native
/// kernels, `batch` images, medians of `runs` runs as `time_ms` takes them.
pub fn native_layers(
    convs: &[ConvLayer],
    batch: i64,
    time_ms: &mut dyn FnMut(&mut dyn FnMut()) -> f64,
) -> anyhow::Result<Vec<NativeRow>> {
    let mut rows = Vec::new();
    for (i, conv) in convs.iter().enumerate() {
        let s = ConvShape::new(
            conv.c_in as usize,
            conv.height as usize,
            conv.width as usize,
            conv.c_out as usize,
            3,
            conv.stride as usize,
        );
        let cpu = (Kind::Float, Device::Cpu);
        let x = Tensor::randn([batch, conv.height, conv.width, conv.c_in], cpu).relu();
        let w = Tensor::randn([conv.c_out, conv.c_in, 3, 3], cpu);
        let b = Tensor::zeros([conv.c_out], cpu);
        let dy = Tensor::randn([batch, conv.out_height, conv.out_width, conv.c_out], cpu);
        let gflop = conv.forward_flops(batch) / 1e9;
        let shape = format!(
            "[{batch}, {}, {}, {}] → {}×{}×{}",
            conv.c_in, conv.height, conv.width, conv.c_out, conv.out_height, conv.out_width
        );
        let mut failed = None;
        let mut time =
            |name: &str, f: &mut dyn FnMut() -> Result<Tensor, native_conv::NativeConvError>| {
                let ms = time_ms(&mut || {
                    if let Err(e) = f() {
                        failed.get_or_insert(e);
                    }
                });
                rows.push(NativeRow {
                    name: format!("conv {} {name} {shape}", i + 1),
                    ms,
                    gflop,
                });
            };
        time("forward + ReLU", &mut || {
            native_conv::forward(&s, &x, &w, &b, true)
        });
        time("weight and bias gradients", &mut || {
            native_conv::weight_grad(&s, &x, &dy).map(|(dw, _)| dw)
        });
        if i > 0 {
            time("input gradient + ReLU gate", &mut || {
                native_conv::input_grad(&s, &dy, &w, Some(&x))
            });
        }
        if let Some(e) = failed {
            return Err(e.into());
        }
    }
    Ok(rows)
}
