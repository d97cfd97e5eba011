//! Observations: named entries in dm_control's dict order, stored flat.

/// One named entry of an observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsEntry {
    /// dm_control's key, e.g. "position".
    pub name: &'static str,
    /// Its shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Where its values start in the flat observation.
    pub offset: usize,
    /// How many values it has.
    pub len: usize,
}

/// The layout of a task's observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsSpec {
    /// Entries in dict order.
    pub entries: Vec<ObsEntry>,
    /// Total number of values (the flattened length).
    pub len: usize,
}

impl ObsSpec {
    /// A spec from `(name, shape)` pairs in dict order.
    pub fn new(entries: &[(&'static str, &[usize])]) -> ObsSpec {
        let mut offset = 0;
        let entries = entries
            .iter()
            .map(|(name, shape)| {
                let len = shape.iter().product::<usize>();
                let e = ObsEntry {
                    name,
                    shape: shape.to_vec(),
                    offset,
                    len,
                };
                offset += len;
                e
            })
            .collect();
        ObsSpec {
            entries,
            len: offset,
        }
    }

    /// The entry named `name`.
    pub fn entry(&self, name: &str) -> Option<&ObsEntry> {
        self.entries.iter().find(|e| e.name == name)
    }

    /// The values of entry `name` within a flat observation.
    pub fn slice<'a>(&self, flat: &'a [f64], name: &str) -> Option<&'a [f64]> {
        self.entry(name)
            .and_then(|e| flat.get(e.offset..e.offset + e.len))
    }
}

/// Sequential writer a task uses to fill its observation, entry after entry in dict
/// order. Writes past the end are counted, not performed, and reported by the env.
pub struct ObsWriter<'a> {
    buf: &'a mut [f64],
    pos: usize,
}

impl<'a> ObsWriter<'a> {
    /// A writer over `buf`.
    pub fn new(buf: &'a mut [f64]) -> ObsWriter<'a> {
        ObsWriter { buf, pos: 0 }
    }

    /// Appends one value.
    pub fn put(&mut self, x: f64) {
        if let Some(slot) = self.buf.get_mut(self.pos) {
            *slot = x;
        }
        self.pos += 1;
    }

    /// Appends values.
    pub fn put_all(&mut self, xs: &[f64]) {
        for &x in xs {
            self.put(x);
        }
    }

    /// How many values were written (or attempted).
    pub fn written(&self) -> usize {
        self.pos
    }
}
