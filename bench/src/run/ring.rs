//! Values by a key over the last keys, in a fixed ring: the collector's lookups of answers and
//! torque frames by sample, with no allocation after it is made.

/// Values by a key (a sample number, a frame index) over the last `capacity` keys.
pub(super) struct Ring<T> {
    slots: Vec<Option<(u64, T)>>,
}

impl<T: Copy> Ring<T> {
    pub(super) fn new(capacity: usize) -> Ring<T> {
        Ring { slots: vec![None; capacity.next_power_of_two()] }
    }

    fn slot(&mut self, key: u64) -> &mut Option<(u64, T)> {
        let mask = self.slots.len() as u64 - 1;
        &mut self.slots[(key & mask) as usize]
    }

    pub(super) fn insert(&mut self, key: u64, value: T) {
        *self.slot(key) = Some((key, value));
    }

    /// Keeps the first value of each key.
    pub(super) fn insert_first(&mut self, key: u64, value: T) {
        let slot = self.slot(key);
        if !slot.is_some_and(|(k, _)| k == key) {
            *slot = Some((key, value));
        }
    }

    pub(super) fn get(&self, key: u64) -> Option<&T> {
        let mask = self.slots.len() as u64 - 1;
        self.slots[(key & mask) as usize].as_ref().filter(|(k, _)| *k == key).map(|(_, v)| v)
    }
}
