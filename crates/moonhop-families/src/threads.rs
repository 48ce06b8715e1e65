//! The one place that builds rayon thread pools (builds, validations, the binding's calls), and
//! the parallel maps on the current pool.
//!
//! Results never depend on the pool's size: work is a list in a fixed order, mapped with
//! `par_iter` and collected in that order (the crate docs).

use rayon::prelude::*;

/// Most worker threads of one pool (builds, validations, Python calls).
pub const MAX_THREADS: usize = 1024;

/// Why a pool could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoolError {
    /// More than [`MAX_THREADS`] workers asked for.
    #[error("must lie in [1, {MAX_THREADS}]")]
    TooMany { threads: usize },
    /// The operating system refused the threads.
    #[error("cannot start {threads} threads: {reason}")]
    Spawn { threads: usize, reason: String },
}

/// A pool of `threads` workers (0: one per core), at most [`MAX_THREADS`], its threads named
/// `{name}-{i}`.
pub fn pool(threads: usize, name: &'static str) -> Result<rayon::ThreadPool, PoolError> {
    if threads > MAX_THREADS {
        return Err(PoolError::TooMany { threads });
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(move |i| format!("{name}-{i}"))
        .build()
        .map_err(|e| PoolError::Spawn { threads, reason: e.to_string() })
}

/// Runs `f` on a pool of `threads` workers, or on rayon's global pool for `None`.
pub fn on_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, PoolError> {
    match threads {
        None => Ok(f()),
        Some(n) => Ok(pool(n, "moonhop")?.install(f)),
    }
}

/// `f(0), f(1), ..., f(n - 1)` computed in parallel on the current pool, in index order.
pub fn par_map_indices<U: Send>(n: usize, f: impl Fn(usize) -> U + Sync + Send) -> Vec<U> {
    (0..n).into_par_iter().map(f).collect()
}

/// Entries per call of the batched integrator when `n` entries are shared among the current
/// pool's threads: about four chunks per thread (so threads stay busy to the end), at least 16
/// (the widest lanes) and at most 256 (lanes drain at the end of each call: longer calls waste
/// less). Results do not depend on it: lanes never mix.
pub(crate) fn chunk_len(n: usize) -> usize {
    n.div_ceil(4 * rayon::current_num_threads().max(1)).clamp(16, 256)
}

/// `run` over the entries of a round, in chunks of [`chunk_len`] in parallel on the current
/// pool, the longest propagations first (`len` of an entry, e.g. its TOF): a call of the batched
/// integrator refills its lanes from its entries in order, so long ones first leave short ones
/// for the lanes' drain at its end, and the chunks of long entries start first on the pool.
/// Results come back in entry order and do not depend on the grouping (lanes never mix).
pub(crate) fn longest_first<T: Clone + Sync, U: Send>(
    entries: &[T],
    len: impl Fn(&T) -> f64,
    run: impl Fn(&[T]) -> Vec<U> + Sync,
) -> Vec<U> {
    let mut order: Vec<usize> = (0..entries.len()).collect();
    order.sort_by(|&a, &b| len(&entries[b]).total_cmp(&len(&entries[a])).then(a.cmp(&b)));
    let sorted: Vec<T> = order.iter().map(|&k| entries[k].clone()).collect();
    let out: Vec<U> = sorted.par_chunks(chunk_len(sorted.len()).max(1)).flat_map_iter(&run).collect();
    let mut slots: Vec<Option<U>> = (0..entries.len()).map(|_| None).collect();
    for (k, u) in order.into_iter().zip(out) {
        slots[k] = Some(u);
    }
    slots.into_iter().map(|u| u.expect("one result per entry")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pools_have_the_size_asked_for_and_refuse_too_many() {
        assert_eq!(on_pool(Some(3), rayon::current_num_threads).unwrap(), 3);
        assert_eq!(pool(2, "t").unwrap().current_num_threads(), 2);
        assert_eq!(pool(MAX_THREADS + 1, "t").unwrap_err(), PoolError::TooMany { threads: MAX_THREADS + 1 });
        assert_eq!(on_pool(None, || 7).unwrap(), 7);
        let squares = on_pool(Some(4), || par_map_indices(1000, |i| i * i)).unwrap();
        assert_eq!(squares, (0..1000).map(|i| i * i).collect::<Vec<_>>());
    }
}
