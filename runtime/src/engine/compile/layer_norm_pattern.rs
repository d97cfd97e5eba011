//! Layer normalisation as exporters write it before opset 17 (which has no
//! LayerNormalization): `ReduceMean → Sub → Pow(2) → ReduceMean → Add(ε) → Sqrt → Div`,
//! optionally `→ Mul(γ) → Add(β)`, over the last axis. Recognised before compilation and
//! replaced by one LayerNormalization node, which the normalisation kernel runs.

use super::attrs::{attr_i, attr_ints};
use super::values::Const;
use std::collections::HashMap;
use tract_onnx::pb;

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
        if let Some((chain, fused)) = matcher.chain_at(i) {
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

    /// A mean over the last axis, keeping it.
    fn is_last_axis_mean(&self, i: usize) -> bool {
        let n = &self.nodes[i];
        let axes = match n.input.get(1).filter(|s| !s.is_empty()) {
            Some(name) => (self.konst)(name).and_then(|k| k.i64s.map(|a| a.to_vec())),
            None => attr_ints(n, "axes"),
        };
        n.op_type == "ReduceMean"
            && axes.as_deref() == Some(&[-1])
            && attr_i(n, "keepdims").unwrap_or(1) != 0
    }

    /// The decomposed layer normalisation starting at node `i` (its first ReduceMean): the
    /// chain's node indices and the node replacing them.
    fn chain_at(&self, i: usize) -> Option<(Vec<usize>, pb::NodeProto)> {
        if !self.is_last_axis_mean(i) {
            return None;
        }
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
        if !self.is_last_axis_mean(var) {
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
        let mut chain = vec![i, sub, square, var, add_eps, sqrt, div];
        let (mut gamma, mut beta) = (String::new(), String::new());
        let mut last = div;
        if let Some(mul) = self.only_reader(self.out(div), "Mul") {
            let g = self.other_operand(mul, self.out(div))?;
            if (self.konst)(&g).is_some() {
                gamma = g;
                chain.push(mul);
                last = mul;
                if let Some(add) = self.only_reader(self.out(mul), "Add") {
                    let b = self.other_operand(add, self.out(mul))?;
                    if (self.konst)(&b).is_some() {
                        beta = b;
                        chain.push(add);
                        last = add;
                    }
                }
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
                    i: -1,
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
        Some((chain, fused))
    }
}
