//! One small graph per operator and attribute form, compiled natively and run on tract, the
//! two compared; and the forms the native engine must decline (so the policy falls back).

use super::{compile, native_operators, Unsupported};
use crate::contract::ElemType;
use crate::engine::program::InputSlot;
use crate::engine::TractEngine;
use crate::onnx_proto::{
    attr_float, attr_int, attr_ints, attr_string, f32_tensor, i64_tensor, model, node, value_info,
};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::prelude::*;

/// Deterministic values in [-2, 2).
fn values(n: usize, seed: u64) -> Vec<f32> {
    crate::engine::test_values::uniform(n, seed, -2.0, 2.0)
}

/// A constant of `dims` with deterministic values.
fn weight(name: &str, dims: &[i64], seed: u64) -> pb::TensorProto {
    let n = dims.iter().product::<i64>() as usize;
    f32_tensor(name, dims, values(n, seed))
}

/// Positive values (variances).
fn positive(name: &str, dims: &[i64], seed: u64) -> pb::TensorProto {
    let n = dims.iter().product::<i64>() as usize;
    f32_tensor(
        name,
        dims,
        values(n, seed).iter().map(|v| v.abs() + 0.1).collect(),
    )
}

fn scalar(name: &str, v: f32) -> pb::TensorProto {
    f32_tensor(name, &[], vec![v])
}

struct Case {
    opset: i64,
    input: Vec<usize>,
    nodes: Vec<pb::NodeProto>,
    consts: Vec<pb::TensorProto>,
}

fn case(input: &[usize], nodes: Vec<pb::NodeProto>, consts: Vec<pb::TensorProto>) -> Case {
    Case {
        opset: 17,
        input: input.to_vec(),
        nodes,
        consts,
    }
}

impl Case {
    fn opset(mut self, opset: i64) -> Case {
        self.opset = opset;
        self
    }

    fn proto(&self) -> pb::ModelProto {
        let output = pb::ValueInfoProto {
            name: "y".into(),
            ..Default::default()
        };
        model(
            self.opset,
            self.nodes.clone(),
            self.consts.clone(),
            value_info("x", DataType::Float, &self.input),
            output,
        )
    }

    fn native(&self) -> Result<Vec<f32>, Unsupported> {
        let proto = self.proto();
        let graph = proto.graph.as_ref().expect("built with a graph");
        let program = compile(graph, None, "x", false, &self.input, "y")?;
        let mut bufs = program.buffers();
        let InputSlot::F32(slot) = program.input else {
            panic!("a float input");
        };
        let x = values(self.input.iter().product(), 7);
        bufs.get_mut(slot)[..x.len()].copy_from_slice(&x);
        Ok(program.run(&mut bufs, &[]).to_vec())
    }

    /// The reference: tract's typed model, before its optimiser rewrites it. (The optimised
    /// plan of tract-onnx 0.23.10 gets `k − Conv(x)` and `k / Conv(x)` wrong: it fuses them
    /// into the convolution as `Conv(x) + k` and ∞; see the per-channel cases below.)
    fn tract(&self) -> Vec<f32> {
        self.tract_with(false)
    }

    fn tract_with(&self, optimised: bool) -> Vec<f32> {
        let parsed = tract_onnx::onnx()
            .model_for_proto_model(&self.proto())
            .expect("tract parses the case");
        let typed = parsed
            .with_input_fact(0, InferenceFact::dt_shape(f32::datum_type(), &self.input))
            .and_then(|m| m.into_typed())
            .expect("tract types the case");
        let typed = if optimised {
            typed.into_optimized().expect("tract optimises it")
        } else {
            typed
        };
        let x = values(self.input.iter().product(), 7);
        let input = Tensor::from_shape(&self.input, &x).expect("input tensor");
        let out = typed
            .into_runnable()
            .and_then(|plan| plan.run(tvec!(input.into())))
            .expect("tract runs it");
        out[0]
            .to_plain_array_view::<f32>()
            .expect("f32 output")
            .iter()
            .copied()
            .collect()
    }
}

/// Compiles natively and agrees with tract to 1e-5 (relative above 1).
fn agrees(what: &str, c: Case) {
    let native = c
        .native()
        .unwrap_or_else(|Unsupported(why)| panic!("{what}: declined natively: {why}"));
    let tract = c.tract();
    assert_eq!(native.len(), tract.len(), "{what}: output sizes");
    for (i, (a, b)) in native.iter().zip(&tract).enumerate() {
        let tol = 1e-5 * b.abs().max(1.0);
        assert!(
            (a - b).abs() <= tol || (a.is_nan() && b.is_nan()) || a == b,
            "{what}: element {i}: native {a} vs tract {b}"
        );
    }
}

