//! A crew of the pool's threads running a sequence of short passes (the
//! multigrid V-cycle's ~20 passes of a few µs each) without a fork-join per
//! pass.
//!
//! Every member runs the same sequence of [`Member::pass`] calls. A pass is
//! split into chunks that whichever member is free claims; a member then
//! waits, spinning, only until that pass is done, so the threads stay awake
//! through the serial passes of the coarse levels instead of paying a
//! wake-up at the next parallel one. No member waits for another to arrive:
//! one that starts late skips the passes already done, so the caller alone
//! can finish the work and a busy pool cannot deadlock the crew. Each chunk
//! writes only its own elements, so results do not depend on who runs which
//! chunk (bit-identical for any thread count).
//!
//! A caller with independent work (the FLIP separation beside the grid
//! stages) registers it with [`with_side_work`]: waiting members then run
//! its pieces instead of spinning, until none is left.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// Independent work a waiting member does instead of spinning (see
/// [`with_side_work`]): runs one short piece, `false` once none is left.
pub type SideWork<'a> = &'a (dyn Fn() -> bool + Sync);

/// The side work registered on this thread, lifetime erased: valid while
/// its [`with_side_work`] runs, which outlives every crew started inside.
#[derive(Clone, Copy)]
struct SidePtr(*const (dyn Fn() -> bool + Sync + 'static));
// SAFETY: it points to a `Sync` closure, called only while it lives.
unsafe impl Send for SidePtr {}
unsafe impl Sync for SidePtr {}

thread_local! {
    static SIDE: Cell<Option<SidePtr>> = const { Cell::new(None) };
}

/// Runs `f`; the members of every crew that `f` starts on this thread run
/// pieces of `work` while they wait for a pass, instead of spinning (the
/// idle time of serial and short passes goes to independent work).
pub fn with_side_work<R>(work: SideWork<'_>, f: impl FnOnce() -> R) -> R {
    // SAFETY: only the lifetime is erased; the pointer is cleared below
    // (also on unwind) before `work` can die, and crews started in `f`
    // finish within it.
    let ptr = SidePtr(unsafe {
        std::mem::transmute::<
            *const (dyn Fn() -> bool + Sync + '_),
            *const (dyn Fn() -> bool + Sync + 'static),
        >(work)
    });
    struct Restore(Option<SidePtr>);
    impl Drop for Restore {
        fn drop(&mut self) {
            SIDE.set(self.0);
        }
    }
    let _restore = Restore(SIDE.replace(Some(ptr)));
    f()
}

/// The crew's shared progress.
struct Progress {
    /// The current pass (high 32 bits) and its next unclaimed chunk.
    claim: AtomicU64,
    /// Chunks of the current pass that are done.
    done: AtomicUsize,
    /// Passes done.
    passed: AtomicUsize,
    /// The caller has returned: late members do nothing.
    over: AtomicBool,
    /// Work for waiting members (the caller's [`with_side_work`]).
    side: Option<SidePtr>,
    /// The side work is done.
    side_done: AtomicBool,
}

/// One member's view of the crew: the index of its next pass.
pub struct Member<'a> {
    progress: &'a Progress,
    next: Cell<usize>,
}

/// Runs `f` on every thread of the current rayon pool at once (the caller
/// included), each as one [`Member`]; returns when every pass is done. All
/// side effects of `f` must happen in its passes, and its sequence of
/// passes (and their chunk counts) must not depend on the member.
pub fn run(f: impl Fn(&Member<'_>) + Sync) {
    let progress = Progress {
        claim: AtomicU64::new(0),
        done: AtomicUsize::new(0),
        passed: AtomicUsize::new(0),
        over: AtomicBool::new(false),
        side: SIDE.get(),
        side_done: AtomicBool::new(false),
    };
    let member = || Member {
        progress: &progress,
        next: Cell::new(0),
    };
    let threads = rayon::current_num_threads();
    if threads == 1 {
        return f(&member());
    }
    rayon::scope(|s| {
        for _ in 1..threads {
            s.spawn(|_| {
                if !progress.over.load(Ordering::Acquire) {
                    f(&member());
                }
            });
        }
        f(&member());
        progress.over.store(true, Ordering::Release);
    });
}

impl Member<'_> {
    /// The next pass: `chunk(k)` for every `k` in `0..chunks`, each run by
    /// one member; returns once all are done (their writes visible).
    pub fn pass(&self, chunks: usize, chunk: impl Fn(usize)) {
        let p = self.next.get();
        self.next.set(p + 1);
        let pr = self.progress;
        if pr.passed.load(Ordering::Acquire) > p {
            return;
        }
        // An empty pass still takes one (empty) chunk to be marked done.
        let slots = chunks.max(1);
        let tag = (p as u64) << 32;
        loop {
            let c = pr.claim.load(Ordering::Acquire);
            let k = (c & 0xffff_ffff) as usize;
            if c & !0xffff_ffff != tag || k >= slots {
                break;
            }
            if pr
                .claim
                .compare_exchange_weak(c, c + 1, Ordering::AcqRel, Ordering::Acquire)
                .is_err()
            {
                continue;
            }
            if k < chunks {
                chunk(k);
            }
            if pr.done.fetch_add(1, Ordering::AcqRel) + 1 == slots {
                // The last chunk: open the next pass, then publish this one.
                pr.done.store(0, Ordering::Relaxed);
                pr.claim.store(tag + (1 << 32), Ordering::Release);
                pr.passed.store(p + 1, Ordering::Release);
            }
        }
        let mut spins = 0u32;
        while pr.passed.load(Ordering::Acquire) <= p {
            if let Some(side) = pr.side
                && !pr.side_done.load(Ordering::Relaxed)
            {
                // SAFETY: `with_side_work` outlives this crew.
                if !unsafe { (*side.0)() } {
                    pr.side_done.store(true, Ordering::Relaxed);
                }
                continue;
            }
            // A member holding a chunk may be descheduled: after a while,
            // give the core away rather than spin through its time slice.
            if spins < 1 << 12 {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// One pass of `f` on this member only (serial work between parallel
    /// passes).
    pub fn single(&self, f: impl Fn()) {
        self.pass(1, |_| f());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain of passes where each reads the whole previous one: any
    /// missing wait or lost write changes the result.
    fn chained(threads: usize, chunks: usize) -> Vec<u64> {
        chained_beside(threads, chunks, &|| false)
    }

    /// [`chained`] with `side` as the waiting members' side work.
    fn chained_beside(threads: usize, chunks: usize, side: SideWork<'_>) -> Vec<u64> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let n = 1000;
        let mut a = vec![1u64; n];
        let mut b = vec![0u64; n];
        let (pa, pb) = (Ptr(a.as_mut_ptr()), Ptr(b.as_mut_ptr()));
        pool.install(|| {
            with_side_work(side, || {
                run(|m| {
                    for step in 0..50 {
                        let (src, dst) = if step % 2 == 0 {
                            (&pa, &pb)
                        } else {
                            (&pb, &pa)
                        };
                        m.pass(chunks, |k| {
                            let len = n.div_ceil(chunks);
                            for i in k * len..((k + 1) * len).min(n) {
                                // SAFETY: this pass writes `dst[i]` from one chunk
                                // only and reads only `src`.
                                unsafe {
                                    let s = std::slice::from_raw_parts(src.0, n);
                                    *dst.0.add(i) =
                                        (s[i] + s[(i * 7 + step) % n]).wrapping_mul(31) % 1_000_003;
                                }
                            }
                        });
                        m.single(|| unsafe { *dst.0 += 1 });
                    }
                })
            });
            assert!(SIDE.get().is_none(), "the side work outlived its scope");
        });
        a
    }

    struct Ptr(*mut u64);
    // SAFETY: the test's passes write disjoint elements.
    unsafe impl Sync for Ptr {}

    #[test]
    fn passes_chain_in_order_for_any_thread_and_chunk_count() {
        let serial = chained(1, 1);
        for (threads, chunks) in [(1, 7), (2, 1), (2, 3), (2, 64), (3, 5), (4, 0)] {
            if chunks == 0 {
                // Empty passes are passes too: they must not stall the crew.
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let hits = AtomicUsize::new(0);
                pool.install(|| {
                    run(|m| {
                        m.pass(0, |_| unreachable!());
                        m.single(|| {
                            hits.fetch_add(1, Ordering::Relaxed);
                        });
                    })
                });
                assert_eq!(hits.load(Ordering::Relaxed), 1);
                continue;
            }
            assert_eq!(
                chained(threads, chunks),
                serial,
                "{threads} threads, {chunks} chunks"
            );
        }
    }

    #[test]
    fn a_busy_pool_does_not_stall_the_crew() {
        // The other worker is held until the crew is done: the caller must
        // finish every pass alone.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let release = AtomicBool::new(false);
        let sum = AtomicUsize::new(0);
        pool.install(|| {
            rayon::join(
                || {
                    while !release.load(Ordering::Acquire) {
                        std::thread::yield_now();
                    }
                },
                || {
                    run(|m| {
                        for _ in 0..20 {
                            m.pass(4, |k| {
                                sum.fetch_add(k + 1, Ordering::Relaxed);
                            });
                        }
                    });
                    release.store(true, Ordering::Release);
                },
            )
        });
        assert_eq!(sum.load(Ordering::Relaxed), 20 * 10);
    }

    #[test]
    fn side_work_runs_each_piece_once_and_leaves_the_passes_intact() {
        let serial = chained(1, 1);
        for (threads, chunks) in [(1, 3), (2, 1), (2, 5), (3, 64)] {
            let pieces: Vec<AtomicUsize> = (0..5000).map(|_| AtomicUsize::new(0)).collect();
            let next = AtomicUsize::new(0);
            let one = || {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if let Some(p) = pieces.get(k) {
                    p.fetch_add(1, Ordering::Relaxed);
                }
                k + 1 < pieces.len()
            };
            let out = chained_beside(threads, chunks, &one);
            // What the members left, the owner finishes (as the separation does).
            while one() {}
            assert_eq!(out, serial, "{threads} threads, {chunks} chunks");
            assert!(
                pieces.iter().all(|p| p.load(Ordering::Relaxed) == 1),
                "{threads} threads, {chunks} chunks: a piece ran twice or never"
            );
        }
    }
}
