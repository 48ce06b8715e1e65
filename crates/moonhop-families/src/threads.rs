//! The one place that builds rayon thread pools (builds, validations, the binding's calls).
//!
//! Results never depend on the pool's size: work is a list in a fixed order, mapped with
//! `par_iter` and collected in that order (the crate docs).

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
    use rayon::prelude::*;
    (0..n).into_par_iter().map(f).collect()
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