/// The native compiler declines, naming `reason`.
fn declines(what: &str, c: Case, reason: &str) {
    match c.native() {
        Ok(_) => panic!("{what}: compiled natively, should have declined"),
        Err(Unsupported(why)) => assert!(why.contains(reason), "{what}: declined with `{why}`"),
    }
}

fn unary(op: &str, attrs: Vec<pb::AttributeProto>) -> Case {
    case(&[1, 12], vec![node(op, &["x"], &["y"], attrs)], vec![])
}

#[test]
fn activations() {
    for op in ["Relu", "Tanh", "Sigmoid", "Neg", "Abs", "Exp", "Softplus"] {
        agrees(op, unary(op, vec![]));
    }
    agrees("Elu", unary("Elu", vec![]));
    agrees("Elu alpha", unary("Elu", vec![attr_float("alpha", 0.5)]));
    agrees("LeakyRelu", unary("LeakyRelu", vec![]));
    agrees(
        "LeakyRelu alpha",
        unary("LeakyRelu", vec![attr_float("alpha", 0.2)]),
    );
}

#[test]
fn clip_in_attribute_and_input_forms() {
    let attrs = vec![attr_float("min", -0.5), attr_float("max", 0.75)];
    agrees("Clip attributes (opset 6)", unary("Clip", attrs).opset(6));
    let both = case(
        &[1, 12],
        vec![node("Clip", &["x", "lo", "hi"], &["y"], vec![])],
        vec![scalar("lo", -0.5), scalar("hi", 0.75)],
    );
    agrees("Clip inputs", both);
    let max_only = case(
        &[1, 12],
        vec![node("Clip", &["x", "", "hi"], &["y"], vec![])],
        vec![scalar("hi", 0.75)],
    );
    agrees("Clip max only", max_only);
    agrees("Clip unbounded", unary("Clip", vec![]));
}

#[test]
fn arithmetic_with_the_constant_on_either_side() {
    for op in ["Add", "Sub", "Mul", "Div"] {
        for (shape, k) in [(vec![], "scalar"), (vec![6], "row"), (vec![1, 6], "full")] {
            let c = f32_tensor(
                "k",
                &shape,
                values(shape.iter().product::<i64>() as usize, 3)
                    .iter()
                    .map(|v| v.abs() + 0.5)
                    .collect(),
            );
            let right = case(
                &[1, 6],
                vec![node(op, &["x", "k"], &["y"], vec![])],
                vec![c.clone()],
            );
            agrees(&format!("{op} x, {k}"), right);
            let left = case(
                &[1, 6],
                vec![node(op, &["k", "x"], &["y"], vec![])],
                vec![c],
            );
            agrees(&format!("{op} {k}, x"), left);
        }
    }
    // Per channel on a convolution's channels-last output.
    let per_channel = case(
        &[1, 2, 5, 5],
        vec![
            node("Conv", &["x", "w"], &["c"], vec![]),
            node("Sub", &["k", "c"], &["y"], vec![]),
        ],
        vec![weight("w", &[3, 2, 3, 3], 1), weight("k", &[3, 1, 1], 2)],
    );
    agrees("Sub per channel after Conv, constant left", per_channel);
    let div = case(
        &[1, 2, 5, 5],
        vec![
            node("Conv", &["x", "w"], &["c"], vec![]),
            node("Div", &["k", "c"], &["y"], vec![]),
        ],
        vec![weight("w", &[3, 2, 3, 3], 1), weight("k", &[3, 1, 1], 2)],
    );
    agrees("Div per channel after Conv, constant left", div);
    let two_computed = case(
        &[1, 6],
        vec![
            node("Tanh", &["x"], &["t"], vec![]),
            node("Mul", &["t", "x"], &["y"], vec![]),
        ],
        vec![],
    );
    agrees("Mul of two computed tensors", two_computed);
}

