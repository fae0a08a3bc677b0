//! Windows over a sample stream, sliced by absolute sample index: a private sliding window (dropping
//! what no reader needs), and a writer of append-only segments that several threads read uncopied.

use crate::iq::SampleChunk;
use crate::Complex32;
use std::cell::UnsafeCell;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// Samples `[start, start + data.len())` of the stream, contiguous.
#[derive(Debug, Default, Clone)]
pub struct SampleWindow {
    start: u64,
    data: Vec<Complex32>,
    /// Samples reported missing so far (gaps in the stream are filled with zeros to keep indices).
    pub gap_samples: u64,
}

impl SampleWindow {
    pub fn new() -> Self {
        Self::default()
    }

    /// Index of the first sample held.
    pub fn start(&self) -> u64 {
        self.start
    }

    /// Index one past the last sample held.
    pub fn end(&self) -> u64 {
        self.start + self.data.len() as u64
    }

    /// Appends a chunk. A gap (flagged, or seen in the indices) is filled with zeros, so that sample
    /// indices stay on the capture's clock; the count is kept in `gap_samples`.
    pub fn push(&mut self, chunk: &SampleChunk) {
        if self.data.is_empty() && self.gap_samples == 0 && self.start == 0 {
            self.start = chunk.first_sample;
        }
        let end = self.end();
        if chunk.first_sample > end {
            let gap = chunk.first_sample - end;
            self.gap_samples += gap;
            self.data.resize(
                self.data.len() + usize::try_from(gap).unwrap_or(0),
                Complex32::default(),
            );
        }
        let skip =
            usize::try_from(self.end().saturating_sub(chunk.first_sample)).unwrap_or(usize::MAX);
        if skip < chunk.samples.len() {
            self.data.extend_from_slice(&chunk.samples[skip..]);
        }
    }

    /// Samples `[a, b)` if held.
    pub fn slice(&self, a: u64, b: u64) -> Option<&[Complex32]> {
        if a < self.start || b > self.end() || b < a {
            return None;
        }
        let i = usize::try_from(a - self.start).ok()?;
        let j = usize::try_from(b - self.start).ok()?;
        Some(&self.data[i..j])
    }

    /// Drops every sample before index `idx`.
    pub fn discard_before(&mut self, idx: u64) {
        if idx <= self.start {
            return;
        }
        let n = usize::try_from(idx - self.start)
            .unwrap_or(usize::MAX)
            .min(self.data.len());
        self.data.drain(..n);
        self.start += n as u64;
    }
}

/// One contiguous, append-only run of a stream's samples, shared by every reader (the cells'
/// trackers) without a copy each: samples are written once, beyond the published length, and never
/// changed after; readers see `[start, end())`.
pub struct SharedSegment {
    start: u64,
    data: Box<[UnsafeCell<MaybeUninit<Complex32>>]>,
    /// Samples written and published (Release by the writer, Acquire by the readers).
    len: AtomicUsize,
}

// SAFETY: the only mutation through `&SharedSegment` is `append`, which only its `SharedWindow` calls
// (one writer, `&mut` on the window), and only on elements at and beyond `len`; readers build slices
// of elements below the `len` they loaded with Acquire, which the writer stored with Release after
// writing them, and which are never written again. So no element is ever read and written at once.
#[allow(unsafe_code)]
unsafe impl Sync for SharedSegment {}

impl std::fmt::Debug for SharedSegment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SharedSegment")
            .field("start", &self.start)
            .field("len", &self.len.load(Ordering::Relaxed))
            .field("capacity", &self.data.len())
            .finish()
    }
}

impl SharedSegment {
    fn with_capacity(start: u64, capacity: usize) -> Self {
        SharedSegment {
            start,
            data: (0..capacity)
                .map(|_| UnsafeCell::new(MaybeUninit::uninit()))
                .collect(),
            len: AtomicUsize::new(0),
        }
    }

    /// Index of the first sample held.
    pub fn start(&self) -> u64 {
        self.start
    }

    /// Index one past the last sample published.
    pub fn end(&self) -> u64 {
        self.start + self.len.load(Ordering::Acquire) as u64
    }

    fn room(&self) -> usize {
        self.data.len() - self.len.load(Ordering::Relaxed)
    }

    /// Samples `[a, b)` if published.
    pub fn slice(&self, a: u64, b: u64) -> Option<&[Complex32]> {
        let len = self.len.load(Ordering::Acquire);
        if a < self.start || b < a || b > self.start + len as u64 {
            return None;
        }
        let i = usize::try_from(a - self.start).ok()?;
        let n = usize::try_from(b - a).ok()?;
        let cells = &self.data[i..i + n];
        // SAFETY: elements [i, i + n) lie below the published `len` (checked above): they were
        // initialised before `len` was stored with Release (loaded here with Acquire) and are never
        // written again (see `Sync`). `UnsafeCell<MaybeUninit<T>>` has the layout of `T`.
        #[allow(unsafe_code)]
        let s = unsafe { std::slice::from_raw_parts(cells.as_ptr().cast::<Complex32>(), n) };
        Some(s)
    }

