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

/// `src` mapped element by element into a new vector, or [`Error::TooLarge`] naming `what` when
/// `src.len()` elements of `T` cannot be allocated: the fallible form of
/// `src.iter().map(f).collect()` (which aborts on failure).
pub fn mapped<S, T>(src: &[S], what: &str, f: impl FnMut(&S) -> T) -> Result<Vec<T>> {
    let mut v: Vec<T> = Vec::new();
    v.try_reserve_exact(src.len())
        .map_err(|_| too_large::<T>(src.len(), what))?;
    // The capacity is reserved, so extending from an exact-size iterator never reallocates.
    v.extend(src.iter().map(f));
    Ok(v)
}

/// Reserves room for `additional` more elements in `v`, or [`Error::TooLarge`] naming `what`:
/// the fallible form of `Vec::reserve` for a vector about to grow by a known amount.
pub fn reserve<T>(v: &mut Vec<T>, additional: usize, what: &str) -> Result<()> {
    v.try_reserve(additional)
        .map_err(|_| too_large::<T>(v.len().saturating_add(additional), what))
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
        assert_eq!(
            mapped(&[1u8, 2, 3], "test", |&x| 2 * x as u32).unwrap(),
            vec![2, 4, 6]
        );
        let mut v = vec![1u8];
        reserve(&mut v, 10, "test").unwrap();
        assert!(v.capacity() >= 11 && v == [1]);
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
        let mut v = vec![0u32; 4];
        assert!(matches!(
            reserve(&mut v, usize::MAX / 8, "huge"),
            Err(Error::TooLarge(_))
        ));
        assert!(matches!(
            bytes_for(usize::MAX, 2, "huge"),
            Err(Error::TooLarge(_))
        ));
    }
}