#[test]
fn the_tract_fallback_runs_constant_minus_conv_as_written() {
    for op in ["Sub", "Div"] {
        let c = case(
            &[1, 2, 5, 5],
            vec![
                node("Conv", &["x", "w"], &["c"], vec![]),
                node(op, &["k", "c"], &["y"], vec![]),
            ],
            vec![weight("w", &[3, 2, 3, 3], 1), weight("k", &[3, 1, 1], 2)],
        );
        let parsed = tract_onnx::onnx()
            .model_for_proto_model(&c.proto())
            .unwrap();
        let engine = TractEngine::new(parsed, ElemType::F32, &c.input).unwrap();
        let x = values(c.input.iter().product(), 7);
        let mut out = Vec::new();
        let input = engine.input_tensor(None, Some(&x)).unwrap();
        engine
            .run(&mut engine.state().unwrap(), input, &mut out)
            .unwrap();
        assert_eq!(out, c.tract(), "k {op} Conv(x) on the fallback engine");
    }
}

fn conv(attrs: Vec<pb::AttributeProto>, input: &[usize], w: &[i64], bias: bool) -> Case {
    let mut inputs = vec!["x", "w"];
    let mut consts = vec![weight("w", w, 11)];
    if bias {
        inputs.push("b");
        consts.push(weight("b", &[w[0]], 12));
    }
    case(input, vec![node("Conv", &inputs, &["y"], attrs)], consts)
}

#[test]
fn conv_in_every_padding_stride_dilation_and_group_form() {
    let x = [1, 4, 9, 8];
    agrees("Conv plain", conv(vec![], &x, &[5, 4, 3, 3], true));
    agrees("Conv no bias", conv(vec![], &x, &[5, 4, 3, 3], false));
    agrees(
        "Conv pads strides",
        conv(
            vec![
                attr_ints("pads", &[1, 2, 0, 1]),
                attr_ints("strides", &[2, 1]),
            ],
            &x,
            &[5, 4, 3, 2],
            true,
        ),
    );
    agrees(
        "Conv dilations",
        conv(
            vec![attr_ints("dilations", &[2, 1])],
            &x,
            &[5, 4, 3, 3],
            true,
        ),
    );
    for auto in ["SAME_UPPER", "SAME_LOWER", "VALID"] {
        agrees(
            auto,
            conv(
                vec![attr_string("auto_pad", auto), attr_ints("strides", &[2, 2])],
                &x,
                &[5, 4, 2, 2],
                true,
            ),
        );
    }
    agrees(
        "Conv group 2",
        conv(vec![attr_int("group", 2)], &x, &[6, 2, 3, 3], true),
    );
    agrees(
        "Conv depthwise",
        conv(
            vec![attr_int("group", 4), attr_ints("pads", &[1, 1, 1, 1])],
            &x,
            &[4, 1, 3, 3],
            true,
        ),
    );
    agrees(
        "Conv kernel_shape",
        conv(
            vec![attr_ints("kernel_shape", &[3, 3])],
            &x,
            &[5, 4, 3, 3],
            true,
        ),
    );
}

fn batch_norm_consts(c: i64) -> Vec<pb::TensorProto> {
    vec![
        weight("scale", &[c], 21),
        weight("shift", &[c], 22),
        weight("mean", &[c], 23),
        positive("var", &[c], 24),
    ]
}

fn bn(input: &str, output: &str, attrs: Vec<pb::AttributeProto>) -> pb::NodeProto {
    node(
        "BatchNormalization",
        &[input, "scale", "shift", "mean", "var"],
        &[output],
        attrs,
    )
}

#[test]
fn batch_norm_folded_into_conv_and_dense_or_run_per_channel() {
    let mut consts = batch_norm_consts(5);
    consts.push(weight("w", &[5, 3, 3, 3], 1));
    consts.push(weight("b", &[5], 2));
    let after_conv = case(
        &[1, 3, 7, 7],
        vec![
            node("Conv", &["x", "w", "b"], &["c"], vec![]),
            bn("c", "n", vec![attr_float("epsilon", 1e-3)]),
            node("Relu", &["n"], &["y"], vec![]),
        ],
        consts,
    );
    let native = after_conv.native().expect("compiles");
    assert!(!native.is_empty());
    let proto = after_conv.proto();
    let program = compile(
        proto.graph.as_ref().unwrap(),
        None,
        "x",
        false,
        &after_conv.input,
        "y",
    )
    .unwrap();
    assert_eq!(
        program.labels,
        [
            "conv 3->5 k(3, 3) s(1, 1) out (5, 5) Relu",
            "to planar 5x25"
        ],
        "Conv → BatchNormalization → Relu is one step (then the output's layout)"
    );
    agrees("Conv → BatchNormalization → Relu", after_conv);

    let mut consts = batch_norm_consts(4);
    consts.push(weight("w", &[4, 6], 3));
    let after_gemm = case(
        &[1, 6],
        vec![
            node("Gemm", &["x", "w"], &["g"], vec![attr_int("transB", 1)]),
            bn("g", "y", vec![]),
        ],
        consts,
    );
    agrees("Gemm → BatchNormalization", after_gemm);

    let alone = case(
        &[1, 5, 4, 3],
        vec![bn("x", "y", vec![])],
        batch_norm_consts(5),
    );
    agrees("BatchNormalization of the input", alone);
    let vector = case(&[1, 5], vec![bn("x", "y", vec![])], batch_norm_consts(5));
    agrees("BatchNormalization of a vector", vector);

    let training = case(
        &[1, 5],
        vec![bn("x", "y", vec![attr_int("training_mode", 1)])],
        batch_norm_consts(5),
    );
    declines(
        "training-mode BatchNormalization",
        training,
        "training mode",
    );
}

