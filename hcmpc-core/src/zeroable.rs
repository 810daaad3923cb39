//! The one unsafe marker trait of the crate, and (with the `alloc` feature, for std users)
//! the zeroed heap allocation it permits.
//!
//! The networks and workspaces are large fixed-size values (a `Rollouts<1024, 16>` is
//! 400 KiB): firmware places them in `.bss` (all zero), a desktop program on the heap without
//! building them on the stack first.

/// Marker: the all-zero bit pattern is a valid value of this type (plain `f32`/integer
/// arrays and field-less enums whose discriminant 0 exists). Lets a std caller allocate a
/// large network or workspace directly on the heap, and firmware place it in `.bss`.
///
/// # Safety
/// Implement only for types whose every field is itself `Zeroable`.
pub unsafe trait Zeroable {}

// SAFETY: plain numbers; `false` is 0.
unsafe impl Zeroable for f32 {}
// SAFETY: as above.
unsafe impl Zeroable for bool {}
// SAFETY: as above.
unsafe impl Zeroable for u16 {}
// SAFETY: an array of zeroable values is zeroable.
unsafe impl<T: Zeroable, const N: usize> Zeroable for [T; N] {}

/// A `T` of all-zero bytes, allocated on the heap directly (never built on the stack).
#[cfg(feature = "alloc")]
pub fn boxed<T: Zeroable>() -> alloc::boxed::Box<T> {
    let mut b = alloc::boxed::Box::<T>::new_uninit();
    // SAFETY: T: Zeroable says the all-zero bit pattern is a valid T.
    unsafe {
        core::ptr::write_bytes(b.as_mut_ptr(), 0, 1);
        b.assume_init()
    }
}
