//! Fallible allocation: a kernel asks for its memory here, and an allocation the system cannot
//! satisfy becomes [`Error::TooLarge`] instead of aborting the process (Rust's `vec!` and
//! `Vec::with_capacity` abort on failure).

use crate::error::{Error, Result};

/// A vector of `n` copies of `value`, or [`Error::TooLarge`] naming `what` when `n` elements
/// cannot be allocated (their size overflows `usize`, or the allocator refuses).
pub fn filled<T: Clone>(n: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v: Vec<T> = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| too_large::<T>(n, what))?;
    v.resize(n, value);
    Ok(v)
}

/// Checks that `bytes` could be allocated now, by reserving and freeing them (pages that are
/// never written cost nothing): the guard before a kernel whose own allocations are infallible.
pub fn probe(bytes: usize, what: &str) -> Result<()> {
    let mut v: Vec<u8> = Vec::new();
    v.try_reserve_exact(bytes)
        .map_err(|_| too_large::<u8>(bytes, what))
}

/// The bytes of `n` elements of `T` times `per_element`, or [`Error::TooLarge`] when the product
/// overflows `usize`.
pub fn bytes_for(n: usize, per_element: usize, what: &str) -> Result<usize> {
    n.checked_mul(per_element)
        .ok_or_else(|| Error::TooLarge(format!("{what}: {n} elements overflow the address space")))
}

fn too_large<T>(n: usize, what: &str) -> Error {
    let bytes = (n as f64) * (std::mem::size_of::<T>() as f64);
    Error::TooLarge(format!(
        "{what} needs {:.1} GiB ({n} elements), more than can be allocated",
        bytes / (1u64 << 30) as f64
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_allocations_succeed_and_hold_the_value() {
        assert_eq!(filled(3, 7u8, "test").unwrap(), vec![7, 7, 7]);
        assert!(probe(1024, "test").is_ok());
    }

    #[test]
    fn impossible_allocations_are_errors_not_aborts() {
        // usize::MAX / 2 bytes exceeds every address space; the allocator must refuse.
        assert!(matches!(
            filled(usize::MAX / 16, 0u64, "huge"),
            Err(Error::TooLarge(_))
        ));
        assert!(matches!(
            probe(usize::MAX / 2, "huge"),
            Err(Error::TooLarge(_))
        ));
        assert!(matches!(
            bytes_for(usize::MAX, 2, "huge"),
            Err(Error::TooLarge(_))
        ));
    }
}
