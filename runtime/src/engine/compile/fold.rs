//! Shape arithmetic folded at load.
//!
//! PyTorch's exporters (and others) compute shapes inside the graph: `h.view(h.shape[0], -1)`
//! becomes `Shape → Gather → Unsqueeze → Concat → Reshape`, and DrQ-v2's `TruncatedNormal`
//! broadcast leaves `Shape → ConstantOfShape → Add → Expand` on the actor's output. With the
//! input shape fixed, every such node is a function of constants and of shapes the compiler
//! already knows, so it is evaluated here, once, into a constant: the program has no step for
//! it. Values computed only to have their shape read (the `Add` above feeds nothing but a
//! `Shape`) get their shape and no step ([`Val::ShapeOnly`]).
//!
//! Folded constants are bounded ([`MAX_FOLDED_ELEMENTS`]): a graph that asks for a larger one
//! (a `ConstantOfShape` of a huge shape) is not compiled natively instead of exhausting memory.

use super::attrs::{attr, attr_i, attr_ints, input, optional_input};
use super::constants::load_const;
use super::values::{numel, Const, Val};
use super::{unsupported, Compiler, Unsupported, R};
use std::collections::HashSet;
use std::sync::Arc;
use tract_onnx::pb;

/// The largest constant folding may create, in elements (64 MB of f32).
pub(super) const MAX_FOLDED_ELEMENTS: usize = 1 << 24;

/// Operators evaluated at load when all their inputs are constants.
const FOLDABLE: &[&str] = &[
    "ConstantOfShape",
    "Gather",
    "Slice",
    "Concat",
    "Cast",
    "Add",
    "Sub",
    "Mul",
    "Div",
    "Neg",
    "Equal",
    "Where",
    "Range",
    "Expand",
    "Transpose",
];

/// Element-wise operators whose output shape follows from their inputs' shapes alone.
const ELEMENTWISE: &[&str] = &[
    "Add",
    "Sub",
    "Mul",
    "Div",
    "Relu",
    "Tanh",
    "Sigmoid",
    "Neg",
    "Abs",
    "Exp",
    "Softplus",
    "LeakyRelu",
    "Elu",
    "Clip",
    "Identity",
    "Cast",
];

/// The values whose contents (not only their shape) the output depends on: the output, and
/// every input of a node that computes one of them, except the data input of `Shape`/`Size`.
pub(super) fn needed_by_value(nodes: &[pb::NodeProto], output: &str) -> HashSet<String> {
    let mut needed = HashSet::from([output.to_string()]);
    for n in nodes.iter().rev() {
        if n.output.iter().any(|o| needed.contains(o))
            && !matches!(n.op_type.as_str(), "Shape" | "Size")
        {
            needed.extend(n.input.iter().filter(|i| !i.is_empty()).cloned());
        }
    }
    needed
}

impl Compiler {
    /// Evaluates `n` at load when it is shape arithmetic: a `Shape`/`Size` of a value whose
    /// dims are known, or a [`FOLDABLE`] operator on constants. `None` when it is not.
    pub(super) fn fold(&self, n: &pb::NodeProto) -> R<Option<Const>> {
        let op = n.op_type.as_str();
        if op == "Shape" || op == "Size" {
            let dims = self.dims(input(n, 0)?)?;
            return Ok(Some(if op == "Size" {
                Const::ints(vec![], vec![to_i64(numel(&dims))?])
            } else {
                shape_of(n, &dims)?
            }));
        }
        if !FOLDABLE.contains(&op) {
            return Ok(None);
        }
        let mut inputs = Vec::with_capacity(n.input.len());
        for name in &n.input {
            if name.is_empty() {
                inputs.push(None);
                continue;
            }
            match self.konst(name)? {
                Some(k) => inputs.push(Some(k)),
                None => return Ok(None),
            }
        }
        evaluate(n, &inputs).map(Some)
    }

    /// The dims of a value only computed for its shape: `n`'s output, when `n` is
    /// element-wise (broadcasting its inputs). `None` for other operators.
    pub(super) fn shape_only_dims(&self, n: &pb::NodeProto) -> R<Option<Vec<usize>>> {
        if !ELEMENTWISE.contains(&n.op_type.as_str()) {
            return Ok(None);
        }
        let mut dims: Vec<usize> = Vec::new();
        // Only the data inputs: Clip's bounds are scalars and broadcast anyway.
        for name in n.input.iter().filter(|i| !i.is_empty()) {
            dims = broadcast(&dims, &self.dims(name)?)?;
        }
        Ok(Some(dims))
    }

