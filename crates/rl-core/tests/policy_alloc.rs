//! `ActorPolicy::act_into` allocates nothing: counted by a global allocator around many calls.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use veer_rl::BoxSpace;
use veer_rl::policy::{ActorHead, ActorPolicy, Layer};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, counting.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract is forwarded unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn layer(in_dim: usize, out_dim: usize, seed: f32) -> Layer {
    Layer {
        weight: (0..in_dim * out_dim)
            .map(|i| ((i as f32 * 0.37 + seed).sin()) * 0.1)
            .collect(),
        bias: (0..out_dim)
            .map(|i| (i as f32 * 0.11).cos() * 0.01)
            .collect(),
        in_dim,
        out_dim,
    }
}

#[test]
fn acting_allocates_nothing() {
    let (obs_dim, act_dim) = (41, 7);
    let mut policy = ActorPolicy::new(
        "sac",
        ActorHead::MeanLogStd,
        vec![
            layer(obs_dim, 256, 0.0),
            layer(256, 256, 1.0),
            layer(256, 2 * act_dim, 2.0),
        ],
        BoxSpace::uniform(obs_dim, -10.0, 10.0).unwrap(),
        BoxSpace::uniform(act_dim, -2.0, 2.0).unwrap(),
    )
    .unwrap();
    let obs: Vec<f32> = (0..obs_dim).map(|i| (i as f32 * 0.3).sin()).collect();
    let mut out = vec![0.0f32; act_dim];
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..1000 {
        policy.act_into(&obs, &mut out).unwrap();
        policy.act_normalized_into(&obs, &mut out).unwrap();
    }
    let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(during, 0, "{during} allocations in 2000 calls");
    assert!(out.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
}
