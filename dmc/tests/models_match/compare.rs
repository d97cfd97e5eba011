//! Field-by-field comparison of two compiled models: sizes, every `mjModel` array,
//! `mjOption`, `mjVisual` and `mjStatistic`.

use std::ffi::c_char;
use std::os::raw::c_int;

use mujoco::sys;

use super::fields;

/// The largest relative difference accepted for any value.
pub const TOLERANCE: f64 = 1e-9;

/// A typed pointer to the first element of a model array.
pub enum Values {
    F64(*const f64),
    F32(*const f32),
    I32(*const i32),
    U8(*const u8),
    Char(*const c_char),
}

/// One model array: numbers widened to f64 (lossless for every MuJoCo type), bytes
/// (`mjtByte` and `char` arrays, e.g. texture pixels and names) kept as bytes.
pub struct Array {
    pub name: &'static str,
    pub values: Vec<f64>,
    pub bytes: Vec<u8>,
    /// `names` and `text_data`: NUL-separated strings, shown as text in a failure.
    pub is_text: bool,
}

impl Array {
    /// Reads `rows × cols` values.
    ///
    /// # Safety
    /// `values` must point to at least `rows × cols` initialised elements (or `rows × cols`
    /// must be 0).
    pub unsafe fn read(name: &'static str, values: Values, rows: c_int, cols: usize) -> Array {
        let n = usize::try_from(rows).unwrap_or(0) * cols;
        let mut array = Array {
            name,
            values: Vec::new(),
            bytes: Vec::new(),
            is_text: matches!(values, Values::Char(_)),
        };
        if n == 0 {
            return array;
        }
        // SAFETY: the caller guarantees n readable elements behind each pointer.
        unsafe {
            match values {
                Values::F64(p) => array.values = std::slice::from_raw_parts(p, n).to_vec(),
                Values::F32(p) => {
                    array.values = std::slice::from_raw_parts(p, n)
                        .iter()
                        .map(|&v| f64::from(v))
                        .collect()
                }
                Values::I32(p) => {
                    array.values = std::slice::from_raw_parts(p, n)
                        .iter()
                        .map(|&v| f64::from(v))
                        .collect()
                }
                Values::U8(p) => array.bytes = std::slice::from_raw_parts(p, n).to_vec(),
                Values::Char(p) => {
                    array.bytes = std::slice::from_raw_parts(p.cast::<u8>(), n).to_vec()
                }
            }
        }
        array
    }
}

/// The outcome of comparing one model with its reference.
#[derive(Default)]
pub struct Report {
    /// Arrays (and option/visual/statistic groups) compared.
    pub arrays: usize,
    /// Individual values compared.
    pub values: usize,
    /// Arrays whose values were all bit-identical.
    pub identical_arrays: usize,
    /// Arrays that differ in any bit (within the tolerance or not; e.g. 0.0 vs -0.0).
    pub inexact: Vec<String>,
    /// The largest relative difference, with where it was.
    pub max_rel: f64,
    pub worst: Option<String>,
    /// Everything outside the tolerance, described.
    pub failures: Vec<String>,
}

impl Report {
    fn compare_values(&mut self, name: &str, ours: &[f64], theirs: &[f64]) {
        self.arrays += 1;
        if ours.len() != theirs.len() {
            self.failures
                .push(format!("{name}: length {} vs {}", ours.len(), theirs.len()));
            return;
        }
        self.values += ours.len();
        let mut identical = true;
        let mut shown = 0;
        for (i, (&a, &b)) in ours.iter().zip(theirs).enumerate() {
            if a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()) {
                continue;
            }
            identical = false;
            let rel = relative_difference(a, b);
            if rel > self.max_rel {
                self.max_rel = rel;
                self.worst = Some(format!("{name}[{i}]: {a:e} vs {b:e}"));
            }
            if rel > TOLERANCE && shown < 5 {
                shown += 1;
                self.failures.push(format!(
                    "{name}[{i}]: ours {a:e}, dm_control {b:e} (rel {rel:.2e})"
                ));
            }
        }
        if identical {
            self.identical_arrays += 1;
        } else {
            self.inexact.push(name.to_string());
        }
    }

    fn compare_text(&mut self, name: &str, ours: &[u8], theirs: &[u8]) {
        self.arrays += 1;
        self.values += ours.len().max(theirs.len());
        if ours == theirs {
            self.identical_arrays += 1;
            return;
        }
        let (a, b) = (split_text(ours), split_text(theirs));
        let first = a
            .iter()
            .zip(&b)
            .position(|(x, y)| x != y)
            .unwrap_or(a.len().min(b.len()));
        self.failures.push(format!(
            "{name}: differs from entry {first}: ours {:?}, dm_control {:?}",
            &a[first..a.len().min(first + 4)],
            &b[first..b.len().min(first + 4)]
        ));
        self.max_rel = f64::INFINITY;
        self.worst = Some(format!("{name} (text)"));
        self.inexact.push(name.to_string());
    }
}

/// `|a − b| / max(|a|, |b|)`: 0 for equal values, ∞ when one is NaN and the other not.
fn relative_difference(a: f64, b: f64) -> f64 {
    if a == b {
        return 0.0;
    }
    if a.is_nan() || b.is_nan() {
        return f64::INFINITY;
    }
    (a - b).abs() / a.abs().max(b.abs())
}

fn split_text(bytes: &[u8]) -> Vec<String> {
    bytes
        .split(|&b| b == 0)
        .map(|s| String::from_utf8_lossy(s).into_owned())
        .collect()
}

