//! Byte-level mutations, driven by a seeded generator so every mutant can be made again.

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// Integers a parser is most likely to mishandle as a length, count or index.
const INTERESTING_U64: [u64; 14] = [
    0,
    1,
    2,
    0x7f,
    0x80,
    0xff,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    1 << 40,
    1_000_000_000_000,
    i64::MAX as u64,
    u64::MAX,
];

/// A seeded source of mutations.
pub struct Mutator {
    rng: SmallRng,
}

impl Mutator {
    /// A mutator whose choices follow from `seed` alone.
    pub fn new(seed: u64) -> Self {
        Mutator {
            rng: SmallRng::seed_from_u64(seed),
        }
    }

    /// A number in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            self.rng.gen_range(0..n)
        }
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.rng.gen_bool(p.clamp(0.0, 1.0))
    }

    /// One of `items` (panics on an empty slice: a bug in the test, not an input).
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }

    /// A random 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.rng.gen()
    }

    /// An integer a parser may mishandle (0, 1, powers of two near type limits, 10¹², …),
    /// sometimes negated or off by one.
    pub fn interesting_int(&mut self) -> i64 {
        let v = *self.pick(&INTERESTING_U64) as i64;
        match self.below(4) {
            0 => v.wrapping_neg(),
            1 => v.wrapping_add(1),
            2 => v.wrapping_sub(1),
            _ => v,
        }
    }

    /// A float a numeric parser may mishandle (NaN, ±inf, huge, tiny, negative zero).
    pub fn interesting_f64(&mut self) -> f64 {
        *self.pick(&[
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            -f64::MAX,
            f64::MIN_POSITIVE,
            1e-300,
            -0.0,
            0.0,
            -1.0,
            1e12,
            65536.0,
        ])
    }

    /// A JSON document with one value changed: a number to an interesting integer or float
    /// (as a huge or negative count, a NaN-like string), a string emptied or lengthened, an
    /// array emptied, grown or given a wrong-typed element, a field removed. `None` when
    /// `json` does not parse.
    pub fn mutate_json(&mut self, json: &[u8]) -> Option<Vec<u8>> {
        let mut v: serde_json::Value = serde_json::from_slice(json).ok()?;
        let mut leaves = 0usize;
        count_values(&v, &mut leaves);
        let target = self.below(leaves);
        let mut seen = 0usize;
        self.change_nth(&mut v, target, &mut seen);
        serde_json::to_vec(&v).ok()
    }

    fn change_nth(&mut self, v: &mut serde_json::Value, target: usize, seen: &mut usize) -> bool {
        use serde_json::Value;
        if *seen == target {
            *v = match v {
                Value::Number(_) | Value::Bool(_) | Value::Null => match self.below(4) {
                    0 => Value::from(self.interesting_int()),
                    1 => Value::from(self.next_u64()),
                    2 => serde_json::Number::from_f64(self.interesting_f64())
                        .map_or(Value::Null, Value::Number),
                    _ => Value::String("NaN".into()),
                },
                Value::String(s) => match self.below(3) {
                    0 => Value::String(String::new()),
                    1 => Value::String(s.repeat(1 + self.below(50))),
                    _ => Value::from(self.interesting_int()),
                },
                Value::Array(a) => {
                    let mut a = std::mem::take(a);
                    match self.below(4) {
                        0 => a.clear(),
                        1 if !a.is_empty() => {
                            let x = a[self.below(a.len())].clone();
                            for _ in 0..1 + self.below(8) {
                                a.push(x.clone());
                            }
                        }
                        2 if !a.is_empty() => {
                            a.remove(self.below(a.len()));
                        }
                        _ => a.push(Value::from(self.interesting_int())),
                    }
                    Value::Array(a)
                }
                Value::Object(o) => {
                    let mut o = std::mem::take(o);
                    if !o.is_empty() {
                        let keys: Vec<String> = o.keys().cloned().collect();
                        o.remove(&keys[self.below(keys.len())]);
                    }
                    Value::Object(o)
                }
            };
            return true;
        }
        *seen += 1;
        match v {
            serde_json::Value::Array(a) => a.iter_mut().any(|x| self.change_nth(x, target, seen)),
            serde_json::Value::Object(o) => {
                o.values_mut().any(|x| self.change_nth(x, target, seen))
            }
            _ => false,
        }
    }

    /// `input` with 1–4 byte-level mutations stacked; `others` are spliced from.
    pub fn mutate_bytes(&mut self, input: &[u8], others: &[Vec<u8>]) -> Vec<u8> {
        let mut out = input.to_vec();
        for _ in 0..1 + self.below(4) {
            self.one_mutation(&mut out, others);
        }
        out
    }

    fn one_mutation(&mut self, b: &mut Vec<u8>, others: &[Vec<u8>]) {
        let len = b.len();
        match self.below(9) {
            // Truncate: the commonest real damage (a kill mid-write, a partial download).
            0 => b.truncate(self.below(len + 1)),
            1 => {
                for _ in 0..1 + self.below(8) {
                    if len > 0 {
                        let i = self.below(len);
                        b[i] ^= 1 << self.below(8);
                    }
                }
            }
            2 => {
                if len > 0 {
                    let i = self.below(len);
                    b[i] = *self.pick(&[0u8, 0xff, 0x7f, 0x80, 1, b'0', b'-', b'9']);
                }
            }
            // An interesting integer over 1, 2, 4 or 8 bytes, either endianness.
            3 => {
                let width = *self.pick(&[1usize, 2, 4, 8]);
                if len >= width {
                    let at = self.below(len - width + 1);
                    let v = self.interesting_int().to_le_bytes();
                    let bytes = if self.chance(0.5) {
                        v[..width].to_vec()
                    } else {
                        v[..width].iter().rev().copied().collect()
                    };
                    b[at..at + width].copy_from_slice(&bytes);
                }
            }
            4 => {
                if len > 0 {
                    let at = self.below(len);
                    let n = 1 + self.below((len - at).min(64));
                    b.drain(at..at + n);
                }
            }
            5 => {
                if len > 0 {
                    let at = self.below(len);
                    let n = 1 + self.below((len - at).min(256));
                    let chunk = b[at..at + n].to_vec();
                    let to = self.below(len + 1);
                    b.splice(to..to, chunk);
                }
            }
            6 => {
                let n = 1 + self.below(32);
                let to = self.below(len + 1);
                let bytes: Vec<u8> = (0..n).map(|_| self.rng.gen()).collect();
                b.splice(to..to, bytes);
            }
            // Splice: the head of this input, the tail of another.
            7 => {
                if !others.is_empty() {
                    let other = self.pick(others);
                    let cut = self.below(len + 1);
                    let from = self.below(other.len() + 1);
                    b.truncate(cut);
                    b.extend_from_slice(&other[from..]);
                }
            }
            // Grow: bytes appended after the end.
            _ => {
                let n = 1 + self.below(64);
                for _ in 0..n {
                    b.push(self.rng.gen());
                }
            }
        }
    }
}