    /// Records `out` as a value whose shape alone is known.
    pub(super) fn set_shape_only(&mut self, out: &str, dims: Vec<usize>) {
        self.set(out, Val::ShapeOnly { dims });
    }
}

impl Const {
    /// An integer constant (its floats too).
    pub(super) fn ints(dims: Vec<usize>, v: Vec<i64>) -> Const {
        Const {
            dims,
            f32s: Arc::new(v.iter().map(|&x| x as f32).collect()),
            i64s: Some(Arc::new(v)),
        }
    }

    /// A float constant.
    pub(super) fn floats(dims: Vec<usize>, v: Vec<f32>) -> Const {
        Const {
            dims,
            f32s: Arc::new(v),
            i64s: None,
        }
    }

    /// The elements at `idx` (flat positions), shaped `dims`.
    fn pick(&self, dims: Vec<usize>, idx: &[usize]) -> Const {
        Const {
            dims,
            f32s: Arc::new(idx.iter().map(|&i| self.f32s[i]).collect()),
            i64s: self
                .i64s
                .as_ref()
                .map(|v| Arc::new(idx.iter().map(|&i| v[i]).collect())),
        }
    }

    fn as_ints(&self, what: &str) -> R<&[i64]> {
        match &self.i64s {
            Some(v) => Ok(v),
            None => unsupported(format!("{what} must be integers")),
        }
    }

    fn scalar(&self, what: &str) -> R<Const> {
        if self.f32s.len() != 1 {
            return unsupported(format!("{what} must be a scalar"));
        }
        Ok(self.clone())
    }
}

fn to_i64(v: usize) -> R<i64> {
    i64::try_from(v).map_err(|_| Unsupported(format!("dimension {v} overflows int64")))
}

/// Checked element count of folded dims, within [`MAX_FOLDED_ELEMENTS`].
fn folded_len(dims: &[usize]) -> R<usize> {
    dims.iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .filter(|&n| n <= MAX_FOLDED_ELEMENTS)
        .ok_or_else(|| {
            Unsupported(format!(
                "a folded constant of shape {dims:?} exceeds {MAX_FOLDED_ELEMENTS} elements"
            ))
        })
}

/// Dims from a shape tensor's values (no negative dimension).
fn dims_from(shape: &Const, what: &str) -> R<Vec<usize>> {
    shape
        .as_ints(what)?
        .iter()
        .map(|&d| usize::try_from(d).map_err(|_| Unsupported(format!("{what} has dimension {d}"))))
        .collect()
}

/// `Shape`, with opset 15's optional `start` and `end`.
fn shape_of(n: &pb::NodeProto, dims: &[usize]) -> R<Const> {
    let rank = dims.len() as i64;
    let clamp = |v: i64| (if v < 0 { v + rank } else { v }).clamp(0, rank) as usize;
    let start = clamp(attr_i(n, "start").unwrap_or(0));
    let end = clamp(attr_i(n, "end").unwrap_or(rank));
    let v = dims[start..end.max(start)]
        .iter()
        .map(|&d| to_i64(d))
        .collect::<R<Vec<_>>>()?;
    Ok(Const::ints(vec![v.len()], v))
}

/// Numpy broadcasting of two shapes.
fn broadcast(a: &[usize], b: &[usize]) -> R<Vec<usize>> {
    let rank = a.len().max(b.len());
    let at = |d: &[usize], i: usize| {
        if i + d.len() >= rank {
            d[i + d.len() - rank]
        } else {
            1
        }
    };
    (0..rank)
        .map(|i| match (at(a, i), at(b, i)) {
            (x, y) if x == y => Ok(x),
            (1, y) => Ok(y),
            (x, 1) => Ok(x),
            (x, y) => unsupported(format!(
                "shapes {a:?} and {b:?} do not broadcast ({x} vs {y})"
            )),
        })
        .collect()
}