fn pool(op: &str, attrs: Vec<pb::AttributeProto>) -> Case {
    case(&[1, 3, 9, 8], vec![node(op, &["x"], &["y"], attrs)], vec![])
}

#[test]
fn max_and_average_pooling() {
    for op in ["MaxPool", "AveragePool"] {
        let k = |k: i64| attr_ints("kernel_shape", &[k, k]);
        agrees(op, pool(op, vec![k(2)]));
        agrees(
            &format!("{op} strides"),
            pool(op, vec![k(3), attr_ints("strides", &[2, 2])]),
        );
        agrees(
            &format!("{op} pads"),
            pool(op, vec![k(3), attr_ints("pads", &[1, 1, 1, 0])]),
        );
        agrees(
            &format!("{op} SAME_UPPER"),
            pool(
                op,
                vec![
                    k(3),
                    attr_ints("strides", &[2, 2]),
                    attr_string("auto_pad", "SAME_UPPER"),
                ],
            ),
        );
        agrees(
            &format!("{op} ceil_mode"),
            pool(
                op,
                vec![
                    k(2),
                    attr_ints("strides", &[2, 2]),
                    attr_int("ceil_mode", 1),
                ],
            ),
        );
    }
    agrees(
        "AveragePool count_include_pad",
        pool(
            "AveragePool",
            vec![
                attr_ints("kernel_shape", &[3, 3]),
                attr_ints("pads", &[1, 1, 1, 1]),
                attr_int("count_include_pad", 1),
            ],
        ),
    );
    agrees(
        "MaxPool dilations",
        pool(
            "MaxPool",
            vec![
                attr_ints("kernel_shape", &[2, 2]),
                attr_ints("dilations", &[2, 2]),
            ],
        ),
    );
    let conv_relu_pool = case(
        &[1, 3, 10, 10],
        vec![
            node("Conv", &["x", "w"], &["c"], vec![]),
            node("Relu", &["c"], &["r"], vec![]),
            node(
                "MaxPool",
                &["r"],
                &["p"],
                vec![
                    attr_ints("kernel_shape", &[2, 2]),
                    attr_ints("strides", &[2, 2]),
                ],
            ),
            node("Flatten", &["p"], &["f"], vec![]),
            node("Gemm", &["f", "d"], &["y"], vec![attr_int("transB", 1)]),
        ],
        vec![weight("w", &[4, 3, 3, 3], 1), weight("d", &[2, 64], 2)],
    );
    agrees("Conv → Relu → MaxPool → Flatten → Gemm", conv_relu_pool);
    let indices = case(
        &[1, 3, 4, 4],
        vec![
            node(
                "MaxPool",
                &["x"],
                &["p", "i"],
                vec![attr_ints("kernel_shape", &[2, 2])],
            ),
            node("Cast", &["i"], &["y"], vec![attr_int("to", 1)]),
        ],
        vec![],
    );
    declines(
        "MaxPool with its indices used",
        indices,
        "more than one used output",
    );
}

