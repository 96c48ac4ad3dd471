//! Deterministic parallel helpers.
//!
//! Every parallel loop in the core is a *gather*: element `i` of the output is
//! computed from read-only inputs, so the result cannot depend on scheduling.
//! Reductions split the index range into fixed chunks of [`CHUNK`], reduce each
//! chunk serially and then combine the chunk results in order, which makes sums
//! bit-identical whatever the rayon thread count.

use rayon::prelude::*;

/// Chunk length of reductions. Fixed so sums do not depend on the thread count.
pub const CHUNK: usize = 2048;
/// Smallest number of items handed to one rayon task in `for_each` loops.
pub const MIN_LEN: usize = 256;

/// Tasks per thread of the small passes (grid rows, reductions): a pass of
/// a few microseconds loses more to forking many tasks than it gains in
/// balance.
pub const TASKS_PER_THREAD: usize = 2;

/// Items per task when `n` items are split for the pool: at least `min`,
/// and about [`TASKS_PER_THREAD`] tasks per thread (all of them in one task
/// on one thread). Only the split changes: results do not depend on it.
#[inline]
pub fn task_len(n: usize, min: usize) -> usize {
    let threads = rayon::current_num_threads();
    if threads == 1 {
        return n.max(1);
    }
    n.div_ceil(threads * TASKS_PER_THREAD).max(min)
}

/// Runs `f` on a worker of the rayon pool. A solver step issues many small
/// parallel loops; called from a thread outside the pool (a Bevy task, a test),
/// each would be injected into the pool and wait for a wake-up (tens of µs);
/// inside a worker they are forked directly.
#[inline]
pub fn run<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}

/// `out[i] = f(i)` in parallel.
#[inline]
pub fn gather<T: Send, F: Fn(usize) -> T + Sync + Send>(out: &mut [T], f: F) {
    out.par_iter_mut()
        .with_min_len(MIN_LEN)
        .enumerate()
        .for_each(|(i, o)| *o = f(i));
}

/// `f(i, &mut a[i], &mut b[i])` in parallel.
#[inline]
pub fn for_each2<A: Send, B: Send, F: Fn(usize, &mut A, &mut B) + Sync + Send>(
    a: &mut [A],
    b: &mut [B],
    f: F,
) {
    a.par_iter_mut()
        .zip(b.par_iter_mut())
        .with_min_len(MIN_LEN)
        .enumerate()
        .for_each(|(i, (a, b))| f(i, a, b));
}

/// `Σ a[i] b[i]` over fixed chunks, each summed in four interleaved lanes
/// (a serial f64 chain waits on every add; four lanes vectorise), the lanes
/// and the chunks combined in order: bit-identical for any thread count.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let m = n.div_ceil(CHUNK);
    let chunks: Vec<f64> = (0..m)
        .into_par_iter()
        .with_min_len(task_len(m, 1))
        .map(|c| {
            let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
            dot_chunk(&a[lo..hi], &b[lo..hi])
        })
        .collect();
    chunks.iter().sum()
}

/// One chunk's share of [`dot`] (four lanes, summed pairwise): a pass that
/// fuses other work with a dot sums its chunks with this to give `dot`'s
/// result bit for bit.
#[inline]
pub fn dot_chunk(a: &[f64], b: &[f64]) -> f64 {
    let mut s = [0.0f64; 4];
    let (qa, ra) = a.split_at(a.len() / 4 * 4);
    let (qb, rb) = b.split_at(qa.len());
    for (x, y) in qa.chunks_exact(4).zip(qb.chunks_exact(4)) {
        for l in 0..4 {
            s[l] += x[l] * y[l];
        }
    }
    for (l, (x, y)) in ra.iter().zip(rb).enumerate() {
        s[l] += x * y;
    }
    (s[0] + s[1]) + (s[2] + s[3])
}

/// Fixed-chunk sum of `f(i)` over `0..n`, in f64.
pub fn sum(n: usize, f: impl Fn(usize) -> f64 + Sync + Send) -> f64 {
    let m = n.div_ceil(CHUNK);
    let chunks: Vec<f64> = (0..m)
        .into_par_iter()
        .with_min_len(task_len(m, 1))
        .map(|c| {
            let mut s = 0.0;
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                s += f(i);
            }
            s
        })
        .collect();
    chunks.iter().sum()
}

/// Maximum of `f(i)` over `0..n` (0 for an empty range). Max is order-independent.
pub fn max(n: usize, f: impl Fn(usize) -> f32 + Sync + Send) -> f32 {
    (0..n)
        .into_par_iter()
        .with_min_len(task_len(n, CHUNK))
        .map(f)
        .reduce(|| 0.0, f32::max)
}

/// Largest length of the vectors (0 for none): the square root of the
/// largest square (sqrt is monotonic), one root per pass.
pub fn max_norm(v: &[glam::Vec2]) -> f32 {
    max(v.len(), |i| v[i].length_squared()).sqrt()
}

/// How many `i` in `0..n` have `f(i).0`, and the maximum of `f(i).1` (0
/// for an empty range), in one pass. Count and max are order-independent.
pub fn count_max(n: usize, f: impl Fn(usize) -> (bool, f32) + Sync + Send) -> (usize, f32) {
    (0..n)
        .into_par_iter()
        .with_min_len(task_len(n, CHUNK))
        .map(|i| {
            let (hit, v) = f(i);
            (hit as usize, v)
        })
        .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1.max(b.1)))
}

/// Counts `i` in `0..n` with `f(i)`.
pub fn count(n: usize, f: impl Fn(usize) -> bool + Sync + Send) -> usize {
    (0..n)
        .into_par_iter()
        .with_min_len(task_len(n, CHUNK))
        .filter(|&i| f(i))
        .count()
}

/// The widest vector instruction set the hot kernels can use on this CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdLevel {
    /// No AVX2 (or not x86-64): the portable build.
    None,
    /// AVX2.
    Avx2,
    /// AVX-512 F + VL (32 vector registers). The same arithmetic per lane as
    /// the other levels: results are bit-identical whatever the level.
    Avx512,
}

/// [`SimdLevel`] of this CPU, detected once.
pub fn simd() -> SimdLevel {
    #[cfg(target_arch = "x86_64")]
    {
        static LEVEL: std::sync::OnceLock<SimdLevel> = std::sync::OnceLock::new();
        *LEVEL.get_or_init(|| {
            if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512vl")
            {
                SimdLevel::Avx512
            } else if std::is_x86_feature_detected!("avx2") {
                SimdLevel::Avx2
            } else {
                SimdLevel::None
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    SimdLevel::None
}

/// True when the CPU runs the AVX2 builds of the hot kernels (checked once).
/// The portable build is SSE2; both give identical results (no FMA
/// contraction either way, the same lane order).
pub fn avx2() -> bool {
    simd() != SimdLevel::None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_is_thread_independent_and_close_to_the_serial_sum() {
        let n = 3 * CHUNK + 7;
        let a: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos() * 1e3).collect();
        let on = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| dot(&a, &b))
        };
        let (one, two) = (on(1), on(2));
        assert_eq!(one.to_bits(), two.to_bits());
        let serial: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        let scale: f64 = a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum();
        assert!((one - serial).abs() <= 1e-13 * scale, "{one} vs {serial}");
    }
}
