//! Hot elementwise loops compiled for the widest vectors the CPU has. The baseline x86-64 build
//! targets SSE2 (4 lanes); [`wide`] runs a closure inside a function compiled for AVX-512 or
//! AVX2, chosen once at run time. The arithmetic is the same, so the bits are too (Rust never
//! fuses or reorders float operations on its own).

#![allow(unsafe_code)]

/// Runs `f` compiled for AVX-512F or AVX2 + FMA where the CPU has them (the closure is inlined
/// into a function with those target features), else as built.
#[inline(always)]
pub(crate) fn wide<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { avx512(f) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            return unsafe { avx2(f) };
        }
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}