/// Values in a JSON tree, containers included.
fn count_values(v: &serde_json::Value, n: &mut usize) {
    *n += 1;
    match v {
        serde_json::Value::Array(a) => a.iter().for_each(|x| count_values(x, n)),
        serde_json::Value::Object(o) => o.values().for_each(|x| count_values(x, n)),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_makes_the_same_mutants() {
        let input: Vec<u8> = (0..200u8).collect();
        let a: Vec<Vec<u8>> = {
            let mut m = Mutator::new(7);
            (0..50).map(|_| m.mutate_bytes(&input, &[])).collect()
        };
        let mut m = Mutator::new(7);
        let b: Vec<Vec<u8>> = (0..50).map(|_| m.mutate_bytes(&input, &[])).collect();
        assert_eq!(a, b);
        assert!(
            a.iter().any(|x| x != &input),
            "mutants differ from the input"
        );
        assert!(a.iter().any(|x| x.len() < input.len()));
        assert!(a.iter().any(|x| x.len() > input.len()));
    }

    #[test]
    fn json_mutants_parse_and_differ() {
        let json = br#"{"layout":{"Pixels":{"stack":3,"height":84}},"steps":500,"run":"a/b"}"#;
        let mut m = Mutator::new(3);
        let mut changed = 0;
        for _ in 0..200 {
            let out = m.mutate_json(json).expect("valid JSON in, JSON out");
            serde_json::from_slice::<serde_json::Value>(&out).expect("parses");
            let same = serde_json::from_slice::<serde_json::Value>(&out).unwrap()
                == serde_json::from_slice::<serde_json::Value>(json).unwrap();
            changed += usize::from(!same);
        }
        assert!(changed > 150, "{changed} of 200 changed");
        assert!(m.mutate_json(b"{not json").is_none());
    }

    #[test]
    fn empty_inputs_are_mutated_without_panicking() {
        let mut m = Mutator::new(1);
        for _ in 0..1000 {
            let _ = m.mutate_bytes(&[], &[vec![1, 2, 3]]);
        }
    }
}