/// For each element of `out` (row-major), the flat position in a tensor of `src` dims that
/// broadcasts to it.
fn broadcast_index(src: &[usize], out: &[usize]) -> Vec<usize> {
    let rank = out.len();
    let mut sd = vec![1; rank - src.len()];
    sd.extend_from_slice(src);
    let mut strides = vec![0; rank];
    let mut s = 1;
    for i in (0..rank).rev() {
        strides[i] = if sd[i] == 1 { 0 } else { s };
        s *= sd[i];
    }
    let mut idx = vec![0; rank];
    (0..numel(out))
        .map(|_| {
            let off = idx.iter().zip(&strides).map(|(i, s)| i * s).sum();
            for d in (0..rank).rev() {
                idx[d] += 1;
                if idx[d] < out[d] {
                    break;
                }
                idx[d] = 0;
            }
            off
        })
        .collect()
}

fn axis_of(v: i64, rank: usize, what: &str) -> R<usize> {
    let r = rank as i64;
    let a = if v < 0 { v + r } else { v };
    if (0..r).contains(&a) {
        Ok(a as usize)
    } else {
        unsupported(format!("{what} {v} out of range for rank {rank}"))
    }
}

fn arg<'a>(inputs: &'a [Option<Const>], i: usize, n: &pb::NodeProto) -> R<&'a Const> {
    inputs
        .get(i)
        .and_then(Option::as_ref)
        .ok_or_else(|| Unsupported(format!("{} is missing input {i}", n.op_type)))
}

/// Evaluates a [`FOLDABLE`] node on constant inputs.
fn evaluate(n: &pb::NodeProto, inputs: &[Option<Const>]) -> R<Const> {
    match n.op_type.as_str() {
        "ConstantOfShape" => constant_of_shape(n, arg(inputs, 0, n)?),
        "Gather" => gather(n, arg(inputs, 0, n)?, arg(inputs, 1, n)?),
        "Slice" => slice(n, inputs),
        "Concat" => concat(n, inputs),
        "Cast" => cast(n, arg(inputs, 0, n)?),
        "Expand" => {
            let (x, shape) = (arg(inputs, 0, n)?, arg(inputs, 1, n)?);
            let dims = broadcast(&x.dims, &dims_from(shape, "Expand's shape")?)?;
            folded_len(&dims)?;
            Ok(x.pick(dims.clone(), &broadcast_index(&x.dims, &dims)))
        }
        "Where" => {
            let (c, x, y) = (arg(inputs, 0, n)?, arg(inputs, 1, n)?, arg(inputs, 2, n)?);
            let dims = broadcast(&broadcast(&c.dims, &x.dims)?, &y.dims)?;
            folded_len(&dims)?;
            let (ic, ix, iy) = (
                broadcast_index(&c.dims, &dims),
                broadcast_index(&x.dims, &dims),
                broadcast_index(&y.dims, &dims),
            );
            let take_x: Vec<bool> = ic.iter().map(|&i| c.f32s[i] != 0.0).collect();
            let f32s = (0..ic.len())
                .map(|e| {
                    if take_x[e] {
                        x.f32s[ix[e]]
                    } else {
                        y.f32s[iy[e]]
                    }
                })
                .collect();
            let i64s = match (&x.i64s, &y.i64s) {
                (Some(xi), Some(yi)) => Some(Arc::new(
                    (0..ic.len())
                        .map(|e| if take_x[e] { xi[ix[e]] } else { yi[iy[e]] })
                        .collect(),
                )),
                _ => None,
            };
            Ok(Const {
                dims,
                f32s: Arc::new(f32s),
                i64s,
            })
        }
        "Range" => range(n, inputs),
        "Transpose" => {
            let x = arg(inputs, 0, n)?;
            let rank = x.dims.len();
            let perm = match attr_ints(n, "perm") {
                Some(p) => permutation(&p, rank)?,
                None => (0..rank).rev().collect(),
            };
            Ok(transposed(x, &perm))
        }
        "Neg" => {
            let x = arg(inputs, 0, n)?;
            Ok(match &x.i64s {
                Some(v) => Const::ints(
                    x.dims.clone(),
                    v.iter().map(|&a| a.wrapping_neg()).collect(),
                ),
                None => Const::floats(x.dims.clone(), x.f32s.iter().map(|a| -a).collect()),
            })
        }
        op => arithmetic(op, arg(inputs, 0, n)?, arg(inputs, 1, n)?),
    }
}

/// `perm` checked as a permutation of `0..rank`.
pub(super) fn permutation(perm: &[i64], rank: usize) -> R<Vec<usize>> {
    let p: Vec<usize> = perm
        .iter()
        .map(|&a| axis_of(a, rank, "Transpose axis"))
        .collect::<R<_>>()?;
    let mut seen = vec![false; rank];
    if p.len() != rank || p.iter().any(|&a| std::mem::replace(&mut seen[a], true)) {
        return unsupported(format!("Transpose perm {perm:?} of rank {rank}"));
    }
    Ok(p)
}