    /// Appends `x` (the caller checked the room). Only the owning `SharedWindow` calls this.
    fn append(&self, x: &[Complex32]) {
        let len = self.len.load(Ordering::Relaxed);
        debug_assert!(x.len() <= self.data.len() - len);
        let n = x.len().min(self.data.len() - len);
        let dst = UnsafeCell::raw_get(self.data[len..len + n].as_ptr()).cast::<Complex32>();
        // SAFETY: [len, len + n) is inside the allocation and not yet published, so no reader
        // looks at it (they stay below `len`), and there is a single writer (see `Sync`); the
        // source is a distinct, initialised slice.
        #[allow(unsafe_code)]
        unsafe {
            std::ptr::copy_nonoverlapping(x.as_ptr(), dst, n);
        }
        self.len.store(len + n, Ordering::Release);
    }
}

/// Spare segments kept for reuse: enough for the readers' lag behind the writer (they hold the
/// segment they read, and those their queued feeds name) in steady state.
const SPARE_SEGMENTS: usize = 4;

/// The writer of a stream shared by several readers: chunks go into append-only
/// [`SharedSegment`]s, each stream sample copied once whatever the number of readers. A segment
/// that is full is followed by a new one that repeats its last `overlap` samples, so a reader whose
/// next read spans at most `overlap` samples always finds it whole in one segment. A gap up to
/// [`SharedWindow::with_gap_fill`] samples is zero-filled in place (the frames it touches stay whole and
/// are tracked, as a receiver does across a short dropout); a longer one is not filled: the next samples
/// start a new segment at their own index (readers see the hole by the indices, and count it from the
/// chunk's flag). Either way the gap is counted in `gap_samples`.
#[derive(Debug)]
pub struct SharedWindow {
    seg: Arc<SharedSegment>,
    /// Segments written before, reused once no reader holds them: a fresh allocation of tens of MB
    /// every 100 ms cost more in page faults (kernel time) than the copy it saves.
    spare: Vec<Arc<SharedSegment>>,
    segment_samples: usize,
    overlap: usize,
    /// Longest gap zero-filled in place, samples (0: none).
    fill_max: u64,
    /// Samples missing between pushed chunks (seen in the indices).
    pub gap_samples: u64,
}

impl SharedWindow {
    /// A writer whose segments hold `segment_samples` (at least `2 * overlap`) and repeat `overlap`.
    pub fn new(segment_samples: usize, overlap: usize) -> Self {
        SharedWindow {
            seg: Arc::new(SharedSegment::with_capacity(0, 0)),
            spare: Vec::new(),
            segment_samples: segment_samples.max(2 * overlap).max(1),
            overlap,
            fill_max: 0,
            gap_samples: 0,
        }
    }

    /// Gaps up to `samples` are zero-filled in place instead of starting a new segment.
    pub fn with_gap_fill(mut self, samples: u64) -> Self {
        self.fill_max = samples;
        self
    }

    /// Appends `samples`, whose first is stream sample `first`; returns the segment that holds them
    /// (samples already held are skipped).
    pub fn push(&mut self, first: u64, samples: &[Complex32]) -> Arc<SharedSegment> {
        let end = self.seg.end();
        let empty = self.seg.end() == self.seg.start();
        let (first, x) = if !empty && first < end {
            let skip = usize::try_from(end - first)
                .unwrap_or(usize::MAX)
                .min(samples.len());
            (first + skip as u64, &samples[skip..])
        } else {
            (first, samples)
        };
        if x.is_empty() {
            return self.seg.clone();
        }
        if !empty && first > end && first - end <= self.fill_max {
            // A short gap: zeros keep the indices on the stream's clock and the frames whole. The memory
            // written is at most what the missing samples would have taken.
            let gap = first - end;
            let zeros = vec![Complex32::default(); usize::try_from(gap).unwrap_or(0)];
            self.push(end, &zeros);
            self.gap_samples += gap;
            return self.push(first, x);
        }
        if empty || first > end {
            if !empty {
                self.gap_samples += first - end;
            }
            let fresh = self.fresh(first, self.segment_samples.max(x.len()));
            self.retire(fresh);
        } else if self.seg.room() < x.len() {
            let carry = usize::try_from(end - self.seg.start())
                .unwrap_or(usize::MAX)
                .min(self.overlap);
            let next = self.fresh(
                end - carry as u64,
                self.segment_samples.max(carry + x.len()),
            );
            if let Some(tail) = self.seg.slice(end - carry as u64, end) {
                next.append(tail);
            }
            self.retire(next);
        }
        self.seg.append(x);
        self.seg.clone()
    }

