//! Value parsers for counts given on the command line: a whole number within a stated range,
//! so a value no one means (u64::MAX updates, a batch of 10¹⁸) is refused with the range
//! before anything is allocated or started.

/// A clap value parser for a whole number from `min` to `max`; its error names the range.
pub fn count(
    min: usize,
    max: usize,
) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    move |s: &str| match s.trim().parse::<usize>() {
        Ok(n) if (min..=max).contains(&n) => Ok(n),
        _ => Err(format!("`{s}` is not a whole number from {min} to {max}")),
    }
}

/// The most libtorch threads a flag accepts (0 is libtorch's default).
pub const MAX_THREADS: usize = 1024;

/// `--threads`: 0 (libtorch's default) to [`MAX_THREADS`].
pub fn threads() -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    count(0, MAX_THREADS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_outside_the_range_are_refused_naming_it() {
        let batch = count(1, 65_536);
        assert_eq!(batch("256"), Ok(256));
        for bad in [
            "0",
            "65537",
            "18446744073709551615",
            "-1",
            "NaN",
            "1e300",
            "2.5",
        ] {
            let e = batch(bad).unwrap_err();
            assert!(e.contains("from 1 to 65536"), "{bad}: {e}");
        }
        assert_eq!(threads()("0"), Ok(0));
        assert!(threads()("1025").is_err());
    }
}