/// `x` with its axes permuted: output axis `i` is input axis `perm[i]`.
fn transposed(x: &Const, perm: &[usize]) -> Const {
    let rank = x.dims.len();
    let dims: Vec<usize> = perm.iter().map(|&p| x.dims[p]).collect();
    let mut in_strides = vec![1usize; rank];
    for i in (0..rank.saturating_sub(1)).rev() {
        in_strides[i] = in_strides[i + 1] * x.dims[i + 1];
    }
    let strides: Vec<usize> = perm.iter().map(|&p| in_strides[p]).collect();
    let mut idx = Vec::with_capacity(numel(&dims));
    let mut pos = vec![0usize; rank];
    for _ in 0..numel(&dims) {
        idx.push(pos.iter().zip(&strides).map(|(p, s)| p * s).sum());
        for d in (0..rank).rev() {
            pos[d] += 1;
            if pos[d] < dims[d] {
                break;
            }
            pos[d] = 0;
        }
    }
    x.pick(dims, &idx)
}

fn constant_of_shape(n: &pb::NodeProto, shape: &Const) -> R<Const> {
    let dims = dims_from(shape, "ConstantOfShape's shape")?;
    let len = folded_len(&dims)?;
    let value = match attr(n, "value").and_then(|a| a.t.as_ref()) {
        Some(t) => load_const(t, None)?,
        None => Const::floats(vec![1], vec![0.0]),
    };
    if value.f32s.len() != 1 {
        return unsupported("ConstantOfShape's value must have one element");
    }
    Ok(match &value.i64s {
        Some(v) => Const::ints(dims, vec![v[0]; len]),
        None => Const::floats(dims, vec![value.f32s[0]; len]),
    })
}

fn gather(n: &pb::NodeProto, data: &Const, indices: &Const) -> R<Const> {
    let rank = data.dims.len();
    if rank == 0 {
        return unsupported("Gather of a scalar");
    }
    let axis = axis_of(attr_i(n, "axis").unwrap_or(0), rank, "Gather axis")?;
    let size = data.dims[axis];
    let picks = indices
        .as_ints("Gather's indices")?
        .iter()
        .map(|&i| {
            let j = if i < 0 { i + size as i64 } else { i };
            usize::try_from(j)
                .ok()
                .filter(|&j| j < size)
                .ok_or_else(|| Unsupported(format!("Gather index {i} out of range for {size}")))
        })
        .collect::<R<Vec<_>>>()?;
    let outer = numel(&data.dims[..axis]);
    let inner = numel(&data.dims[axis + 1..]);
    let mut dims = data.dims[..axis].to_vec();
    dims.extend_from_slice(&indices.dims);
    dims.extend_from_slice(&data.dims[axis + 1..]);
    folded_len(&dims)?;
    let mut idx = Vec::with_capacity(numel(&dims));
    for o in 0..outer {
        for &p in &picks {
            idx.extend((0..inner).map(|i| (o * size + p) * inner + i));
        }
    }
    Ok(data.pick(dims, &idx))
}

