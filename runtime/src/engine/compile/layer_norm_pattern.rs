//! Layer normalisation written out, as exporters do where they do not emit
//! LayerNormalization, over one axis, optionally followed by `→ Mul(γ) → Add(β)`:
//! * PyTorch before opset 17: `ReduceMean → Sub → Pow(2) → ReduceMean → Add(ε) → Sqrt → Div`;
//! * jax2onnx: the second moment, `ReduceMean(x), Sub(x, mean), Mul(x, x) → ReduceMean,
//!   Mul(mean, mean), Sub → Max(0) → Add(ε) → Sqrt → Div` (the same normalisation, its
//!   variance as E[x²] − E[x]², which the kernel computes more accurately as E[(x − mean)²]).
//!
//! Recognised before compilation and replaced by one LayerNormalization node, which the
//! normalisation kernel runs. The axis is checked to be the last one when the node compiles
//! (ranks are not known here): the fused node carries [`SINGLE_AXIS`].

use super::attrs::{attr_i, attr_ints};
use super::values::Const;
use std::collections::HashMap;
use tract_onnx::pb;

/// An attribute of the fused node: its axis is the one axis the means ran over, so it
/// normalises as LayerNormalization does only if that axis is the last.
pub(super) const SINGLE_AXIS: &str = "d3rq.single_axis";

/// `nodes` with every decomposed layer normalisation replaced by one LayerNormalization
/// node (at the place of the chain's last node). `konst` gives a constant's value by name;
/// `graph_outputs` are read outside the graph, so a chain exposing one is left alone.
pub(super) fn fuse(
    nodes: &[pb::NodeProto],
    konst: impl Fn(&str) -> Option<Const>,
    graph_outputs: &[&str],
) -> Vec<pb::NodeProto> {
    let mut readers: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, n) in nodes.iter().enumerate() {
        for input in n.input.iter().filter(|s| !s.is_empty()) {
            readers.entry(input.as_str()).or_default().push(i);
        }
    }
    for out in graph_outputs {
        readers.entry(out).or_default().push(usize::MAX);
    }
    let matcher = Matcher {
        nodes,
        readers,
        konst,
    };
    let mut replaced: HashMap<usize, pb::NodeProto> = HashMap::new();
    let mut removed = vec![false; nodes.len()];
    for i in 0..nodes.len() {
        if removed[i] {
            continue;
        }
        if let Some((chain, fused)) = matcher
            .chain_at(i)
            .or_else(|| matcher.second_moment_chain_at(i))
        {
            if chain.iter().any(|&j| removed[j]) {
                continue;
            }
            let last = *chain.iter().max().expect("a chain has nodes");
            for &j in &chain {
                removed[j] = true;
            }
            replaced.insert(last, fused);
        }
    }
    (0..nodes.len())
        .filter_map(|i| match replaced.remove(&i) {
            Some(fused) => Some(fused),
            None if removed[i] => None,
            None => Some(nodes[i].clone()),
        })
        .collect()
}

struct Matcher<'a, K> {
    nodes: &'a [pb::NodeProto],
    readers: HashMap<&'a str, Vec<usize>>,
    konst: K,
}