#[test]
fn gemm_and_matmul_in_every_attribute_form() {
    let gemm = |attrs: Vec<pb::AttributeProto>, input: &[usize], b: &[i64], c: Option<&[i64]>| {
        let mut inputs = vec!["x", "b"];
        let mut consts = vec![weight("b", b, 31)];
        if let Some(c) = c {
            inputs.push("c");
            consts.push(weight("c", c, 32));
        }
        case(input, vec![node("Gemm", &inputs, &["y"], attrs)], consts)
    };
    agrees("Gemm", gemm(vec![], &[1, 6], &[6, 4], Some(&[4])));
    agrees("Gemm no C", gemm(vec![], &[1, 6], &[6, 4], None));
    agrees("Gemm scalar C", gemm(vec![], &[1, 6], &[6, 4], Some(&[])));
    agrees(
        "Gemm transB",
        gemm(vec![attr_int("transB", 1)], &[1, 6], &[4, 6], Some(&[4])),
    );
    agrees(
        "Gemm transA",
        gemm(vec![attr_int("transA", 1)], &[6, 1], &[6, 4], Some(&[4])),
    );
    agrees(
        "Gemm alpha beta",
        gemm(
            vec![attr_float("alpha", 0.5), attr_float("beta", 2.0)],
            &[1, 6],
            &[6, 4],
            Some(&[1, 4]),
        ),
    );
    let matmul = |input: &[usize]| {
        case(
            input,
            vec![
                node("MatMul", &["x", "w"], &["m"], vec![]),
                node("Add", &["m", "b"], &["y"], vec![]),
            ],
            vec![weight("w", &[6, 4], 33), weight("b", &[4], 34)],
        )
    };
    agrees("MatMul + Add", matmul(&[1, 6]));
    agrees("MatMul of [1, 1, K]", matmul(&[1, 1, 6]));
}

#[test]
fn shape_operators() {
    let conv_then = |nodes: Vec<pb::NodeProto>, consts: Vec<pb::TensorProto>| {
        let mut all = vec![node("Conv", &["x", "w"], &["c"], vec![])];
        all.extend(nodes);
        let mut k = vec![weight("w", &[3, 2, 2, 2], 41)];
        k.extend(consts);
        case(&[1, 2, 4, 4], all, k)
    };
    agrees(
        "Flatten",
        conv_then(vec![node("Flatten", &["c"], &["y"], vec![])], vec![]),
    );
    agrees(
        "Reshape",
        conv_then(
            vec![node("Reshape", &["c", "s"], &["y"], vec![])],
            vec![i64_tensor("s", &[2], vec![1, -1])],
        ),
    );
    agrees(
        "Squeeze and Unsqueeze (axes input)",
        case(
            &[1, 6],
            vec![
                node("Unsqueeze", &["x", "a"], &["u"], vec![]),
                node("Squeeze", &["u", "a"], &["y"], vec![]),
            ],
            vec![i64_tensor("a", &[1], vec![1])],
        ),
    );
    agrees(
        "Squeeze and Unsqueeze (axes attribute, opset 11)",
        case(
            &[1, 6],
            vec![
                node("Unsqueeze", &["x"], &["u"], vec![attr_ints("axes", &[1])]),
                node("Squeeze", &["u"], &["y"], vec![attr_ints("axes", &[1])]),
            ],
            vec![],
        )
        .opset(11),
    );
    agrees(
        "Constant",
        case(
            &[1, 6],
            vec![
                pb::NodeProto {
                    attribute: vec![pb::AttributeProto {
                        name: "value".into(),
                        r#type: pb::attribute_proto::AttributeType::Tensor as i32,
                        t: Some(weight("", &[6], 42)),
                        ..Default::default()
                    }],
                    ..node("Constant", &[], &["k"], vec![])
                },
                node("Mul", &["x", "k"], &["y"], vec![]),
            ],
            vec![],
        ),
    );
    agrees(
        "Identity",
        case(
            &[1, 6],
            vec![node("Identity", &["x"], &["y"], vec![])],
            vec![],
        ),
    );
}

/// LayerNorm as `torch.onnx.export` writes it below opset 17.
fn decomposed_layer_norm(square: &str, affine: bool) -> Case {
    let mut nodes = vec![
        node("ReduceMean", &["x"], &["m"], vec![attr_ints("axes", &[-1])]),
        node("Sub", &["x", "m"], &["d"], vec![]),
        if square == "Pow" {
            node("Pow", &["d", "two"], &["p"], vec![])
        } else {
            node("Mul", &["d", "d"], &["p"], vec![])
        },
        node("ReduceMean", &["p"], &["v"], vec![attr_ints("axes", &[-1])]),
        node("Add", &["v", "eps"], &["e"], vec![]),
        node("Sqrt", &["e"], &["s"], vec![]),
    ];
    if affine {
        nodes.push(node("Div", &["d", "s"], &["n"], vec![]));
        nodes.push(node("Mul", &["n", "gamma"], &["g"], vec![]));
        nodes.push(node("Add", &["g", "beta"], &["y"], vec![]));
    } else {
        nodes.push(node("Div", &["d", "s"], &["y"], vec![]));
    }
    case(
        &[1, 10],
        nodes,
        vec![
            scalar("two", 2.0),
            scalar("eps", 1e-5),
            weight("gamma", &[10], 51),
            weight("beta", &[10], 52),
        ],
    )
    .opset(13)
}