fn slice(n: &pb::NodeProto, inputs: &[Option<Const>]) -> R<Const> {
    let data = arg(inputs, 0, n)?;
    let rank = data.dims.len();
    let ints = |i: usize, what: &str| -> R<Option<Vec<i64>>> {
        match inputs.get(i).and_then(Option::as_ref) {
            Some(k) => Ok(Some(k.as_ints(what)?.to_vec())),
            None => Ok(None),
        }
    };
    // Opset 10 moved starts, ends and axes from attributes to inputs and added steps.
    let (starts, ends, axes, steps) = if optional_input(n, 1).is_some() {
        (
            ints(1, "Slice's starts")?.unwrap_or_default(),
            ints(2, "Slice's ends")?.unwrap_or_default(),
            ints(3, "Slice's axes")?,
            ints(4, "Slice's steps")?,
        )
    } else {
        (
            attr_ints(n, "starts").unwrap_or_default(),
            attr_ints(n, "ends").unwrap_or_default(),
            attr_ints(n, "axes"),
            None,
        )
    };
    if starts.len() != ends.len() {
        return unsupported("Slice's starts and ends differ in length");
    }
    let axes = axes.unwrap_or_else(|| (0..starts.len() as i64).collect());
    let steps = steps.unwrap_or_else(|| vec![1; starts.len()]);
    if axes.len() != starts.len() || steps.len() != starts.len() {
        return unsupported("Slice's axes or steps differ in length from its starts");
    }
    // Per axis: first index, step, count.
    let mut plan: Vec<(i64, i64, usize)> = data.dims.iter().map(|&d| (0, 1, d)).collect();
    for (((&s, &e), &a), &st) in starts.iter().zip(&ends).zip(&axes).zip(&steps) {
        let a = axis_of(a, rank, "Slice axis")?;
        if st == 0 {
            return unsupported("Slice step 0");
        }
        let d = data.dims[a] as i64;
        let norm = |v: i64| if v < 0 { v.saturating_add(d) } else { v };
        let (s, e) = (norm(s), norm(e));
        let (s, e) = if st > 0 {
            (s.clamp(0, d), e.clamp(0, d))
        } else {
            (s.clamp(-1, d - 1), e.clamp(-1, d - 1))
        };
        let span = if st > 0 { e - s } else { s - e };
        let count = if span <= 0 {
            0
        } else {
            (span + st.abs() - 1) / st.abs()
        };
        plan[a] = (s, st, count as usize);
    }
    let dims: Vec<usize> = plan.iter().map(|p| p.2).collect();
    folded_len(&dims)?;
    let mut strides = vec![1usize; rank];
    for i in (0..rank.saturating_sub(1)).rev() {
        strides[i] = strides[i + 1] * data.dims[i + 1];
    }
    let mut idx = Vec::with_capacity(numel(&dims));
    let mut pos = vec![0usize; rank];
    for _ in 0..numel(&dims) {
        let off: i64 = (0..rank)
            .map(|i| (plan[i].0 + plan[i].1 * pos[i] as i64) * strides[i] as i64)
            .sum();
        idx.push(off as usize);
        for d in (0..rank).rev() {
            pos[d] += 1;
            if pos[d] < dims[d] {
                break;
            }
            pos[d] = 0;
        }
    }
    Ok(data.pick(dims, &idx))
}

fn concat(n: &pb::NodeProto, inputs: &[Option<Const>]) -> R<Const> {
    let parts: Vec<&Const> = inputs.iter().flatten().collect();
    let first = parts
        .first()
        .ok_or(Unsupported("Concat of nothing".into()))?;
    let rank = first.dims.len();
    let axis = axis_of(attr_i(n, "axis").unwrap_or(0), rank, "Concat axis")?;
    for p in &parts {
        if p.dims.len() != rank || (0..rank).any(|i| i != axis && p.dims[i] != first.dims[i]) {
            return unsupported(format!("Concat of {:?} and {:?}", first.dims, p.dims));
        }
    }
    let mut dims = first.dims.clone();
    dims[axis] = parts.iter().map(|p| p.dims[axis]).sum();
    folded_len(&dims)?;
    let outer = numel(&first.dims[..axis]);
    let ints = parts.iter().all(|p| p.i64s.is_some());
    let (mut f32s, mut i64s) = (Vec::new(), Vec::new());
    for o in 0..outer {
        for p in &parts {
            let chunk = numel(&p.dims[axis..]);
            f32s.extend_from_slice(&p.f32s[o * chunk..(o + 1) * chunk]);
            if let (true, Some(v)) = (ints, &p.i64s) {
                i64s.extend_from_slice(&v[o * chunk..(o + 1) * chunk]);
            }
        }
    }
    Ok(Const {
        dims,
        f32s: Arc::new(f32s),
        i64s: ints.then(|| Arc::new(i64s)),
    })
}

