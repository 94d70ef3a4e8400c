//! Which vector instruction set the hot loops (GP prediction, RBF policy) run with.
//!
//! The loops are written once, in plain Rust over particles, and compiled several
//! times: as is, for AVX2 + FMA, and for AVX-512. The widest version the CPU supports
//! is chosen at run time, so one binary is portable and still uses the CPU it runs on.
//! The versions compute the same operations in the same order (the loops are
//! vectorised across independent particles, and no version contracts `a·b + c` into a
//! fused multiply-add on its own), so their results are bit-identical; the tests of
//! each kernel compare them.
//!
//! [`set_max_level`] caps the choice for the whole process (`ebpilco bench … --simd`
//! compares the versions side by side).
//!
//! ```
//! use ebpilco_api::simd::{self, SimdLevel};
//!
//! let widest = simd::detected();
//! simd::set_max_level(SimdLevel::Scalar);
//! assert_eq!(simd::active(), SimdLevel::Scalar);
//! simd::set_max_level(SimdLevel::Avx512);
//! assert_eq!(simd::active(), widest);
//! ```

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU8, Ordering};

/// A vector instruction set, narrowest first (so levels compare by width).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdLevel {
    /// The baseline of the target (SSE2 on x86-64): what any CPU of the target runs.
    Scalar,
    /// AVX2 with FMA: four `f64` lanes.
    Avx2,
    /// AVX-512 (F, with AVX2 and FMA): eight `f64` lanes.
    Avx512,
}

impl SimdLevel {
    /// Every level, narrowest first.
    pub const ALL: [SimdLevel; 3] = [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512];

    /// The level's name as the command line spells it: `scalar`, `avx2`, `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            SimdLevel::Scalar => "scalar",
            SimdLevel::Avx2 => "avx2",
            SimdLevel::Avx512 => "avx512",
        }
    }

    /// The level named `name` (as [`SimdLevel::name`] spells it).
    pub fn from_name(name: &str) -> Option<SimdLevel> {
        SimdLevel::ALL.into_iter().find(|l| l.name() == name)
    }
}

impl std::fmt::Display for SimdLevel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The widest level this CPU supports (detected once).
pub fn detected() -> SimdLevel {
    static DETECTED: OnceLock<SimdLevel> = OnceLock::new();
    *DETECTED.get_or_init(detect)
}

#[cfg(target_arch = "x86_64")]
fn detect() -> SimdLevel {
    let avx2 = std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    if avx2 && std::arch::is_x86_feature_detected!("avx512f") {
        SimdLevel::Avx512
    } else if avx2 {
        SimdLevel::Avx2
    } else {
        SimdLevel::Scalar
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> SimdLevel {
    SimdLevel::Scalar
}

static MAX_LEVEL: AtomicU8 = AtomicU8::new(SimdLevel::Avx512 as u8);

/// Caps the level the kernels may use, for the whole process, from now on (the
/// default is no cap: the widest the CPU supports).
pub fn set_max_level(level: SimdLevel) {
    MAX_LEVEL.store(level as u8, Ordering::Relaxed);
}

/// The level the kernels use now: the widest the CPU supports, within
/// [`set_max_level`]'s cap.
#[inline]
pub fn active() -> SimdLevel {
    let cap = match MAX_LEVEL.load(Ordering::Relaxed) {
        0 => SimdLevel::Scalar,
        1 => SimdLevel::Avx2,
        _ => SimdLevel::Avx512,
    };
    detected().min(cap)
}

/// Defines a function whose body is compiled once per level and run at the
/// [`active`] one. The body should call `#[inline(always)]` code, so the loops inside
/// are compiled for each level too (a call that is not inlined runs at the baseline).
///
/// ```
/// #[inline(always)]
/// fn scale_impl(x: &mut [f64], a: f64) {
///     for v in x.iter_mut() {
///         *v *= a;
///     }
/// }
/// ebpilco_api::simd_kernel! {
///     /// `x *= a`, vectorised for the CPU.
///     fn scale(x: &mut [f64], a: f64) { scale_impl(x, a) }
/// }
/// let mut x = vec![1.0; 100];
/// scale(&mut x, 2.0);
/// assert!(x.iter().all(|&v| v == 2.0));
/// ```
#[macro_export]
macro_rules! simd_kernel {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $(-> $ret:ty)? { $($body:tt)* }) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? { $($body)* }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? { $($body)* }
                match $crate::simd::active() {
                    // SAFETY: `active` never exceeds what the CPU supports.
                    $crate::simd::SimdLevel::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above.
                    $crate::simd::SimdLevel::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::simd::SimdLevel::Scalar => {}
                }
            }
            $($body)*
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_levels_order_by_width() {
        for l in SimdLevel::ALL {
            assert_eq!(SimdLevel::from_name(l.name()), Some(l));
        }
        assert_eq!(SimdLevel::from_name("sse"), None);
        assert!(SimdLevel::Scalar < SimdLevel::Avx2 && SimdLevel::Avx2 < SimdLevel::Avx512);
    }
}