#[test]
fn layer_norm_as_one_operator_or_written_out() {
    let one = case(
        &[1, 10],
        vec![node(
            "LayerNormalization",
            &["x", "gamma", "beta"],
            &["y"],
            vec![attr_float("epsilon", 1e-3)],
        )],
        vec![weight("gamma", &[10], 51), weight("beta", &[10], 52)],
    );
    agrees("LayerNormalization", one);
    for square in ["Pow", "Mul"] {
        for affine in [true, false] {
            let c = decomposed_layer_norm(square, affine);
            let proto = c.proto();
            let program = compile(
                proto.graph.as_ref().unwrap(),
                None,
                "x",
                false,
                &c.input,
                "y",
            )
            .unwrap_or_else(|Unsupported(w)| panic!("{square} {affine}: {w}"));
            assert_eq!(
                program.labels,
                ["layer norm 1x10"],
                "written-out LayerNorm ({square}, affine {affine}) is one step"
            );
            agrees(
                &format!("written-out LayerNorm, {square}, affine {affine}"),
                c,
            );
        }
    }
    // A mean whose value is also used elsewhere is not a layer norm: it stays ReduceMean,
    // which the native engine does not cover.
    let mut leaky = decomposed_layer_norm("Pow", false);
    leaky.nodes.push(node("Add", &["y", "m"], &["z"], vec![]));
    leaky.nodes.last_mut().unwrap().output = vec!["z".into()];
    for n in &mut leaky.nodes {
        for o in &mut n.output {
            if o == "y" {
                *o = "yy".into();
            }
        }
        for i in &mut n.input {
            if i == "y" {
                *i = "yy".into();
            }
        }
    }
    leaky.nodes.last_mut().unwrap().output = vec!["y".into()];
    declines("a mean read twice", leaky, "ReduceMean");
}

/// LayerNorm as jax2onnx writes it (opset 18 axes inputs): the second moment
/// `E[x²] − E[x]²`, clamped at 0, over axis `axis` of the input.
fn second_moment_layer_norm(input: &[usize], axis: i64) -> Case {
    let mut c = case(
        input,
        vec![
            node(
                "ReduceMean",
                &["x", "axes"],
                &["m"],
                vec![attr_int("keepdims", 1)],
            ),
            node("Sub", &["x", "m"], &["xc"], vec![]),
            node("Mul", &["x", "x"], &["x2"], vec![]),
            node(
                "ReduceMean",
                &["x2", "axes"],
                &["m2"],
                vec![attr_int("keepdims", 1)],
            ),
            node("Mul", &["m", "m"], &["mm"], vec![]),
            node("Sub", &["m2", "mm"], &["var"], vec![]),
            node("Max", &["var", "zero"], &["var0"], vec![]),
            node("Add", &["var0", "eps"], &["ve"], vec![]),
            node("Sqrt", &["ve"], &["sd"], vec![]),
            node("Div", &["xc", "sd"], &["n"], vec![]),
            node("Mul", &["n", "gamma"], &["g"], vec![]),
            node("Add", &["g", "beta"], &["y"], vec![]),
        ],
        vec![
            i64_tensor("axes", &[1], vec![axis]),
            scalar("zero", 0.0),
            scalar("eps", 1e-6),
            weight("gamma", &[*input.last().unwrap() as i64], 61),
            weight("beta", &[*input.last().unwrap() as i64], 62),
        ],
    );
    c.opset = 18;
    c
}

#[test]
fn layer_norm_as_jax2onnx_writes_it() {
    let c = second_moment_layer_norm(&[1, 16], 1);
    assert_eq!(steps(&c), 1, "one layer norm step");
    agrees("jax2onnx's LayerNorm over axis 1 of [1, 16]", c);
    agrees("… over axis -1", second_moment_layer_norm(&[1, 16], -1));
    // Over a middle axis it is no layer normalisation over the last: declined.
    let mut middle = second_moment_layer_norm(&[1, 4, 16], 1);
    middle
        .consts
        .retain(|t| t.name != "gamma" && t.name != "beta");
    middle.consts.push(weight("gamma", &[4, 1], 61));
    middle.consts.push(weight("beta", &[4, 1], 62));
    declines("a mean over a middle axis", middle, "only the last axis");
}

