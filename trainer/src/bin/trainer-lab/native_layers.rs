//! The encoder's convolutions alone on the native kernels ([`trainer::nets::native_conv`]) at
//! the update's shapes: forward (with its ReLU), weight gradient, and input gradient (through
//! the ReLU that made the input), so `profile-update` shows the kernels the update ran, not
//! only libtorch's. With a bf16 encoder the native kernels are the weight gradients only.

use tch::{Device, Kind, Tensor};

use trainer::config::Precision;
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
/// kernels (bf16: the weight gradient), `batch` images, medians as `time_ms` takes them.
pub fn native_layers(
    convs: &[ConvLayer],
    batch: i64,
    precision: Precision,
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
        let bf16 = precision == Precision::Bf16;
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
        if bf16 {
            let (x, dy) = (x.to_kind(Kind::BFloat16), dy.to_kind(Kind::BFloat16));
            time("weight and bias gradients, bf16", &mut || {
                native_conv::bf16::weight_grad(&s, &x, &dy).map(|(dw, _)| dw)
            });
            if let Some(e) = failed {
                return Err(e.into());
            }
            continue;
        }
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
