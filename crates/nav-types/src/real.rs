//! The scalar the navigation math is generic over.
//!
//! The pose solver and the filter are written once, over `T: Real`, and instantiated in
//! single precision on the flight part (the Cortex-M4F's FPU is single precision only;
//! double precision there runs in software at about 40x the cost, issue 16) and in double
//! precision where a reference is wanted (the SIL's precision comparison, ground
//! analysis). `Real` adds to nalgebra's `RealField` only what the flight code needs and
//! `RealField` does not give cheaply:
//!
//! - explicit, named conversions to and from `f64`, so every narrowing of a configured
//!   constant or a telemetry value is visible at its call site;
//! - [`Real::fpu_sqrt`], a square root that uses the FPU's `vsqrt.f32` on ARM hard-float
//!   targets: `libm::sqrtf`, which nalgebra's `sqrt` calls in `no_std`, is a software
//!   routine on ARM (libm has no ARM intrinsics), roughly 20x the instructions.
//!
//! - the transcendental functions as `portable_*`: always the `libm` crate's, never the
//!   platform's. nalgebra's `sin`, `atan`... call std's (the host C library) whenever any
//!   crate in the build enables its `std` feature, and libm's otherwise, so the same code
//!   would give different bits on the host and on the flight part; the processor-in-the-
//!   loop run compares their telemetry bit for bit. (`sqrt` and `abs` are exact in IEEE
//!   754, so every implementation agrees on them.)
//!
//! Where a computation needs double precision whatever the flight scalar is (for example
//! accumulating long sums), it says so by using `f64` explicitly, not `T`.

use nalgebra::{RealField, SVector};

/// A floating-point scalar the navigation math runs in: `f32` (flight) or `f64`.
pub trait Real: RealField + Copy + Default + core::fmt::Debug + Send + Sync + 'static {
    /// The type's name, for reports and test messages ("f32" or "f64").
    const NAME: &'static str;

    /// `x` in this precision, rounded to nearest (exact for `f64`).
    fn of(x: f64) -> Self;

    /// This value widened to `f64` (exact).
    fn widen(self) -> f64;

    /// The square root, on the FPU where the part has one for this precision; NaN for
    /// negative input, as `sqrt` everywhere.
    fn fpu_sqrt(self) -> Self;

    /// Sine (libm's: the same bits on every machine).
    fn portable_sin(self) -> Self;
    /// Cosine (libm's).
    fn portable_cos(self) -> Self;
    /// Sine and cosine together (libm's).
    fn portable_sin_cos(self) -> (Self, Self);
    /// Tangent (libm's).
    fn portable_tan(self) -> Self;
    /// Arc tangent (libm's).
    fn portable_atan(self) -> Self;
    /// Four-quadrant arc tangent of `self / x` (libm's).
    fn portable_atan2(self, x: Self) -> Self;
    /// Arc cosine (libm's).
    fn portable_acos(self) -> Self;
    /// Exponential (libm's).
    fn portable_exp(self) -> Self;
    /// Natural logarithm (libm's).
    fn portable_ln(self) -> Self;

    /// Radians to degrees: `self * (180 / π)`, the constant rounded once to this
    /// precision (the same bits as `f64::to_degrees` in double precision).
    #[inline]
    fn to_deg(self) -> Self {
        self * Self::of(180.0 / core::f64::consts::PI)
    }

    /// Degrees to radians: `self * (π / 180)` (the same bits as `f64::to_radians`).
    #[inline]
    fn to_rad(self) -> Self {
        self * Self::of(core::f64::consts::PI / 180.0)
    }
}

/// The Euclidean norm of a vector by [`Real::fpu_sqrt`]: nalgebra's `norm` calls the
/// scalar's `sqrt`, which is libm's software routine on the flight part. The same bits as
/// `norm` (both are the correctly rounded root of `norm_squared`).
#[inline]
pub fn fpu_norm<T: Real, const N: usize>(v: &SVector<T, N>) -> T {
    v.norm_squared().fpu_sqrt()
}

/// `v / |v|` with [`fpu_norm`], and the norm.
#[inline]
pub fn fpu_normalize<T: Real, const N: usize>(v: &SVector<T, N>) -> (SVector<T, N>, T) {
    let n = fpu_norm(v);
    (v / n, n)
}

/// The `portable_*` methods of [`Real`] for one precision, each the libm function named in
/// the same order as the trait declares them.
macro_rules! portable_from_libm {
    ($sin:ident, $cos:ident, $sincos:ident, $tan:ident, $atan:ident, $atan2:ident,
     $acos:ident, $exp:ident, $ln:ident) => {
        #[inline]
        fn portable_sin(self) -> Self {
            libm::$sin(self)
        }
        #[inline]
        fn portable_cos(self) -> Self {
            libm::$cos(self)
        }
        #[inline]
        fn portable_sin_cos(self) -> (Self, Self) {
            libm::$sincos(self)
        }
        #[inline]
        fn portable_tan(self) -> Self {
            libm::$tan(self)
        }
        #[inline]
        fn portable_atan(self) -> Self {
            libm::$atan(self)
        }
        #[inline]
        fn portable_atan2(self, x: Self) -> Self {
            libm::$atan2(self, x)
        }
        #[inline]
        fn portable_acos(self) -> Self {
            libm::$acos(self)
        }
        #[inline]
        fn portable_exp(self) -> Self {
            libm::$exp(self)
        }
        #[inline]
        fn portable_ln(self) -> Self {
            libm::$ln(self)
        }
    };
}

