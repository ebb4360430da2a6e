//! Building the controller where it lives (`new_in`): a firmware keeps it in a static, the C API
//! in caller memory. `new` returns its value, which passes through the stack on its way there
//! (the upper solver's workspace is tens of KiB at the default capacities); `new_in` writes each
//! field in place, the large arrays element by element, and gives back the initialized slot.
//! The unsafe code of evsc-core is here and in those constructors alone.

use core::mem::MaybeUninit;

/// Writes `v` into every element of the array at `a`, so that the array is never a value of its
/// own (on the stack).
///
/// # Safety
///
/// `a` must be valid for writes of `[T; N]` and aligned.
#[allow(unsafe_code)]
pub(crate) unsafe fn fill<T: Copy, const N: usize>(a: *mut [T; N], v: T) {
    let p = a.cast::<T>();
    for i in 0..N {
        // SAFETY: element i of the array at `a` (the caller's contract).
        unsafe { p.add(i).write(v) };
    }
}

/// The slot of the field at `field` (a pointer into a slot being built) as a slot of its own,
/// for the field's type's `new_in`.
///
/// # Safety
///
/// `field` must be valid for writes and aligned, and not otherwise used while the returned slot
/// is.
#[allow(unsafe_code)]
pub(crate) unsafe fn slot<'a, T>(field: *mut T) -> &'a mut MaybeUninit<T> {
    // SAFETY: `MaybeUninit<T>` has the layout of `T`; valid and exclusive (the caller's contract).
    unsafe { &mut *field.cast::<MaybeUninit<T>>() }
}

/// Builds the field at `field` (a pointer into a slot being built) with its in-place builder,
/// checking that the builder returned the field's own place: the field is then initialized.
///
/// # Safety
///
/// As [`slot`]: `field` must be valid for writes and aligned, and not otherwise used meanwhile.
#[allow(unsafe_code)]
pub(crate) unsafe fn build_field<T>(field: *mut T, build: impl FnOnce(&mut MaybeUninit<T>) -> &mut T) {
    // SAFETY: the caller's contract, passed on.
    built_in_place(build(unsafe { slot(field) }), field);
}

/// Checks that a builder of a part built it in its slot, not elsewhere: only then is the slot
/// initialized.
pub(crate) fn built_in_place<T>(built: &mut T, slot: *const T) {
    assert!(core::ptr::eq(built, slot), "an in-place builder returned another place than its slot");
}

/// The value an in-place builder (`new_in`) builds in a slot of its own, returned: the host's
/// `new`. The builder must return its slot (checked), so the slot is initialized.
pub(crate) fn by_value<T>(build: impl FnOnce(&mut MaybeUninit<T>) -> &mut T) -> T {
    let mut slot = MaybeUninit::uninit();
    let place = slot.as_ptr();
    built_in_place(build(&mut slot), place);
    // SAFETY: the builder returned (a reference to) the slot's value: it is initialized.
    #[allow(unsafe_code)]
    unsafe {
        slot.assume_init()
    }
}