#[test]
fn transposes_between_channels_last_and_first_images() {
    // An NHWC input wrapped for ONNX's NCHW Conv and back, as jax2onnx and tf2onnx write it;
    // 4 output channels (compacted from the 16-lane stride) and 16 (a rename).
    for cout in [4, 16] {
        let c = case(
            &[1, 6, 6, 3],
            vec![
                node(
                    "Transpose",
                    &["x"],
                    &["t"],
                    vec![attr_ints("perm", &[0, 3, 1, 2])],
                ),
                node("Conv", &["t", "w", "b"], &["c"], vec![]),
                node(
                    "Transpose",
                    &["c"],
                    &["back"],
                    vec![attr_ints("perm", &[0, 2, 3, 1])],
                ),
                node("Relu", &["back"], &["r"], vec![]),
                node("Reshape", &["r", "flat"], &["f"], vec![]),
                node("Gemm", &["f", "d"], &["y"], vec![attr_int("transB", 1)]),
            ],
            vec![
                weight("w", &[cout, 3, 3, 3], 71),
                weight("b", &[cout], 72),
                i64_tensor("flat", &[2], vec![1, -1]),
                weight("d", &[5, 16 * cout], 73),
            ],
        );
        agrees(&format!("NHWC → Conv ({cout} channels) → NHWC"), c);
    }
    // Moving only unit dimensions is a reshape; a constant is permuted at load.
    agrees(
        "Transpose of [1, 6] to [6, 1]",
        case(
            &[1, 6],
            vec![node("Transpose", &["x"], &["y"], vec![])],
            vec![],
        ),
    );
    agrees(
        "x + Transpose(constant)",
        case(
            &[2, 3],
            vec![
                node(
                    "Transpose",
                    &["k"],
                    &["kt"],
                    vec![attr_ints("perm", &[1, 0])],
                ),
                node("Add", &["x", "kt"], &["y"], vec![]),
            ],
            vec![weight("k", &[3, 2], 74)],
        ),
    );
    declines(
        "a general transpose of a computed value",
        case(
            &[1, 3, 4],
            vec![node(
                "Transpose",
                &["x"],
                &["y"],
                vec![attr_ints("perm", &[0, 2, 1])],
            )],
            vec![],
        ),
        "only between NHWC and NCHW",
    );
}

/// The number of steps `c` compiles to.
fn steps(c: &Case) -> usize {
    let proto = c.proto();
    compile(
        proto.graph.as_ref().unwrap(),
        None,
        "x",
        false,
        &c.input,
        "y",
    )
    .unwrap_or_else(|Unsupported(why)| panic!("declined: {why}"))
    .steps
    .len()
}

#[test]
fn pytorch_shape_subgraphs_fold_to_no_step() {
    // `h.view(h.shape[0], -1)` as the TorchScript exporter writes it, then the broadcast of
    // DrQ-v2's TruncatedNormal on the output: Shape → ConstantOfShape(0) → Add → Shape → Expand.
    let value = |v: f32| pb::AttributeProto {
        name: "value".into(),
        r#type: pb::attribute_proto::AttributeType::Tensor as i32,
        t: Some(f32_tensor("", &[1], vec![v])),
        ..Default::default()
    };
    let folded = case(
        &[1, 2, 6, 6],
        vec![
            node("Conv", &["x", "w"], &["c"], vec![]),
            node("Relu", &["c"], &["r"], vec![]),
            node("Shape", &["r"], &["s"], vec![]),
            node("Gather", &["s", "zero"], &["n"], vec![attr_int("axis", 0)]),
            node("Unsqueeze", &["n", "axes"], &["n1"], vec![]),
            node(
                "Concat",
                &["n1", "minus1"],
                &["shape"],
                vec![attr_int("axis", 0)],
            ),
            node("Reshape", &["r", "shape"], &["flat"], vec![]),
            node("Gemm", &["flat", "d"], &["g"], vec![attr_int("transB", 1)]),
            node("Tanh", &["g"], &["mu"], vec![]),
            node("Shape", &["mu"], &["ms"], vec![]),
            node("ConstantOfShape", &["ms"], &["zeros"], vec![value(0.0)]),
            node("Add", &["zeros", "mu"], &["sum"], vec![]),
            node("Add", &["sum", "std"], &["sum2"], vec![]),
            node("Shape", &["sum2"], &["bs"], vec![]),
            node("Expand", &["mu", "bs"], &["y"], vec![]),
        ],
        vec![
            weight("w", &[3, 2, 3, 3], 1),
            weight("d", &[4, 48], 2),
            i64_tensor("zero", &[], vec![0]),
            i64_tensor("axes", &[1], vec![0]),
            i64_tensor("minus1", &[1], vec![-1]),
            weight("std", &[1, 4], 3),
        ],
    );
    let plain = case(
        &[1, 2, 6, 6],
        vec![
            node("Conv", &["x", "w"], &["c"], vec![]),
            node("Relu", &["c"], &["r"], vec![]),
            node("Flatten", &["r"], &["flat"], vec![]),
            node("Gemm", &["flat", "d"], &["g"], vec![attr_int("transB", 1)]),
            node("Tanh", &["g"], &["y"], vec![]),
        ],
        vec![weight("w", &[3, 2, 3, 3], 1), weight("d", &[4, 48], 2)],
    );
    assert_eq!(
        steps(&folded),
        steps(&plain),
        "the shape arithmetic left steps"
    );
    assert_eq!(folded.native().unwrap(), plain.native().unwrap());
    agrees("folded shape subgraphs", folded);
}