impl Real for f64 {
    const NAME: &'static str = "f64";

    #[inline]
    fn of(x: f64) -> Self {
        x
    }

    #[inline]
    fn widen(self) -> f64 {
        self
    }

    /// `libm::sqrt`: the Cortex-M4F has no double-precision FPU, and LLVM already lowers
    /// libm's `sqrt` to the instruction on hosts that have one.
    #[inline]
    fn fpu_sqrt(self) -> Self {
        libm::sqrt(self)
    }

    portable_from_libm!(sin, cos, sincos, tan, atan, atan2, acos, exp, log);
}

impl Real for f32 {
    const NAME: &'static str = "f32";

    #[inline]
    #[allow(clippy::cast_possible_truncation)] // the narrowing this trait exists to name
    fn of(x: f64) -> Self {
        x as f32
    }

    #[inline]
    fn widen(self) -> f64 {
        f64::from(self)
    }

    #[inline]
    fn fpu_sqrt(self) -> Self {
        sqrt_f32(self)
    }

    portable_from_libm!(sinf, cosf, sincosf, tanf, atanf, atan2f, acosf, expf, logf);
}

/// Single-precision square root by the VFP's `vsqrt.f32` (ARM hard-float ABI: every such
/// target has at least a single-precision VFP).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline]
#[allow(unsafe_code)]
fn sqrt_f32(x: f32) -> f32 {
    let root_bits: u32;
    // SAFETY: the instructions read and write only `s0` and three core registers the
    // compiler allocates; `s0` is saved in a core register and restored before the block
    // ends, so no FPU state the compiler relies on changes. No memory or stack is touched.
    // (`s0` is named explicitly because rustc offers the `sreg` operand class only with
    // the double-precision `vfp2` feature, which the Cortex-M4F lacks.)
    unsafe {
        core::arch::asm!(
            "vmov {saved}, s0",
            "vmov s0, {x}",
            "vsqrt.f32 s0, s0",
            "vmov {root}, s0",
            "vmov s0, {saved}",
            x = in(reg) x.to_bits(),
            root = lateout(reg) root_bits,
            saved = out(reg) _,
            options(pure, nomem, nostack),
        );
    }
    f32::from_bits(root_bits)
}

/// Single-precision square root where no VFP is known: libm (hosts lower it to their own
/// instruction).
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline]
fn sqrt_f32(x: f32) -> f32 {
    libm::sqrtf(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_sqrt<T: Real>() {
        for x in [0.0, 1e-30, 0.25, 1.0, 2.0, 1234.5, 3.0e30] {
            let t = T::of(x);
            let root = t.fpu_sqrt();
            // Correctly rounded: the root squared returns x within one rounding of x.
            let back = (root * root).widen();
            let eps = T::default_epsilon().widen();
            assert!(
                (back - t.widen()).abs() <= 2.0 * eps * t.widen(),
                "{}: sqrt({x})^2 = {back}",
                T::NAME
            );
        }
        assert!(T::of(-1.0).fpu_sqrt().widen().is_nan());
    }

    #[test]
    fn square_roots_are_correctly_rounded_in_both_precisions() {
        check_sqrt::<f32>();
        check_sqrt::<f64>();
    }

    #[test]
    fn portable_functions_are_libms() {
        // Bit for bit, whatever std the host links.
        for x in [0.1_f64, 0.7, 2.5] {
            assert_eq!(x.portable_sin().to_bits(), libm::sin(x).to_bits());
            assert_eq!(
                x.portable_atan2(0.3).to_bits(),
                libm::atan2(x, 0.3).to_bits()
            );
            let xf = <f32 as Real>::of(x);
            assert_eq!(xf.portable_cos().to_bits(), libm::cosf(xf).to_bits());
            assert_eq!(xf.portable_ln().to_bits(), libm::logf(xf).to_bits());
        }
    }

    #[test]
    fn degrees_and_norms_match_the_std_functions_in_double_precision() {
        for x in [0.1_f64, -2.5, 3.0e-5, 1.0e3] {
            assert_eq!(x.to_deg().to_bits(), x.to_degrees().to_bits());
            assert_eq!(Real::to_rad(x).to_bits(), x.to_radians().to_bits());
            let v = nalgebra::Vector3::new(x, 0.3, -1.7);
            assert_eq!(fpu_norm(&v).to_bits(), v.norm().to_bits());
            let vf = v.map(<f32 as Real>::of);
            assert_eq!(fpu_norm(&vf).to_bits(), vf.norm().to_bits());
        }
    }

    #[test]
    fn conversions_round_to_nearest_and_widen_exactly() {
        assert_eq!(<f64 as Real>::of(0.1), 0.1);
        assert_eq!(<f32 as Real>::of(0.1), 0.1_f32);
        assert_eq!(0.1_f32.widen(), f64::from(0.1_f32));
        assert_eq!(<f32 as Real>::of(1e300), f32::INFINITY);
    }
}
