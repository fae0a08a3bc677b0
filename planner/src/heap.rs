//! An indexed 4-ary min-heap with decrease-key for the grid searches: one entry per open node, so the
//! heap stays the size of the search frontier instead of collecting every stale duplicate.
//!
//! Why: with `std::collections::BinaryHeap` and lazy deletion, A* on the Delft benchmark spent 55% of
//! its time in `pop` on a heap of stale entries far larger than the cache (measured
//! with perf).

/// A heap entry: priority `f` (smaller first), ties to the larger `g` (deeper nodes first, which
/// settles fewer nodes in A*). Equal (f, g) keep their heap order, which is deterministic.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Item {
    f: f64,
    g: f64,
    node: u32,
}

impl Item {
    /// Priorities are finite (path lengths plus a distance), so plain comparisons order them.
    #[inline]
    fn before(&self, o: &Item) -> bool {
        self.f < o.f || (self.f == o.f && self.g > o.g)
    }
}

/// Not in the heap.
const ABSENT: u32 = u32::MAX;
/// Children per node: 4 keeps the tree shallow and a node's children on one or two cache lines.
const ARITY: usize = 4;

/// Min-heap over node indices `0..n` with `push_or_decrease` and `pop`.
#[derive(Debug, Clone)]
pub struct IndexedHeap {
    items: Vec<Item>,
    /// Position of each node in `items`, or ABSENT.
    pos: Vec<u32>,
}

impl IndexedHeap {
    /// An empty heap for nodes `0..n` (n < u32::MAX).
    pub fn new(n: usize) -> Self {
        IndexedHeap {
            items: Vec::new(),
            pos: vec![ABSENT; n],
        }
    }

    #[cfg(test)]
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Inserts `node` with priority (f, g), or lowers its priority if it is already queued with a
    /// later one. A node must not be pushed again after it was popped (the searches settle a node
    /// once; they check that first).
    pub fn push_or_decrease(&mut self, node: usize, f: f64, g: f64) {
        let it = Item {
            f,
            g,
            node: node as u32,
        };
        let p = self.pos[node];
        let at = if p == ABSENT {
            self.items.push(it);
            self.items.len() - 1
        } else {
            let p = p as usize;
            if !it.before(&self.items[p]) {
                return;
            }
            self.items[p] = it;
            p
        };
        self.sift_up(at);
    }

    /// Removes and returns the first node with its (f, g).
    pub fn pop(&mut self) -> Option<(usize, f64, f64)> {
        let top = *self.items.first()?;
        self.pos[top.node as usize] = ABSENT;
        let last = self.items.pop()?;
        if !self.items.is_empty() {
            self.items[0] = last;
            self.sift_down(0);
        }
        Some((top.node as usize, top.f, top.g))
    }

    fn place(&mut self, at: usize, it: Item) {
        self.items[at] = it;
        self.pos[it.node as usize] = at as u32;
    }

    fn sift_up(&mut self, mut at: usize) {
        let it = self.items[at];
        while at > 0 {
            let parent = (at - 1) / ARITY;
            let pi = self.items[parent];
            if !it.before(&pi) {
                break;
            }
            self.place(at, pi);
            at = parent;
        }
        self.place(at, it);
    }

    fn sift_down(&mut self, mut at: usize) {
        let it = self.items[at];
        let n = self.items.len();
        loop {
            let first = at * ARITY + 1;
            if first >= n {
                break;
            }
            let kids = &self.items[first..(first + ARITY).min(n)];
            let mut best = 0;
            for (c, k) in kids.iter().enumerate().skip(1) {
                if k.before(&kids[best]) {
                    best = c;
                }
            }
            let best = first + best;
            if !self.items[best].before(&it) {
                break;
            }
            let b = self.items[best];
            self.place(at, b);
            at = best;
        }
        self.place(at, it);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    #[test]
    fn pops_in_priority_order_with_decrease_key() {
        let mut h = IndexedHeap::new(100);
        // A deterministic shuffle of priorities; then lower every third.
        for i in 0..100usize {
            h.push_or_decrease(i, ((i * 37) % 100) as f64, 0.0);
        }
        for i in (0..100usize).step_by(3) {
            h.push_or_decrease(i, -(i as f64), 0.0);
            // A later priority does not replace an earlier one.
            h.push_or_decrease(i, 1e9, 0.0);
        }
        assert_eq!(h.len(), 100);
        let mut last = f64::NEG_INFINITY;
        let mut seen = [false; 100];
        while let Some((node, f, _)) = h.pop() {
            assert!(f >= last, "{f} after {last}");
            assert!(!seen[node]);
            seen[node] = true;
            last = f;
        }
        assert!(seen.iter().all(|&s| s));
        assert!(h.is_empty());
    }

    #[test]
    fn ties_go_to_the_deeper_node() {
        let mut h = IndexedHeap::new(3);
        h.push_or_decrease(0, 5.0, 1.0);
        h.push_or_decrease(1, 5.0, 3.0);
        h.push_or_decrease(2, 5.0, 2.0);
        let order: Vec<usize> = std::iter::from_fn(|| h.pop().map(|p| p.0)).collect();
        assert_eq!(order, vec![1, 2, 0]);
    }
}
