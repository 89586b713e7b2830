//! [`Team`]: threads for short jobs split in parts, the caller's thread doing part 0. The
//! vectorised environment steps its copies on one, and the networks' large matrix products
//! are split over another ([`crate::join`]).
//!
//! A batch step of 64 copies takes tens of microseconds, and waking a thread pool for it
//! (rayon's `install`: the job queued, a worker woken, the caller woken when it ends) costs
//! about 10 µs on a 2-core VM. Here the workers spin for a while after each job, so the next job
//! of a steady loop is handed over through one atomic (well under 1 µs), and park when none
//! comes; the caller spins while it waits for the last part.

#![allow(unsafe_code)]

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long a worker of [`Team::new`] spins for the next job before it parks.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(200);

/// A job: part `i` of it is `f(i)`.
type Job<'a> = dyn Fn(usize) + Sync + 'a;

/// `threads - 1` worker threads and the caller's: [`Team::run`] runs part `i` of a job on
/// thread `i`, part 0 on the caller, and returns when every part has.
pub struct Team {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Team")
            .field("threads", &self.threads())
            .finish()
    }
}

struct Shared {
    /// Bumped by the caller for each job (and to stop).
    generation: AtomicU64,
    /// Workers done with the current job.
    finished: AtomicUsize,
    panicked: AtomicBool,
    stop: AtomicBool,
    /// How long an idle worker spins before it parks.
    spin: Duration,
    /// The current job, written by the caller only while no worker runs one.
    job: UnsafeCell<Option<*const Job<'static>>>,
}

// SAFETY: `job` is written by `Team::run` (which takes `&mut Team`, so one at a time) before it
// publishes the job with a release store of `generation`, and read by the workers after an
// acquire load of it; it is not written again before every worker has reported `finished`.
unsafe impl Sync for Shared {}
// SAFETY: the pointer in `job` is only dereferenced under the protocol above.
unsafe impl Send for Shared {}

impl Team {
    /// A team of `threads` (at least 1; the caller's thread is one of them) whose workers spin
    /// [`DEFAULT_SPIN`] for the next job.
    pub fn new(threads: usize) -> std::io::Result<Team> {
        Team::with_spin(threads, DEFAULT_SPIN)
    }

    /// A team of `threads` whose idle workers spin for `spin` before they park.
    pub fn with_spin(threads: usize, spin: Duration) -> std::io::Result<Team> {
        let shared = Arc::new(Shared {
            generation: AtomicU64::new(0),
            finished: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            spin,
            job: UnsafeCell::new(None),
        });
        let workers = (1..threads.max(1))
            .map(|i| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("veer-team-{i}"))
                    .spawn(move || worker(&shared, i))
            })
            .collect::<std::io::Result<Vec<_>>>()?;
        Ok(Team { shared, workers })
    }

    /// Threads, the caller's included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Runs `f(0)` on this thread and `f(1)` .. `f(threads - 1)` on the workers, and returns
    /// when all have. A part that panics panics here, after every part has ended; the team
    /// goes on working.
    pub fn run(&mut self, f: &Job<'_>) {
        if self.workers.is_empty() {
            f(0);
            return;
        }
        let s = &*self.shared;
        // SAFETY: only the lifetime is erased. The workers use the pointer only for this job,
        // and this function neither returns nor unwinds before every worker has finished it
        // (`Wait` waits in its destructor).
        let job: *const Job<'static> = unsafe { std::mem::transmute::<&Job<'_>, &Job<'static>>(f) };
        // SAFETY: no worker is running a job (the last `run` waited for all), see `Shared`.
        unsafe { *s.job.get() = Some(job) };
        s.finished.store(0, Ordering::Relaxed);
        s.generation.fetch_add(1, Ordering::Release);
        for w in &self.workers {
            w.thread().unpark();
        }
        let wait = Wait(s, self.workers.len());
        let mine = catch_unwind(AssertUnwindSafe(|| f(0)));
        drop(wait);
        // Cleared whatever happened to part 0, so that the next job starts clean.
        let theirs = s.panicked.swap(false, Ordering::Relaxed);
        if let Err(p) = mine {
            std::panic::resume_unwind(p);
        }
        assert!(!theirs, "a part of the job panicked on a worker thread");
    }
}

/// Waits, when dropped, until its count of workers have finished the current job.
struct Wait<'a>(&'a Shared, usize);

impl Drop for Wait<'_> {
    fn drop(&mut self) {
        let start = Instant::now();
        let mut k = 0u32;
        while self.0.finished.load(Ordering::Acquire) < self.1 {
            k = k.wrapping_add(1);
            if k.is_multiple_of(256) && start.elapsed() > self.0.spin {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.generation.fetch_add(1, Ordering::Release);
        for w in self.workers.drain(..) {
            w.thread().unpark();
            let _ = w.join();
        }
    }
}

fn worker(s: &Shared, part: usize) {
    let mut seen = 0;
    loop {
        let start = Instant::now();
        let mut k = 0u32;
        loop {
            let g = s.generation.load(Ordering::Acquire);
            if g != seen {
                seen = g;
                break;
            }
            k = k.wrapping_add(1);
            if k.is_multiple_of(256) && start.elapsed() > s.spin {
                // `unpark` before `park` makes it return at once: no job is missed
                std::thread::park();
            } else {
                std::hint::spin_loop();
            }
        }
        if s.stop.load(Ordering::Relaxed) {
            return;
        }
        // SAFETY: published by `Team::run` before `generation`, valid until we report below.
        let job = unsafe { (*s.job.get()).map(|j| &*j) };
        if let Some(f) = job
            && catch_unwind(AssertUnwindSafe(|| f(part))).is_err()
        {
            s.panicked.store(true, Ordering::Relaxed);
        }
        s.finished.fetch_add(1, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn every_part_runs_once_per_job() {
        for threads in [1, 2, 3] {
            let mut team = Team::new(threads).unwrap();
            assert_eq!(team.threads(), threads);
            let counts: Vec<Mutex<usize>> = (0..threads).map(|_| Mutex::new(0)).collect();
            for _ in 0..1000 {
                team.run(&|i| *counts[i].lock().unwrap() += 1);
            }
            assert!(counts.iter().all(|c| *c.lock().unwrap() == 1000));
        }
    }

    #[test]
    fn a_workers_panic_reaches_the_caller_and_the_team_goes_on() {
        let mut team = Team::new(2).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(&|i| assert!(i == 0, "part {i}"));
        }));
        assert!(r.is_err());
        let ran = AtomicUsize::new(0);
        team.run(&|_| {
            ran.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(ran.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn when_the_caller_and_a_worker_both_panic_the_next_job_runs_clean() {
        let mut team = Team::new(2).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(&|i| panic!("part {i}"));
        }));
        assert!(r.is_err());
        let ran = AtomicUsize::new(0);
        // the worker's panic flag must not outlive the job it was raised in
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(&|_| {
                ran.fetch_add(1, Ordering::Relaxed);
            })
        }));
        assert!(r.is_ok());
        assert_eq!(ran.load(Ordering::Relaxed), 2);
    }
}