impl<K: Fn(&str) -> Option<Const>> Matcher<'_, K> {
    /// The node that alone reads `value`, if it is an `op`.
    fn only_reader(&self, value: &str, op: &str) -> Option<usize> {
        match self.readers.get(value).map(Vec::as_slice) {
            Some([j]) if *j != usize::MAX && self.nodes[*j].op_type == op => Some(*j),
            _ => None,
        }
    }

    fn out(&self, i: usize) -> &str {
        self.nodes[i]
            .output
            .first()
            .map(String::as_str)
            .unwrap_or("")
    }

    fn scalar(&self, name: &str) -> Option<f32> {
        (self.konst)(name)
            .filter(|k| k.f32s.len() == 1)
            .map(|k| k.f32s[0])
    }

    /// The other operand of binary node `i` when one of its operands is `value`.
    fn other_operand(&self, i: usize, value: &str) -> Option<String> {
        match self.nodes[i].input.as_slice() {
            [a, b] if a == value => Some(b.clone()),
            [a, b] if b == value => Some(a.clone()),
            _ => None,
        }
    }

    /// The axis of a mean over one axis, keeping it.
    fn mean_axis(&self, i: usize) -> Option<i64> {
        let n = &self.nodes[i];
        let axes = match n.input.get(1).filter(|s| !s.is_empty()) {
            Some(name) => (self.konst)(name).and_then(|k| k.i64s.map(|a| a.to_vec())),
            None => attr_ints(n, "axes"),
        };
        match axes.as_deref() {
            Some(&[a]) if n.op_type == "ReduceMean" && attr_i(n, "keepdims").unwrap_or(1) != 0 => {
                Some(a)
            }
            _ => None,
        }
    }

    /// The two-node readers of `value` (deduplicated), when there are exactly two.
    fn two_readers(&self, value: &str) -> Option<(usize, usize)> {
        let mut readers = self.readers.get(value)?.clone();
        readers.dedup();
        match readers.as_slice() {
            [a, b] if *a != usize::MAX && *b != usize::MAX => Some((*a, *b)),
            _ => None,
        }
    }

    /// jax2onnx's form, starting at node `i` (the mean of x).
    fn second_moment_chain_at(&self, i: usize) -> Option<(Vec<usize>, pb::NodeProto)> {
        let axis = self.mean_axis(i)?;
        let x = self.nodes[i].input.first()?.clone();
        let mean = self.out(i).to_string();
        // The mean feeds the centring and its own square, nothing else.
        let (a, b) = self.two_readers(&mean)?;
        let (sub, mean_sq) = if self.nodes[a].op_type == "Sub" {
            (a, b)
        } else {
            (b, a)
        };
        if self.nodes[sub].op_type != "Sub"
            || self.nodes[sub].input != [x.clone(), mean.clone()]
            || self.nodes[mean_sq].op_type != "Mul"
            || self.nodes[mean_sq].input != [mean.clone(), mean.clone()]
        {
            return None;
        }
        let x_sq = self.readers.get(x.as_str())?.iter().copied().find(|&j| {
            j != usize::MAX
                && self.nodes[j].op_type == "Mul"
                && self.nodes[j].input == [x.clone(), x.clone()]
        })?;
        let second = self.only_reader(self.out(x_sq), "ReduceMean")?;
        if self.mean_axis(second) != Some(axis) {
            return None;
        }
        let var = self.only_reader(self.out(second), "Sub")?;
        if self.nodes[var].input != [self.out(second).to_string(), self.out(mean_sq).to_string()]
            || self.only_reader(self.out(mean_sq), "Sub") != Some(var)
        {
            return None;
        }
        let mut chain = vec![i, sub, mean_sq, x_sq, second, var];
        // The clamp of a variance that rounding made negative, when there is one.
        let mut var_out = self.out(var).to_string();
        if let Some(max) = self.only_reader(&var_out, "Max") {
            if self.scalar(&self.other_operand(max, &var_out)?) != Some(0.0) {
                return None;
            }
            chain.push(max);
            var_out = self.out(max).to_string();
        }
        let add_eps = self.only_reader(&var_out, "Add")?;
        let eps = self.scalar(&self.other_operand(add_eps, &var_out)?)?;
        let sqrt = self.only_reader(self.out(add_eps), "Sqrt")?;
        let centred = self.out(sub);
        let div = self.only_reader(self.out(sqrt), "Div")?;
        if self.only_reader(centred, "Div") != Some(div)
            || self.nodes[div].input != [centred.to_string(), self.out(sqrt).to_string()]
        {
            return None;
        }
        chain.extend([add_eps, sqrt, div]);
        Some(self.finish(chain, x, div, eps, axis))
    }

    /// The decomposed layer normalisation starting at node `i` (its first ReduceMean): the
    /// chain's node indices and the node replacing them.
    fn chain_at(&self, i: usize) -> Option<(Vec<usize>, pb::NodeProto)> {
        let axis = self.mean_axis(i)?;
        let x = self.nodes[i].input.first()?.clone();
        let sub = self.only_reader(self.out(i), "Sub")?;
        if self.nodes[sub].input != [x.clone(), self.out(i).to_string()] {
            return None;
        }
        let centred = self.out(sub);
        // The centred value feeds the square and the division, nothing else.
        let mut readers = self.readers.get(centred)?.clone();
        readers.dedup();
        let [a, b] = readers.as_slice() else {
            return None;
        };
        let (square, div) = if self.nodes[*a].op_type == "Div" {
            (*b, *a)
        } else {
            (*a, *b)
        };
        let sq = &self.nodes[square];
        let squares = match sq.op_type.as_str() {
            "Pow" => {
                sq.input.first().map(String::as_str) == Some(centred)
                    && sq.input.get(1).and_then(|e| self.scalar(e)) == Some(2.0)
            }
            "Mul" => sq.input == [centred.to_string(), centred.to_string()],
            _ => false,
        };
        if !squares {
            return None;
        }
        let var = self.only_reader(self.out(square), "ReduceMean")?;
        if self.mean_axis(var) != Some(axis) {
            return None;
        }
        let add_eps = self.only_reader(self.out(var), "Add")?;
        let eps = self.scalar(&self.other_operand(add_eps, self.out(var))?)?;
        let sqrt = self.only_reader(self.out(add_eps), "Sqrt")?;
        if self.only_reader(self.out(sqrt), "Div")? != div
            || self.nodes[div].input != [centred.to_string(), self.out(sqrt).to_string()]
        {
            return None;
        }
        let chain = vec![i, sub, square, var, add_eps, sqrt, div];
        Some(self.finish(chain, x, div, eps, axis))
    }

    /// The chain ending in `div` (x normalised over `axis`), extended by a constant scale and
    /// shift when they follow, and the LayerNormalization node that replaces it.
    fn finish(
        &self,
        mut chain: Vec<usize>,
        x: String,
        div: usize,
        eps: f32,
        axis: i64,
    ) -> (Vec<usize>, pb::NodeProto) {
        let (mut gamma, mut beta) = (String::new(), String::new());
        let mut last = div;
        let g = self
            .only_reader(self.out(div), "Mul")
            .and_then(|mul| Some((mul, self.other_operand(mul, self.out(div))?)));
        if let Some((mul, g)) = g.filter(|(_, g)| (self.konst)(g).is_some()) {
            gamma = g;
            chain.push(mul);
            last = mul;
            let b = self
                .only_reader(self.out(mul), "Add")
                .and_then(|add| Some((add, self.other_operand(add, self.out(mul))?)));
            if let Some((add, b)) = b.filter(|(_, b)| (self.konst)(b).is_some()) {
                beta = b;
                chain.push(add);
                last = add;
            }
        }
        let fused = pb::NodeProto {
            name: format!("{} (recognised LayerNormalization)", self.nodes[div].name),
            op_type: "LayerNormalization".into(),
            input: vec![x, gamma, beta],
            output: vec![self.out(last).to_string()],
            attribute: vec![
                pb::AttributeProto {
                    name: "axis".into(),
                    i: axis,
                    r#type: pb::attribute_proto::AttributeType::Int as i32,
                    ..Default::default()
                },
                pb::AttributeProto {
                    name: SINGLE_AXIS.into(),
                    i: 1,
                    r#type: pb::attribute_proto::AttributeType::Int as i32,
                    ..Default::default()
                },
                pb::AttributeProto {
                    name: "epsilon".into(),
                    f: eps,
                    r#type: pb::attribute_proto::AttributeType::Float as i32,
                    ..Default::default()
                },
            ],
            ..Default::default()
        };
        (chain, fused)
    }
}