fn cast(n: &pb::NodeProto, x: &Const) -> R<Const> {
    use pb::tensor_proto::DataType as D;
    let to = attr_i(n, "to").unwrap_or(0);
    let to = D::try_from(to as i32).map_err(|_| Unsupported(format!("Cast to type {to}")))?;
    let ints = |f: &dyn Fn(i64) -> i64| -> Vec<i64> {
        match &x.i64s {
            Some(v) => v.iter().map(|&a| f(a)).collect(),
            // Float to integer truncates toward zero (saturating at the range's ends).
            None => x.f32s.iter().map(|&a| f(a as i64)).collect(),
        }
    };
    Ok(match to {
        D::Float | D::Double | D::Float16 | D::Bfloat16 => {
            Const::floats(x.dims.clone(), x.f32s.to_vec())
        }
        D::Bool => Const::ints(
            x.dims.clone(),
            x.f32s.iter().map(|&a| i64::from(a != 0.0)).collect(),
        ),
        D::Int64 | D::Uint64 => Const::ints(x.dims.clone(), ints(&|a| a)),
        D::Int32 => Const::ints(x.dims.clone(), ints(&|a| a as i32 as i64)),
        D::Uint32 => Const::ints(x.dims.clone(), ints(&|a| a as u32 as i64)),
        D::Int16 => Const::ints(x.dims.clone(), ints(&|a| a as i16 as i64)),
        D::Uint16 => Const::ints(x.dims.clone(), ints(&|a| a as u16 as i64)),
        D::Int8 => Const::ints(x.dims.clone(), ints(&|a| a as i8 as i64)),
        D::Uint8 => Const::ints(x.dims.clone(), ints(&|a| a as u8 as i64)),
        other => return unsupported(format!("Cast of a constant to {other:?}")),
    })
}

fn range(n: &pb::NodeProto, inputs: &[Option<Const>]) -> R<Const> {
    let (s, l, d) = (
        arg(inputs, 0, n)?.scalar("Range's start")?,
        arg(inputs, 1, n)?.scalar("Range's limit")?,
        arg(inputs, 2, n)?.scalar("Range's delta")?,
    );
    if let (Some(s), Some(l), Some(d)) = (&s.i64s, &l.i64s, &d.i64s) {
        let (s, l, d) = (s[0], l[0], d[0]);
        if d == 0 {
            return unsupported("Range with delta 0");
        }
        let span = l.saturating_sub(s);
        let count = if (span > 0) == (d > 0) && span != 0 {
            (span.unsigned_abs().div_ceil(d.unsigned_abs())) as usize
        } else {
            0
        };
        folded_len(&[count])?;
        let v = (0..count as i64).map(|i| s + i * d).collect::<Vec<_>>();
        return Ok(Const::ints(vec![count], v));
    }
    let (s, l, d) = (s.f32s[0], l.f32s[0], d.f32s[0]);
    let count = ((l - s) / d).ceil();
    if !count.is_finite() {
        return unsupported("Range with a non-finite count");
    }
    let count = count.max(0.0) as usize;
    folded_len(&[count])?;
    Ok(Const::floats(
        vec![count],
        (0..count).map(|i| s + i as f32 * d).collect(),
    ))
}

