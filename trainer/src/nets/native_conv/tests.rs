//! The native kernels against libtorch's convolution and its autograd, on the encoder's
//! layer kinds (stride 2 from 9 planes, stride 1 at 32 channels) and on odd widths.

use super::*;

/// NCHW ↔ channels-last `[B, H, W, C]`.
fn nhwc(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous()
}

fn nchw(x: &Tensor) -> Tensor {
    x.permute([0, 3, 1, 2]).contiguous()
}

fn max_rel(a: &Tensor, b: &Tensor) -> f64 {
    let scale = b.abs().max().double_value(&[]).max(1e-6);
    (a - b).abs().max().double_value(&[]) / scale
}

/// (input channels, height, width, stride) of each case.
const CASES: [(i64, i64, i64, i64); 4] = [
    (9, 21, 21, 2),
    (32, 13, 13, 1),
    (32, 11, 16, 1),
    (16, 9, 7, 1),
];

#[test]
fn forward_weight_and_input_gradients_match_libtorch() {
    if !available() {
        eprintln!("skipped: this CPU lacks AVX2 + FMA");
        return;
    }
    tch::manual_seed(7);
    for (cin, h, w, stride) in CASES {
        let shape = ConvShape::new(cin as usize, h as usize, w as usize, 32, 3, stride as usize);
        let opts = (Kind::Float, Device::Cpu);
        let x = Tensor::randn([5, cin, h, w], opts)
            .relu()
            .set_requires_grad(true);
        let weight = (Tensor::randn([32, cin, 3, 3], opts) * 0.2).set_requires_grad(true);
        let bias = Tensor::randn([32], opts).set_requires_grad(true);
        let y = x.conv2d(&weight, Some(&bias), [stride], [0], [1], 1).relu();
        let dy = Tensor::randn(y.size(), opts);
        let grads = Tensor::run_backward(
            &[(&y * &dy).sum(Kind::Float)],
            &[&x, &weight, &bias],
            false,
            false,
        );

        let ours = tch::no_grad(|| {
            forward(
                &shape,
                &nhwc(&x.detach()),
                &weight.detach(),
                &bias.detach(),
                true,
            )
            .unwrap()
        });
        assert_eq!(ours.size(), nhwc(&y).size());
        let err = max_rel(&nchw(&ours), &y.detach());
        assert!(
            err < 1e-5,
            "forward {cin}×{h}×{w} s{stride}: relative error {err}"
        );

        // Through the ReLU, as the encoder's backward does.
        let dy_pre = nhwc(&(&dy * y.gt(0.0)));
        let (dw, db) = weight_grad(&shape, &nhwc(&x.detach()), &dy_pre).unwrap();
        let err = max_rel(&dw, &grads[1]);
        assert!(
            err < 1e-5,
            "weight gradient {cin}×{h}×{w} s{stride}: relative error {err}"
        );
        let err = max_rel(&db, &grads[2]);
        assert!(
            err < 1e-5,
            "bias gradient {cin}×{h}×{w} s{stride}: relative error {err}"
        );

        if stride == 1 {
            let dx = input_grad(&shape, &dy_pre, &weight.detach(), None).unwrap();
            let err = max_rel(&nchw(&dx), &grads[0]);
            assert!(
                err < 1e-5,
                "input gradient {cin}×{h}×{w}: relative error {err}"
            );
            // Through the ReLU that made x (x is a ReLU output here), fused.
            let x_nhwc = nhwc(&x.detach());
            let gated = input_grad(&shape, &dy_pre, &weight.detach(), Some(&x_nhwc)).unwrap();
            let err = max_rel(&nchw(&gated), &(&grads[0] * x.gt(0.0)));
            assert!(
                err < 1e-5,
                "gated input gradient {cin}×{h}×{w}: relative error {err}"
            );
        } else {
            assert!(input_grad(&shape, &dy_pre, &weight.detach(), None).is_err());
        }
    }
}

#[test]
fn the_flattened_gradient_goes_back_through_the_last_relu_channels_last() {
    tch::manual_seed(3);
    let opts = (Kind::Float, Device::Cpu);
    // An odd pixel count (not a multiple of the 64-pixel blocks), as the encoder's 35 × 35.
    let last = Tensor::randn([3, 9, 11, 32], opts).relu();
    let dh = Tensor::randn([3, 32 * 9 * 11], opts);
    let ours = relu_grad_to_channels_last(&dh, &last).unwrap();
    let torch = dh.view([3, 32, 9, 11]).permute([0, 2, 3, 1]) * last.gt(0.0);
    assert_eq!(ours.size(), torch.size());
    assert_eq!(max_rel(&ours, &torch), 0.0);
    assert!(matches!(
        relu_grad_to_channels_last(&dh.narrow(1, 0, 10), &last),
        Err(NativeConvError::Shape(_))
    ));
}

