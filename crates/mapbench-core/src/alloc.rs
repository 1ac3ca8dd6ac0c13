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

/// Element types whose all-zero bit pattern is a valid value (`0`, `0.0`, `false`), which
/// [`zeroed`] may hand out without writing them.
///
/// # Safety
///
/// Implement only for types for which every byte zero is a valid value.
pub unsafe trait Zeroable: Copy {}
// SAFETY: all-zero bytes are 0 for the integers, +0.0 for the floats and false for bool.
unsafe impl Zeroable for u8 {}
unsafe impl Zeroable for u32 {}
unsafe impl Zeroable for u64 {}
unsafe impl Zeroable for i64 {}
unsafe impl Zeroable for f32 {}
unsafe impl Zeroable for f64 {}
unsafe impl Zeroable for bool {}

/// A vector of `n` zeros in zeroed memory (the allocator maps zero pages, which cost nothing
/// until written, as `vec![0; n]` does), or [`Error::TooLarge`] naming `what`: the fallible
/// form of `vec![0; n]`, for a buffer of which a kernel may touch only a part.
pub fn zeroed<T: Zeroable>(n: usize, what: &str) -> Result<Vec<T>> {
    if n == 0 || std::mem::size_of::<T>() == 0 {
        return filled(n, unsafe_zero::<T>(), what);
    }
    let layout = std::alloc::Layout::array::<T>(n).map_err(|_| too_large::<T>(n, what))?;
    // SAFETY: the layout has a non-zero size (n > 0 and T is not zero-sized).
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) } as *mut T;
    if ptr.is_null() {
        return Err(too_large::<T>(n, what));
    }
    // SAFETY: `ptr` comes from the global allocator (the one `Vec` uses) with the layout of `n`
    // elements of `T`, so capacity `n` matches it; its `n` elements are all-zero bytes, a valid
    // `T` (`Zeroable`).
    Ok(unsafe { Vec::from_raw_parts(ptr, n, n) })
}

fn unsafe_zero<T: Zeroable>() -> T {
    // SAFETY: `T: Zeroable` promises that all-zero bytes are a valid `T`.
    unsafe { std::mem::zeroed() }
}

/// Reserves room for `additional` more elements in `v`, or [`Error::TooLarge`] naming `what`:
/// the fallible form of `Vec::reserve` for a vector about to grow by a known amount.
pub fn reserve<T>(v: &mut Vec<T>, additional: usize, what: &str) -> Result<()> {
    v.try_reserve(additional)
        .map_err(|_| too_large::<T>(v.len().saturating_add(additional), what))
}

/// Appends `x` to `v`, growing it geometrically as `Vec::push` does, or [`Error::TooLarge`]
/// naming `what` when it cannot grow: the fallible form of `push` for a vector that may grow to
/// the size of a grid.
#[inline]
pub fn push<T>(v: &mut Vec<T>, x: T, what: &str) -> Result<()> {
    if v.len() == v.capacity() {
        // try_reserve(1) grows to at least twice the capacity, as push would.
        reserve(v, 1, what)?;
    }
    v.push(x);
    Ok(())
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
        assert_eq!(zeroed::<u64>(3, "test").unwrap(), vec![0, 0, 0]);
        assert_eq!(zeroed::<bool>(2, "test").unwrap(), vec![false, false]);
        assert!(zeroed::<f64>(0, "test").unwrap().is_empty());
        let mut v = vec![1u8];
        reserve(&mut v, 10, "test").unwrap();
        assert!(v.capacity() >= 11 && v == [1]);
        let mut w = Vec::new();
        for i in 0..100u32 {
            push(&mut w, i, "test").unwrap();
        }
        assert_eq!(w, (0..100).collect::<Vec<u32>>());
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
            zeroed::<u64>(usize::MAX / 16, "huge"),
            Err(Error::TooLarge(_))
        ));
        assert!(matches!(
            zeroed::<u64>(usize::MAX, "huge"),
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
