//! Arrays kept from one frame to the next and refilled in place (ARCHITECTURE.md D24), so
//! that a frame after the first takes no new memory for the kernel to map and zero.
//!
//! An array with no room yet is taken zeroed from the allocator, which gives it without
//! writing it (pages never written are never resident). One with too little room grows as
//! a `Vec` grows, at least doubled: a sequence's frames grow a little from one to the
//! next, and an array grown to the exact size was new memory at every frame.

/// `len` zeros (`T::default()`) in the array of `v`.
pub(crate) fn zeroed_in<T: Clone + Default>(v: &mut Vec<T>, len: usize) {
    if v.capacity() == 0 {
        *v = vec![T::default(); len];
    } else {
        v.clear();
        v.resize(len, T::default());
    }
}

/// [`zeroed_in`] of an array taken by value.
pub(crate) fn zeroed<T: Clone + Default>(mut v: Vec<T>, len: usize) -> Vec<T> {
    zeroed_in(&mut v, len);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Zeros of the length asked in an array with no room, too little and too much, whose
    /// room is kept where it had enough.
    #[test]
    fn zeros_of_the_length_asked_in_any_array() {
        for (spare, len) in [(vec![], 5), (vec![7u32; 2], 5), (vec![7u32; 9], 5)] {
            let room = spare.capacity();
            let z = zeroed(spare, len);
            assert_eq!(z, vec![0; len]);
            if room >= len {
                assert_eq!(z.capacity(), room);
            }
        }
        let mut f = vec![1.5f32; 3];
        zeroed_in(&mut f, 2);
        assert_eq!(f, vec![0.0; 2]);
    }
}
