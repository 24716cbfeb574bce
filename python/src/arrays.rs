//! Copies between numpy arrays and Rust slices without numpy's borrow registry.
//!
//! rust-numpy's safe views (`readonly`, `readwrite`) register every borrow in a shared hash
//! map, which allocates an entry per array per borrow — a dozen heap allocations per control
//! cycle. The copies here check what that registry would (a contiguous 1-D float64 array,
//! writeable for output, two outputs that do not overlap) and then copy directly: the one
//! place this crate uses `unsafe`.
//!
//! # Safety argument
//! Every function holds the GIL (`Bound`) for the whole access and runs no Python code while a
//! slice lives, so no Python thread can write to, resize or free the array's data meanwhile.
//! The slices do not escape the functions. A Rust extension that holds a numpy borrow across a
//! call back into Python could in principle write the same memory; rust-numpy's registry
//! would refuse that case and this module does not see it, which is the price of zero
//! allocations.

#![allow(unsafe_code)]

use numpy::npyffi::{_PyArray_GET_ITEM_DATA, NPY_ARRAY_WRITEABLE};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// `f` of the numbers of a contiguous 1-D float64 array; `None` for anything else.
pub(crate) fn read<R>(obj: &Bound<'_, PyAny>, f: impl FnOnce(&[f64]) -> R) -> Option<R> {
    let array = obj.cast::<PyArray1<f64>>().ok()?;
    // SAFETY: see the module's safety argument; `as_slice` checks contiguity.
    let slice = unsafe { array.as_slice() }.ok()?;
    Some(f(slice))
}

/// Why an output array was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum OutputError {
    /// Not writeable, not contiguous, or not of the expected length.
    Unusable { first: bool },
    /// The two outputs share memory.
    Overlap,
}

/// `f` of two writeable, contiguous, non-overlapping float64 arrays of length `n` each.
pub(crate) fn write_pair<R>(
    a: &Bound<'_, PyArray1<f64>>,
    b: &Bound<'_, PyArray1<f64>>,
    n: usize,
    f: impl FnOnce(&mut [f64], &mut [f64]) -> R,
) -> Result<R, OutputError> {
    let usable = |x: &Bound<'_, PyArray1<f64>>| {
        // SAFETY: reading the flags of a live array object while holding the GIL.
        let writeable = unsafe { (*_PyArray_GET_ITEM_DATA(x.as_array_ptr())).flags } & NPY_ARRAY_WRITEABLE != 0;
        writeable && x.is_contiguous() && x.len() == n
    };
    if !usable(a) {
        return Err(OutputError::Unusable { first: true });
    }
    if !usable(b) {
        return Err(OutputError::Unusable { first: false });
    }
    let (pa, pb) = (a.data() as usize, b.data() as usize);
    let bytes = n * size_of::<f64>();
    if n > 0 && pa < pb + bytes && pb < pa + bytes {
        return Err(OutputError::Overlap);
    }
    // SAFETY: see the module's safety argument; both arrays are writeable and contiguous with
    // `n` elements, and their memory does not overlap, so the two `&mut` do not alias.
    let (sa, sb) = unsafe { (a.as_slice_mut(), b.as_slice_mut()) };
    match (sa, sb) {
        (Ok(sa), Ok(sb)) => Ok(f(sa, sb)),
        (Err(_), _) => Err(OutputError::Unusable { first: true }),
        (_, Err(_)) => Err(OutputError::Unusable { first: false }),
    }
}
