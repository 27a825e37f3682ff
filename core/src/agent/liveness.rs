//! Which neighbours the driver believes present. The absent ones are counted, so that the
//! check a stage makes on every message (has every present neighbour sent?) scans the slots
//! only when someone is absent.

#[derive(Clone, Debug)]
pub(crate) struct Liveness {
    alive: Vec<bool>,
    absent: usize,
}

impl Liveness {
    /// Every one of `degree` neighbours present.
    pub(crate) fn all(degree: usize) -> Liveness {
        Liveness { alive: vec![true; degree], absent: 0 }
    }

    pub(crate) fn is_alive(&self, slot: usize) -> bool {
        self.alive[slot]
    }

    pub(crate) fn set(&mut self, slot: usize, alive: bool) {
        if self.alive[slot] != alive {
            self.alive[slot] = alive;
            if alive {
                self.absent -= 1;
            } else {
                self.absent += 1;
            }
        }
    }

    pub(crate) fn any_absent(&self) -> bool {
        self.absent > 0
    }

    /// By slot.
    pub(crate) fn slots(&self) -> &[bool] {
        &self.alive
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_absent_are_counted_once_each() {
        let mut l = Liveness::all(3);
        assert!(!l.any_absent());
        l.set(1, false);
        l.set(1, false);
        l.set(2, false);
        l.set(1, true);
        assert!(l.any_absent());
        assert_eq!(l.slots(), [true, true, false]);
        l.set(2, true);
        assert!(!l.any_absent());
    }
}