    /// An empty segment from `start` with room for `capacity`: a spare no reader holds any more,
    /// or a new one.
    fn fresh(&mut self, start: u64, capacity: usize) -> Arc<SharedSegment> {
        let free = self
            .spare
            .iter_mut()
            .position(|s| s.data.len() >= capacity && Arc::get_mut(s).is_some());
        if let Some(i) = free {
            let mut seg = self.spare.swap_remove(i);
            if let Some(s) = Arc::get_mut(&mut seg) {
                // Sole owner: no reader can see the old samples being overwritten.
                s.start = start;
                *s.len.get_mut() = 0;
                return seg;
            }
        }
        Arc::new(SharedSegment::with_capacity(start, capacity))
    }

    /// Makes `next` the segment written, keeping the one before as a spare.
    fn retire(&mut self, next: Arc<SharedSegment>) {
        let old = std::mem::replace(&mut self.seg, next);
        if !old.data.is_empty() {
            if self.spare.len() >= SPARE_SEGMENTS {
                self.spare.remove(0);
            }
            self.spare.push(old);
        }
    }

    /// The segment written last.
    pub fn segment(&self) -> &Arc<SharedSegment> {
        &self.seg
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap (project rules).
mod tests {
    use super::*;

    fn ramp(a: u64, b: u64) -> Vec<Complex32> {
        (a..b)
            .map(|i| Complex32::new(i as f32, -(i as f32)))
            .collect()
    }

    #[test]
    fn a_read_up_to_the_overlap_is_whole_in_the_newest_segment() {
        let mut w = SharedWindow::new(100, 30);
        let mut first = 0u64;
        for n in [7usize, 40, 33, 90, 1, 64, 5, 120] {
            let seg = w.push(first, &ramp(first, first + n as u64));
            first += n as u64;
            assert_eq!(seg.end(), first);
            let a = first.saturating_sub(30);
            assert_eq!(seg.slice(a, first).unwrap(), &ramp(a, first)[..]);
        }
        assert_eq!(w.gap_samples, 0);
    }

    #[test]
    fn a_gap_starts_a_new_segment_and_is_not_filled() {
        let mut w = SharedWindow::new(100, 30);
        w.push(0, &ramp(0, 50));
        let seg = w.push(70, &ramp(70, 90));
        assert_eq!(w.gap_samples, 20);
        assert_eq!((seg.start(), seg.end()), (70, 90));
        assert!(seg.slice(60, 80).is_none());
        // An overlapping chunk adds only its new samples.
        let seg = w.push(85, &ramp(85, 95));
        assert_eq!(seg.slice(70, 95).unwrap(), &ramp(70, 95)[..]);
    }

    #[test]
    fn a_short_gap_is_zero_filled_in_place_and_counted() {
        let mut w = SharedWindow::new(100, 30).with_gap_fill(20);
        w.push(0, &ramp(0, 50));
        let seg = w.push(70, &ramp(70, 90));
        assert_eq!(w.gap_samples, 20);
        assert_eq!((seg.start(), seg.end()), (0, 90));
        let held = seg.slice(40, 80).unwrap();
        assert_eq!(&held[..10], &ramp(40, 50)[..]);
        assert!(held[10..30].iter().all(|z| *z == Complex32::default()));
        assert_eq!(&held[30..], &ramp(70, 80)[..]);
        // One sample more than the fill: a new segment.
        let seg = w.push(111, &ramp(111, 120));
        assert_eq!(w.gap_samples, 41);
        assert_eq!(seg.start(), 111);
    }

    #[test]
    fn readers_on_other_threads_see_every_published_sample_unchanged() {
        let mut w = SharedWindow::new(4096, 1000);
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Arc<SharedSegment>, u64)>(4);
        let reader = std::thread::spawn(move || {
            let mut checked = 0u64;
            for (seg, end) in rx {
                let a = end.saturating_sub(1000).max(seg.start());
                let s = seg.slice(a, end).unwrap();
                assert_eq!(s, &ramp(a, end)[..]);
                checked += 1;
            }
            checked
        });
        let mut first = 0u64;
        for k in 0..2000u64 {
            let n = 1 + (k * 37) % 700;
            let seg = w.push(first, &ramp(first, first + n));
            first += n;
            tx.send((seg, first)).unwrap();
        }
        drop(tx);
        assert_eq!(reader.join().unwrap(), 2000);
    }

    #[test]
    fn a_segment_is_reused_only_once_no_reader_holds_it() {
        let mut w = SharedWindow::new(100, 10);
        let held = w.push(0, &ramp(0, 100));
        let before = held.slice(0, 100).unwrap().to_vec();
        // Three more segments; the first is still held, so it must not be overwritten.
        let mut first = 100;
        for _ in 0..3 {
            let seg = w.push(first, &ramp(first, first + 90));
            first += 90;
            assert_eq!(
                seg.slice(first - 100, first).unwrap(),
                &ramp(first - 100, first)[..]
            );
        }
        assert_eq!(held.slice(0, 100).unwrap(), &before[..]);
        assert_eq!(held.start(), 0);
        drop(held);
        for _ in 0..6 {
            let seg = w.push(first, &ramp(first, first + 90));
            first += 90;
            assert_eq!(
                seg.slice(first - 100, first).unwrap(),
                &ramp(first - 100, first)[..]
            );
        }
    }
}