/// Compares everything MuJoCo compiled into `ours` with `theirs`.
pub fn compare_models(ours: &sys::mjModel, theirs: &sys::mjModel) -> Report {
    let mut report = Report::default();

    let (sa, sb) = (fields::sizes(ours), fields::sizes(theirs));
    let size_failures: Vec<String> = sa
        .iter()
        .zip(&sb)
        .filter(|((_, a), (_, b))| a != b)
        .map(|((name, a), (_, b))| format!("size {name}: {a} vs {b}"))
        .collect();
    report.arrays += 1;
    report.values += sa.len();
    if size_failures.is_empty() {
        report.identical_arrays += 1;
    } else {
        report.max_rel = f64::INFINITY;
        report.worst = Some("sizes".into());
        report.inexact.push("sizes".into());
    }
    report.failures.extend(size_failures);

    for (a, b) in fields::arrays(ours).iter().zip(&fields::arrays(theirs)) {
        if a.is_text {
            report.compare_text(a.name, &a.bytes, &b.bytes);
        } else if a.bytes == b.bytes {
            // Byte arrays (texture pixels, flags) that match need no widening; numeric arrays
            // have no bytes and fall through.
            report.compare_values(a.name, &a.values, &b.values);
            report.values += a.bytes.len();
        } else {
            let widen = |v: &[u8]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
            report.compare_values(a.name, &widen(&a.bytes), &widen(&b.bytes));
        }
    }

    let (oa, ob) = (option_values(&ours.opt), option_values(&theirs.opt));
    for ((name, a), (_, b)) in oa.iter().zip(&ob) {
        report.compare_values(name, a, b);
    }
    report.compare_values(
        "stat",
        &statistic_values(&ours.stat),
        &statistic_values(&theirs.stat),
    );
    compare_visual(&mut report, &ours.vis, &theirs.vis);
    report
}

fn option_values(o: &sys::mjOption) -> Vec<(&'static str, Vec<f64>)> {
    let int = |v: c_int| vec![f64::from(v)];
    vec![
        ("opt.timestep", vec![o.timestep]),
        ("opt.apirate", vec![o.apirate]),
        ("opt.impratio", vec![o.impratio]),
        ("opt.tolerance", vec![o.tolerance]),
        ("opt.noslip_tolerance", vec![o.noslip_tolerance]),
        ("opt.mpr_tolerance", vec![o.mpr_tolerance]),
        ("opt.density", vec![o.density]),
        ("opt.viscosity", vec![o.viscosity]),
        ("opt.o_margin", vec![o.o_margin]),
        ("opt.integrator", int(o.integrator)),
        ("opt.collision", int(o.collision)),
        ("opt.cone", int(o.cone)),
        ("opt.jacobian", int(o.jacobian)),
        ("opt.solver", int(o.solver)),
        ("opt.iterations", int(o.iterations)),
        ("opt.noslip_iterations", int(o.noslip_iterations)),
        ("opt.mpr_iterations", int(o.mpr_iterations)),
        ("opt.disableflags", int(o.disableflags)),
        ("opt.enableflags", int(o.enableflags)),
        ("opt.gravity", o.gravity.to_vec()),
        ("opt.wind", o.wind.to_vec()),
        ("opt.magnetic", o.magnetic.to_vec()),
        ("opt.o_solref", o.o_solref.to_vec()),
        ("opt.o_solimp", o.o_solimp.to_vec()),
    ]
}

fn statistic_values(s: &sys::mjStatistic) -> Vec<f64> {
    let mut v = vec![s.meaninertia, s.meanmass, s.meansize, s.extent];
    v.extend_from_slice(&s.center);
    v
}

/// `mjVisual` holds only 4-byte floats and ints (no padding), so it is compared word by
/// word, bit for bit, and a difference is reported by group and word index.
fn compare_visual(report: &mut Report, ours: &sys::mjVisual, theirs: &sys::mjVisual) {
    const GROUPS: [(&str, usize); 6] = [
        ("global", 8),
        ("quality", 5),
        ("headlight", 10),
        ("map", 13),
        ("scale", 16),
        ("rgba", 88),
    ];
    let words = std::mem::size_of::<sys::mjVisual>() / 4;
    let total: usize = GROUPS.iter().map(|g| g.1).sum();
    assert_eq!(words, total, "mjVisual layout changed: update GROUPS");
    // SAFETY: mjVisual is repr(C) plain data of `words` 4-byte fields.
    let as_words = |v: &sys::mjVisual| unsafe {
        std::slice::from_raw_parts(v as *const sys::mjVisual as *const u32, words).to_vec()
    };
    let (a, b) = (as_words(ours), as_words(theirs));
    report.arrays += 1;
    report.values += words;
    let mut offset = 0;
    let mut identical = true;
    for (group, len) in GROUPS {
        for i in 0..len {
            let (x, y) = (a[offset + i], b[offset + i]);
            if x != y {
                identical = false;
                report.failures.push(format!(
                    "vis.{group} word {i}: ours {} / {x}, dm_control {} / {y} (as f32 / u32)",
                    f32::from_bits(x),
                    f32::from_bits(y)
                ));
                report.max_rel = f64::INFINITY;
                report.worst = Some(format!("vis.{group} word {i}"));
            }
        }
        offset += len;
    }
    if identical {
        report.identical_arrays += 1;
    } else {
        report.inexact.push("vis".into());
    }
}
