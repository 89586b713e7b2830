//! A small pool of helper threads for splitting one matrix product into parts, and [`join`] for
//! two independent pieces of work (twin critics). A helper spins
//! for about a millisecond waiting for the next part (the products of one update come that close
//! together), then parks, so an idle pool costs nothing. Starting a thread per product would cost
//! more than the product on some machines (0.15–4 ms on a shared VM).

use std::sync::{Mutex, OnceLock};
use std::time::Duration;

use crate::team::Team;

/// How long an idle helper spins before it parks.
const SPIN: Duration = Duration::from_millis(1);

/// The helpers: a [`Team`], grown when a job has more parts than it has threads.
fn helpers() -> &'static Mutex<Option<Team>> {
    static HELPERS: OnceLock<Mutex<Option<Team>>> = OnceLock::new();
    HELPERS.get_or_init(|| Mutex::new(None))
}

/// Runs `f(0)`, …, `f(parts - 1)`, part 0 on the calling thread and the others on helpers, and
/// returns when all are done. If the pool is busy (another thread is running parts) or a helper
/// cannot be started, the parts run one after another on the calling thread instead.
pub(crate) fn run(parts: usize, f: &(dyn Fn(usize) + Sync)) {
    let serial = || (0..parts).for_each(f);
    if parts <= 1 {
        return serial();
    }
    let Ok(mut team) = helpers().try_lock() else {
        return serial();
    };
    if team.as_ref().is_none_or(|t| t.threads() < parts) {
        // the old team's workers end before the new one's start
        *team = None;
        match Team::with_spin(parts, SPIN) {
            Ok(t) => *team = Some(t),
            Err(_) => return serial(),
        }
    }
    let Some(team) = team.as_mut() else {
        return serial();
    };
    team.run(&|i| {
        if i < parts {
            f(i);
        }
    });
}

fn take<T>(m: &Mutex<Option<T>>) -> Option<T> {
    m.lock().unwrap_or_else(|e| e.into_inner()).take()
}

fn put<T>(m: &Mutex<Option<T>>, v: T) {
    *m.lock().unwrap_or_else(|e| e.into_inner()) = Some(v);
}

/// Runs `a` on the calling thread and `b` on a helper at the same time when
/// [`crate::num_threads`] is above one (and no other thread is using the helpers), else one after
/// the other; returns both results. For independent work such as twin critics: inside `a` and
/// `b` the matrix products run on one thread each, so the bits are the same either way.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if crate::num_threads() < 2 {
        return (a(), b());
    }
    let tasks = (Mutex::new(Some(a)), Mutex::new(Some(b)));
    let results: (Mutex<Option<RA>>, Mutex<Option<RB>>) = (Mutex::new(None), Mutex::new(None));
    run(2, &|i| {
        if i == 0 {
            if let Some(a) = take(&tasks.0) {
                put(&results.0, a());
            }
        } else if let Some(b) = take(&tasks.1) {
            put(&results.1, b());
        }
    });
    let ra = take(&results.0);
    let rb = take(&results.1);
    match (ra, rb) {
        (Some(ra), Some(rb)) => (ra, rb),
        // `run` runs every part (on the caller if no helper is free) or panics
        _ => unreachable!("join: a part did not run"),
    }
}

#[cfg(test)]
mod tests {
    use std::panic::catch_unwind;
    use std::sync::atomic::{AtomicU64, Ordering};

    use super::*;

    #[test]
    fn join_returns_both_results() {
        let (a, b) = join(|| (0..1000u64).sum::<u64>(), || "b".to_string());
        assert_eq!((a, b.as_str()), (499_500, "b"));
    }

    #[test]
    fn every_part_runs_once() {
        for parts in [1, 2, 3, 5] {
            for _ in 0..50 {
                let hits: Vec<AtomicU64> = (0..parts).map(|_| AtomicU64::new(0)).collect();
                run(parts, &|i| {
                    hits[i].fetch_add(1, Ordering::Relaxed);
                });
                assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
            }
        }
    }

    #[test]
    fn a_panicking_part_panics_the_caller_and_the_pool_still_works() {
        let r = catch_unwind(|| run(2, &|i| assert!(i != 1, "part 1 fails")));
        assert!(r.is_err());
        let hits = AtomicU64::new(0);
        run(2, &|_| {
            hits.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(hits.load(Ordering::Relaxed), 2);
    }
}