#[test]
fn slices_ranges_and_casts_of_shapes_fold() {
    // Reshape to Concat(Slice(Shape(x), 0, 1), Cast(Range(3, 4, 1) * 4 → float → int64)):
    // [1, 12] → [1, 12].
    let c = case(
        &[1, 3, 4],
        vec![
            node("Shape", &["x"], &["s"], vec![]),
            node("Slice", &["s", "zero", "one"], &["batch"], vec![]),
            node("Range", &["three", "four", "step"], &["r"], vec![]),
            node("Mul", &["r", "four"], &["r4"], vec![]),
            node(
                "Cast",
                &["r4"],
                &["rf"],
                vec![attr_int("to", DataType::Float as i64)],
            ),
            node(
                "Cast",
                &["rf"],
                &["ri"],
                vec![attr_int("to", DataType::Int64 as i64)],
            ),
            node(
                "Concat",
                &["batch", "ri"],
                &["shape"],
                vec![attr_int("axis", 0)],
            ),
            node("Reshape", &["x", "shape"], &["flat"], vec![]),
            node("Relu", &["flat"], &["y"], vec![]),
        ],
        vec![
            i64_tensor("zero", &[1], vec![0]),
            i64_tensor("one", &[1], vec![1]),
            i64_tensor("three", &[], vec![3]),
            i64_tensor("four", &[], vec![4]),
            i64_tensor("step", &[], vec![1]),
        ],
    );
    assert_eq!(steps(&c), 1, "only the Relu computes");
    agrees("Slice, Range, Cast of shapes", c);
}

#[test]
fn expand_of_a_computed_tensor_to_its_own_shape_only() {
    let same = case(
        &[1, 4],
        vec![
            node("Relu", &["x"], &["r"], vec![]),
            node("Expand", &["r", "shape"], &["y"], vec![]),
        ],
        vec![i64_tensor("shape", &[2], vec![1, 1])],
    );
    agrees("Expand to the shape it has (1s keep dims)", same);
    let larger = case(
        &[1, 4],
        vec![
            node("Relu", &["x"], &["r"], vec![]),
            node("Expand", &["r", "shape"], &["y"], vec![]),
        ],
        vec![i64_tensor("shape", &[2], vec![3, 4])],
    );
    declines(
        "Expand to a larger shape",
        larger,
        "only to the shape it has",
    );
}

#[test]
fn a_huge_folded_constant_is_declined_not_allocated() {
    let c = case(
        &[1, 4],
        vec![
            node("ConstantOfShape", &["big"], &["z"], vec![]),
            node("Shape", &["z"], &["s"], vec![]),
            node("Relu", &["x"], &["y"], vec![]),
        ],
        vec![i64_tensor("big", &[2], vec![1 << 31, 1 << 31])],
    );
    declines("ConstantOfShape of 2^62 elements", c, "exceeds");
}

#[test]
fn every_registered_operator_has_a_case_here() {
    let this_file = include_str!("tests.rs");
    for op in native_operators() {
        assert!(
            this_file.contains(&format!("\"{op}\"")),
            "operator {op} is registered but not tested in compile/tests.rs"
        );
    }
}
