//! The largest tensors a model may make the runtime allocate, checked before allocating.
//!
//! A model file states its shapes, and a few bytes can declare `f32[1, 4000000000000]`: left
//! unchecked, the first allocation of that size aborts the process (Rust's allocator does not
//! return an error), and a runtime embedded in a control process takes its host down with it.
//! So every size that comes from a file is computed with checked arithmetic and compared with
//! these limits first; a model over them is refused with an error naming the tensor.

/// Elements in the observations of one call: 16 Mi (64 MiB as f32; a stack of five
/// 3×1024×1024 frames is 15.7 M).
pub const MAX_OBSERVATION_ELEMENTS: usize = 1 << 24;

/// Elements in any one tensor the graph computes: 64 Mi (256 MiB as f32).
pub const MAX_TENSOR_ELEMENTS: usize = 1 << 26;

/// Elements in all the native program's buffers together: 256 Mi (1 GiB as f32).
pub const MAX_PROGRAM_ELEMENTS: usize = 1 << 28;

/// The product of `dims`, or `None` when it overflows `usize`.
pub fn checked_numel(dims: &[usize]) -> Option<usize> {
    dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_that_overflow_are_none() {
        assert_eq!(checked_numel(&[1, 9, 84, 84]), Some(63_504));
        assert_eq!(checked_numel(&[]), Some(1));
        assert_eq!(checked_numel(&[usize::MAX, 2]), None);
        assert_eq!(checked_numel(&[1 << 40, 1 << 40]), None);
    }
}
