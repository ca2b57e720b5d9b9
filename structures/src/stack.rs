//! The traversal stack every walk keeps its pending nodes on: a fixed capacity, and slots that
//! are not initialised until pushed.
//!
//! Zeroing the 64 entries of the kd-tree walk's stack for every ray cost 20 % of its traversal
//! (measured: 0.84 → 1.0 Mrays/s on one core, rm 512³ overview), so the walks leave their
//! stacks uninitialised. [`Stack`] keeps the one `unsafe` read this needs in one place, behind
//! an interface that cannot read a slot it did not write.

use std::mem::MaybeUninit;

/// At most `K` entries, in `slots` the walk owns ([`Stack::slots`], a local array). Pushing onto
/// a full stack panics (an index out of bounds), like indexing past the end of an array: each
/// walk sizes `K` for its deepest descent.
///
/// The slots are borrowed rather than held so that the length stays in a register: with the
/// array and the length in one local value, the compiler kept the length in memory (the
/// array is indexed at run time), which cost the kd-tree walk 1.1 % more instructions per
/// ray (callgrind, `rm` 256³ zoom, single rays).
pub(crate) struct Stack<'a, E: Copy, const K: usize> {
    slots: &'a mut [MaybeUninit<E>; K],
    /// Slots `..len` hold entries pushed onto this stack.
    len: usize,
}

impl<'a, E: Copy, const K: usize> Stack<'a, E, K> {
    /// Room for a stack, not initialised.
    #[inline(always)]
    pub(crate) fn slots() -> [MaybeUninit<E>; K] {
        [const { MaybeUninit::uninit() }; K]
    }

    /// An empty stack in `slots` (whatever they hold is never read: only what this stack
    /// pushes is).
    #[inline(always)]
    pub(crate) fn new(slots: &'a mut [MaybeUninit<E>; K]) -> Self {
        Stack { slots, len: 0 }
    }

    #[inline(always)]
    pub(crate) fn push(&mut self, e: E) {
        self.slots[self.len].write(e);
        self.len += 1;
    }

    /// The entry pushed last and not yet popped, if any.
    #[inline(always)]
    pub(crate) fn pop(&mut self) -> Option<E> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: `push` writes slot `len` before raising `len` past it, and only `pop` lowers
        // `len`, so every slot below the old `len` (this one included) holds an entry this
        // stack pushed.
        Some(unsafe { self.slots[self.len].assume_init() })
    }

    /// The entry pushed last and not yet popped, if any, popped and read where it lies: for
    /// entries too large to move cheaply (a packet's, over 128 bytes, which `pop` moved with
    /// a call to `memcpy`).
    #[inline(always)]
    pub(crate) fn pop_ref(&mut self) -> Option<&E> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: as in `pop`: slot `len` holds an entry this stack pushed. The borrow of
        // `self` keeps it from being written again while the reference lives.
        Some(unsafe { self.slots[self.len].assume_init_ref() })
    }
}

#[cfg(test)]
mod tests {
    use super::Stack;

    /// Last in, first out; empty after as many pops as pushes; slots reused after a pop hold
    /// the new entry. (Under Miri this also checks that no uninitialised slot is read.)
    #[test]
    fn pops_what_was_pushed_last_first() {
        let mut slots = Stack::<(u32, f32), 4>::slots();
        let mut s = Stack::new(&mut slots);
        assert_eq!(s.pop(), None);
        s.push((1, 0.5));
        s.push((2, 1.5));
        assert_eq!(s.pop(), Some((2, 1.5)));
        s.push((3, 2.5));
        s.push((4, 3.5));
        s.push((5, 4.5));
        assert_eq!(s.pop(), Some((5, 4.5)));
        assert_eq!(s.pop(), Some((4, 3.5)));
        assert_eq!(s.pop(), Some((3, 2.5)));
        assert_eq!(s.pop(), Some((1, 0.5)));
        assert_eq!(s.pop(), None);
    }

    /// `pop_ref` pops as `pop` does, reading the entry where it lies; a push after it
    /// writes the slot it read.
    #[test]
    fn pop_ref_pops_as_pop_does() {
        let mut slots = Stack::<[f32; 40], 3>::slots();
        let mut s = Stack::new(&mut slots);
        assert!(s.pop_ref().is_none());
        s.push([1.0; 40]);
        s.push([2.0; 40]);
        assert_eq!(s.pop_ref(), Some(&[2.0; 40]));
        s.push([3.0; 40]);
        assert_eq!(s.pop(), Some([3.0; 40]));
        assert_eq!(s.pop_ref(), Some(&[1.0; 40]));
        assert!(s.pop_ref().is_none());
        assert_eq!(s.pop(), None);
    }

    #[test]
    #[should_panic(expected = "index out of bounds")]
    fn pushing_onto_a_full_stack_panics() {
        let mut slots = Stack::<u8, 2>::slots();
        let mut s = Stack::new(&mut slots);
        for i in 0..3 {
            s.push(i);
        }
    }
}
