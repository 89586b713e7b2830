//! A small pool of helper threads for splitting one matrix product into parts, and [`join`] for
//! two independent pieces of work (twin critics). A helper spins
//! for about a millisecond waiting for the next part (the products of one update come that close
//! together), then parks, so an idle pool costs nothing. Starting a thread per product would cost
//! more than the product on some machines (0.15–4 ms on a shared VM).

#![allow(unsafe_code)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::Thread;
use std::time::{Duration, Instant};

const IDLE: usize = 0;
const POSTED: usize = 1;
const DONE: usize = 2;
const PANICKED: usize = 3;

/// How long an idle helper spins before it parks.
const SPIN: Duration = Duration::from_millis(1);

/// A part to run: a type-erased `&dyn Fn(usize) + Sync` that outlives the call (see `run`).
#[derive(Clone, Copy)]
struct Job(*const (dyn Fn(usize) + Sync + 'static));

// SAFETY: the pointee is `Sync`, and `run` keeps it alive until every helper is done with it.
unsafe impl Send for Job {}

struct Slot {
    state: AtomicUsize,
    job: Mutex<Option<(Job, usize)>>,
    thread: OnceLock<Thread>,
}

impl Slot {
    fn work(&self) {
        loop {
            let start = Instant::now();
            let mut spins = 0u32;
            while self.state.load(Ordering::Acquire) != POSTED {
                spins = spins.wrapping_add(1);
                if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
                    std::hint::spin_loop();
                } else {
                    // A park token left by `run` makes this return at once: no wake-up is lost.
                    std::thread::park();
                }
            }
            let Some((job, part)) = self.job.lock().map_or(None, |mut j| j.take()) else {
                self.state.store(PANICKED, Ordering::Release);
                continue;
            };
            // SAFETY: `run` posted this job and waits for DONE before its borrow ends.
            let ok = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)(part) })).is_ok();
            self.state
                .store(if ok { DONE } else { PANICKED }, Ordering::Release);
        }
    }
}

fn helpers() -> &'static Mutex<Vec<Arc<Slot>>> {
    static HELPERS: OnceLock<Mutex<Vec<Arc<Slot>>>> = OnceLock::new();
    HELPERS.get_or_init(|| Mutex::new(Vec::new()))
}

/// Runs `f(0)`, …, `f(parts - 1)`, part 0 on the calling thread and the others on helpers, and
/// returns when all are done. If the pool is busy (another thread is running parts) or a helper
/// cannot be started, the parts run one after another on the calling thread instead.
pub(crate) fn run(parts: usize, f: &(dyn Fn(usize) + Sync)) {
    let serial = || (0..parts).for_each(f);
    if parts <= 1 {
        return serial();
    }
    let Ok(mut slots) = helpers().try_lock() else {
        return serial();
    };
    while slots.len() < parts - 1 {
        let slot = Arc::new(Slot {
            state: AtomicUsize::new(IDLE),
            job: Mutex::new(None),
            thread: OnceLock::new(),
        });
        let worker = Arc::clone(&slot);
        let Ok(handle) = std::thread::Builder::new()
            .name("veer-gemm".into())
            .spawn(move || worker.work())
        else {
            drop(slots);
            return serial();
        };
        let _ = slot.thread.set(handle.thread().clone());
        slots.push(slot);
    }
    // SAFETY: only the lifetime is erased; this function does not return before every helper
    // has finished with `f` (each slot is waited for below, panics included).
    let job = Job(unsafe {
        std::mem::transmute::<&(dyn Fn(usize) + Sync), &'static (dyn Fn(usize) + Sync)>(f)
    });
    for (i, slot) in slots.iter().take(parts - 1).enumerate() {
        if let Ok(mut j) = slot.job.lock() {
            *j = Some((job, i + 1));
        }
        slot.state.store(POSTED, Ordering::Release);
        if let Some(t) = slot.thread.get() {
            t.unpark();
        }
    }
    let mine = catch_unwind(AssertUnwindSafe(|| f(0)));
    let mut helper_panicked = false;
    for slot in slots.iter().take(parts - 1) {
        let mut spins = 0u32;
        let state = loop {
            match slot.state.load(Ordering::Acquire) {
                POSTED => {
                    spins = spins.wrapping_add(1);
                    if spins.is_multiple_of(1024) {
                        std::thread::yield_now();
                    } else {
                        std::hint::spin_loop();
                    }
                }
                s => break s,
            }
        };
        helper_panicked |= state == PANICKED;
        slot.state.store(IDLE, Ordering::Release);
    }
    drop(slots);
    if let Err(p) = mine {
        std::panic::resume_unwind(p);
    }
    assert!(!helper_panicked, "a part of a parallel product panicked");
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
    use std::sync::atomic::AtomicU64;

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