#[test]
fn tensors_the_kernels_cannot_read_are_refused() {
    if !available() {
        return;
    }
    let shape = ConvShape::new(32, 9, 9, 32, 3, 1);
    let w = Tensor::zeros([32, 32, 3, 3], (Kind::Float, Device::Cpu));
    let b = Tensor::zeros([32], (Kind::Float, Device::Cpu));
    let wrong_size = Tensor::zeros([2, 9, 8, 32], (Kind::Float, Device::Cpu));
    assert!(matches!(
        forward(&shape, &wrong_size, &w, &b, true),
        Err(NativeConvError::Shape(_))
    ));
    let not_contiguous =
        Tensor::zeros([2, 32, 9, 9], (Kind::Float, Device::Cpu)).permute([0, 2, 3, 1]);
    assert!(matches!(
        forward(&shape, &not_contiguous, &w, &b, true),
        Err(NativeConvError::Tensor(_))
    ));
    let half = Tensor::zeros([2, 9, 9, 32], (Kind::BFloat16, Device::Cpu));
    assert!(matches!(
        forward(&shape, &half, &w, &b, true),
        Err(NativeConvError::Tensor(_))
    ));
}

#[test]
fn bf16_weight_gradients_match_libtorch_on_the_same_bf16_values() {
    if !bf16::available() {
        eprintln!("skipped: this CPU lacks AVX-512F + AVX512-BF16");
        return;
    }
    tch::manual_seed(11);
    // An odd batch: its last image is paired with zeros.
    for batch in [5, 2] {
        for (cin, h, w, stride) in CASES {
            let shape =
                ConvShape::new(cin as usize, h as usize, w as usize, 32, 3, stride as usize);
            let opts = (Kind::Float, Device::Cpu);
            // Values that bf16 holds exactly, so libtorch's f32 gradient is the exact reference
            // up to the order of f32 sums.
            let as_bf16 = |t: Tensor| t.to_kind(Kind::BFloat16).to_kind(Kind::Float);
            let x = as_bf16(Tensor::randn([batch, cin, h, w], opts).relu());
            let weight = Tensor::randn([32, cin, 3, 3], opts).set_requires_grad(true);
            let bias = Tensor::zeros([32], opts).set_requires_grad(true);
            let y = x.conv2d(&weight, Some(&bias), [stride], [0], [1], 1);
            let dy = as_bf16(Tensor::randn(y.size(), opts));
            let grads = Tensor::run_backward(
                &[(&y * &dy).sum(Kind::Float)],
                &[&weight, &bias],
                false,
                false,
            );
            let to_bf16_nhwc = |t: &Tensor| nhwc(t).to_kind(Kind::BFloat16);
            let (dw, db) =
                bf16::weight_grad(&shape, &to_bf16_nhwc(&x), &to_bf16_nhwc(&dy)).unwrap();
            assert_eq!((dw.kind(), dw.size()), (Kind::Float, weight.size()));
            let err = max_rel(&dw, &grads[0]);
            assert!(
                err < 1e-5,
                "bf16 weight gradient, batch {batch}, {cin}×{h}×{w} s{stride}: relative error {err}"
            );
            let err = max_rel(&db, &grads[1]);
            assert!(
                err < 1e-5,
                "bf16 bias gradient, batch {batch}, {cin}×{h}×{w} s{stride}: relative error {err}"
            );
        }
    }
    // What the kernels cannot read is refused.
    let shape = ConvShape::new(32, 9, 9, 32, 3, 1);
    let f32_input = Tensor::zeros([2, 9, 9, 32], (Kind::Float, Device::Cpu));
    let dy = Tensor::zeros([2, 7, 7, 32], (Kind::BFloat16, Device::Cpu));
    assert!(matches!(
        bf16::weight_grad(&shape, &f32_input, &dy),
        Err(NativeConvError::Tensor(_))
    ));
    let short = dy.narrow(1, 0, 6).contiguous();
    assert!(matches!(
        bf16::weight_grad(&shape, &f32_input.to_kind(Kind::BFloat16), &short),
        Err(NativeConvError::Shape(_))
    ));
}

#[test]
fn the_bf16_gradient_goes_back_through_the_last_relu_as_libtorch_casts_it() {
    tch::manual_seed(5);
    let opts = (Kind::Float, Device::Cpu);
    let last = Tensor::randn([3, 9, 11, 32], opts)
        .relu()
        .to_kind(Kind::BFloat16);
    let dh = Tensor::randn([3, 32 * 9 * 11], opts);
    let ours = bf16::relu_grad_to_channels_last(&dh, &last).unwrap();
    let torch =
        (dh.view([3, 32, 9, 11]).permute([0, 2, 3, 1]) * last.gt(0.0)).to_kind(Kind::BFloat16);
    assert_eq!(ours.kind(), Kind::BFloat16);
    assert!(ours.equal(&torch));
}

#[test]
fn bf16_rounding_is_libtorchs() {
    let values: Vec<f32> = (0..4096)
        .map(|i| f32::from_bits(0x3f80_0000 + i * 0x0111))
        .chain([
            0.0,
            -0.0,
            1e-40,
            -3.5,
            f32::MAX,
            f32::INFINITY,
            -f32::INFINITY,
        ])
        .collect();
    let torch = Tensor::from_slice(&values).to_kind(Kind::BFloat16);
    let torch_bits: Vec<i16> = Vec::try_from(torch.view_dtype(Kind::Int16)).unwrap();
    for (v, t) in values.iter().zip(torch_bits) {
        assert_eq!(bf16::bf16_bits(*v), t as u16, "{v:e}");
    }
    assert!(half::bf16::from_bits(bf16::bf16_bits(f32::NAN)).is_nan());
}