/// Add, Sub, Mul, Div, Equal with broadcasting; in integers when both sides are integers.
fn arithmetic(op: &str, a: &Const, b: &Const) -> R<Const> {
    let dims = broadcast(&a.dims, &b.dims)?;
    folded_len(&dims)?;
    let (ia, ib) = (
        broadcast_index(&a.dims, &dims),
        broadcast_index(&b.dims, &dims),
    );
    if let (Some(x), Some(y)) = (&a.i64s, &b.i64s) {
        let f = |p: i64, q: i64| -> R<i64> {
            Ok(match op {
                "Add" => p.wrapping_add(q),
                "Sub" => p.wrapping_sub(q),
                "Mul" => p.wrapping_mul(q),
                // Integer division truncates toward zero, as onnxruntime's does.
                "Div" if q != 0 => p.wrapping_div(q),
                "Div" => return unsupported("integer division by zero in shape arithmetic"),
                "Equal" => i64::from(p == q),
                _ => return unsupported(format!("{op} of constants")),
            })
        };
        let v = ia
            .iter()
            .zip(&ib)
            .map(|(&i, &j)| f(x[i], y[j]))
            .collect::<R<Vec<_>>>()?;
        return Ok(Const::ints(dims, v));
    }
    let (x, y) = (&a.f32s, &b.f32s);
    let v: Vec<f32> = ia
        .iter()
        .zip(&ib)
        .map(|(&i, &j)| match op {
            "Add" => x[i] + y[j],
            "Sub" => x[i] - y[j],
            "Mul" => x[i] * y[j],
            "Div" => x[i] / y[j],
            _ => f32::from(u8::from(x[i] == y[j])),
        })
        .collect();
    Ok(if op == "Equal" {
        Const::ints(dims, v.iter().map(|&e| e as i64).collect())
    } else {
        Const::floats(dims, v)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(op: &str, attrs: Vec<pb::AttributeProto>) -> pb::NodeProto {
        pb::NodeProto {
            op_type: op.into(),
            attribute: attrs,
            ..pb::NodeProto::default()
        }
    }
    fn int_attr(name: &str, i: i64) -> pb::AttributeProto {
        pb::AttributeProto {
            name: name.into(),
            i,
            r#type: pb::attribute_proto::AttributeType::Int as i32,
            ..pb::AttributeProto::default()
        }
    }
    fn ints(dims: &[usize], v: &[i64]) -> Option<Const> {
        Some(Const::ints(dims.to_vec(), v.to_vec()))
    }
    fn got(k: &Const) -> (Vec<usize>, Vec<i64>) {
        (k.dims.clone(), k.i64s.as_ref().unwrap().to_vec())
    }

    #[test]
    fn the_view_of_pytorchs_flatten_folds_to_a_shape() {
        // Shape [1,4,35,35] → Gather(0) → Unsqueeze → Concat with [-1]
        let shape = shape_of(&node("Shape", vec![]), &[1, 4, 35, 35]).unwrap();
        assert_eq!(got(&shape), (vec![4], vec![1, 4, 35, 35]));
        let g = gather(
            &node("Gather", vec![int_attr("axis", 0)]),
            &shape,
            &ints(&[], &[0]).unwrap(),
        )
        .unwrap();
        assert_eq!(got(&g), (vec![], vec![1]));
        let g = Const { dims: vec![1], ..g };
        let c = concat(
            &node("Concat", vec![int_attr("axis", 0)]),
            &[Some(g), ints(&[1], &[-1])],
        )
        .unwrap();
        assert_eq!(got(&c), (vec![2], vec![1, -1]));
    }

    #[test]
    fn shape_start_and_end_and_negative_gather() {
        let n = node("Shape", vec![int_attr("start", 1), int_attr("end", -1)]);
        assert_eq!(
            got(&shape_of(&n, &[2, 3, 4, 5]).unwrap()),
            (vec![2], vec![3, 4])
        );
        let data = ints(&[2, 3], &[0, 1, 2, 3, 4, 5]).unwrap();
        let g = gather(
            &node("Gather", vec![int_attr("axis", 1)]),
            &data,
            &ints(&[2], &[-1, 0]).unwrap(),
        )
        .unwrap();
        assert_eq!(got(&g), (vec![2, 2], vec![2, 0, 5, 3]));
        assert!(gather(&node("Gather", vec![]), &data, &ints(&[1], &[2]).unwrap()).is_err());
    }

    #[test]
    fn constant_of_shape_mul_and_expand_broadcast() {
        let ones = constant_of_shape(
            &node("ConstantOfShape", vec![]),
            &ints(&[2], &[1, 3]).unwrap(),
        )
        .unwrap();
        assert_eq!(
            (ones.dims.clone(), ones.f32s.to_vec()),
            (vec![1, 3], vec![0.0; 3])
        );
        let k = Const::floats(vec![], vec![0.5]);
        let sum = arithmetic("Add", &ones, &k).unwrap();
        assert_eq!(sum.f32s.to_vec(), vec![0.5; 3]);
        let e = evaluate(
            &node("Expand", vec![]),
            &[
                Some(Const::floats(vec![3, 1], vec![1., 2., 3.])),
                ints(&[2], &[3, 2]),
            ],
        )
        .unwrap();
        assert_eq!(
            (e.dims.clone(), e.f32s.to_vec()),
            (vec![3, 2], vec![1., 1., 2., 2., 3., 3.])
        );
        // Integer arithmetic stays exact and truncates division.
        let d = arithmetic(
            "Div",
            &ints(&[2], &[7, -7]).unwrap(),
            &ints(&[], &[2]).unwrap(),
        )
        .unwrap();
        assert_eq!(got(&d), (vec![2], vec![3, -3]));
        assert!(arithmetic(
            "Div",
            &ints(&[1], &[1]).unwrap(),
            &ints(&[1], &[0]).unwrap()
        )
        .is_err());
    }

    #[test]
    fn slices_with_negative_steps_and_clamped_ends() {
        let data = ints(&[5], &[0, 1, 2, 3, 4]);
        let n = node("Slice", vec![]);
        let mut n1 = n.clone();
        n1.input = vec!["d".into(), "s".into(), "e".into(), "a".into(), "st".into()];
        let s = slice(
            &n1,
            &[
                data.clone(),
                ints(&[1], &[1]),
                ints(&[1], &[i64::MAX]),
                ints(&[1], &[0]),
                ints(&[1], &[2]),
            ],
        )
        .unwrap();
        assert_eq!(got(&s), (vec![2], vec![1, 3]));
        let s = slice(
            &n1,
            &[
                data.clone(),
                ints(&[1], &[-1]),
                ints(&[1], &[i64::MIN]),
                ints(&[1], &[0]),
                ints(&[1], &[-2]),
            ],
        )
        .unwrap();
        assert_eq!(got(&s), (vec![3], vec![4, 2, 0]));
        let grid = ints(&[2, 3], &[0, 1, 2, 3, 4, 5]);
        let s = slice(
            &n1,
            &[
                grid,
                ints(&[1], &[1]),
                ints(&[1], &[3]),
                ints(&[1], &[-1]),
                None,
            ],
        )
        .unwrap();
        assert_eq!(got(&s), (vec![2, 2], vec![1, 2, 4, 5]));
    }

    #[test]
    fn cast_where_range_and_the_size_bound() {
        let x = Const::floats(vec![3], vec![1.7, -1.7, 0.0]);
        let to = |t: pb::tensor_proto::DataType| node("Cast", vec![int_attr("to", t as i64)]);
        assert_eq!(
            got(&cast(&to(pb::tensor_proto::DataType::Int64), &x).unwrap()).1,
            vec![1, -1, 0]
        );
        assert_eq!(
            got(&cast(&to(pb::tensor_proto::DataType::Bool), &x).unwrap()).1,
            vec![1, 1, 0]
        );
        let w = evaluate(
            &node("Where", vec![]),
            &[
                ints(&[3], &[1, 0, 1]),
                ints(&[3], &[1, 2, 3]),
                ints(&[], &[-1]),
            ],
        )
        .unwrap();
        assert_eq!(got(&w).1, vec![1, -1, 3]);
        let r = range(
            &node("Range", vec![]),
            &[ints(&[], &[5]), ints(&[], &[0]), ints(&[], &[-2])],
        )
        .unwrap();
        assert_eq!(got(&r).1, vec![5, 3, 1]);
        let huge = ints(&[2], &[1 << 20, 1 << 20]).unwrap();
        let e = constant_of_shape(&node("ConstantOfShape", vec![]), &huge).unwrap_err();
        assert!(e.0.contains("exceeds"), "{e:?}");
        assert!(folded_len(&[usize::MAX, 2]).is_err());
    }

    #[test]
    fn transposes_of_constants_permute_axes() {
        let x = Const::floats(vec![2, 3], vec![0., 1., 2., 3., 4., 5.]);
        let t = transposed(&x, &[1, 0]);
        assert_eq!(
            (t.dims.clone(), t.f32s.to_vec()),
            (vec![3, 2], vec![0., 3., 1., 4., 2., 5.])
        );
        let x = Const::floats(vec![1, 2, 2, 3], (0..12).map(|v| v as f32).collect());
        let t = transposed(&x, &[0, 3, 1, 2]);
        assert_eq!(t.dims, vec![1, 3, 2, 2]);
        assert_eq!(t.f32s[..4], [0., 3., 6., 9.]);
        assert!(permutation(&[0, 0, 1], 3).is_err() && permutation(&[0, 1], 3).is_err());
        assert_eq!(permutation(&[0, -1, 1], 3).unwrap(), vec![0, 2, 1]);
    }

    #[test]
    fn only_shape_reads_are_not_value_uses() {
        let n = |op: &str, i: &[&str], o: &str| pb::NodeProto {
            op_type: op.into(),
            input: i.iter().map(|s| s.to_string()).collect(),
            output: vec![o.into()],
            ..pb::NodeProto::default()
        };
        let nodes = [
            n("Tanh", &["x"], "mu"),
            n("Add", &["zeros", "mu"], "sum"),
            n("Shape", &["sum"], "shape"),
            n("Expand", &["mu", "shape"], "out"),
        ];
        let needed = needed_by_value(&nodes, "out");
        assert!(needed.contains("mu") && needed.contains("shape") && needed.contains("x"));
        assert!(!needed.contains("sum") && !needed.contains("zeros"));
    }
}
