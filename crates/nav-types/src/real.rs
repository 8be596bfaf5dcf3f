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

use nalgebra::{Cholesky, Const, RealField, SMatrix, SVector};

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

/// The Cholesky factor of a symmetric positive definite `m` (its lower triangle read), by
/// [`Real::fpu_sqrt`]; `None` when a pivot is zero, negative or NaN. nalgebra's
/// `cholesky()` takes its square roots by the scalar's `sqrt`, libm's software routine on
/// the flight part; this is its recurrence (`Cholesky::new`) step for step, so the factor
/// has the same bits, with the FPU's root.
pub fn fpu_cholesky<T: Real, const D: usize>(
    mut m: SMatrix<T, D, D>,
) -> Option<Cholesky<T, Const<D>>> {
    // Column-major storage: column j is the j-th run of D entries.
    let data = m.as_mut_slice();
    for j in 0..D {
        let (done, rest) = data.split_at_mut(j * D);
        let col_j = rest.chunks_exact_mut(D).next()?;
        for col_k in done.chunks_exact(D) {
            // Column j, rows j.., minus L[j,k] times column k (nalgebra's `axpy`).
            let factor = col_k.get(j).copied().unwrap_or_else(T::zero);
            for (a, b) in col_j.iter_mut().zip(col_k.iter()).skip(j) {
                *a = -factor * *b + *a;
            }
        }
        let mut below = col_j.iter_mut().skip(j);
        let pivot = below.next()?;
        // Zero, negative and NaN pivots refused, as nalgebra's `try_sqrt` refuses them.
        if (*pivot).partial_cmp(&T::zero()) != Some(core::cmp::Ordering::Greater) {
            return None;
        }
        let root = pivot.fpu_sqrt();
        *pivot = root;
        for v in below {
            *v /= root;
        }
    }
    Some(Cholesky::pack_dirty(m))
}

/// The `portable_*` methods of [`Real`] for one precision, each the libm function named in
/// the same order as the trait declares them.
macro_rules! portable_from_libm {
    ($sin:path, $cos:path, $sincos:path, $tan:path, $atan:path, $atan2:path,
     $acos:path, $exp:path, $ln:path) => {
        #[inline]
        fn portable_sin(self) -> Self {
            $sin(self)
        }
        #[inline]
        fn portable_cos(self) -> Self {
            $cos(self)
        }
        #[inline]
        fn portable_sin_cos(self) -> (Self, Self) {
            $sincos(self)
        }
        #[inline]
        fn portable_tan(self) -> Self {
            $tan(self)
        }
        #[inline]
        fn portable_atan(self) -> Self {
            $atan(self)
        }
        #[inline]
        fn portable_atan2(self, x: Self) -> Self {
            $atan2(self, x)
        }
        #[inline]
        fn portable_acos(self) -> Self {
            $acos(self)
        }
        #[inline]
        fn portable_exp(self) -> Self {
            $exp(self)
        }
        #[inline]
        fn portable_ln(self) -> Self {
            $ln(self)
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

    portable_from_libm!(
        libm::sin,
        libm::cos,
        libm::sincos,
        libm::tan,
        libm::atan,
        libm::atan2,
        libm::acos,
        libm::exp,
        libm::log
    );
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

    portable_from_libm!(
        libm::sinf,
        libm::cosf,
        libm::sincosf,
        libm::tanf,
        libm::atanf,
        libm::atan2f,
        acos_f32,
        libm::expf,
        libm::logf
    );
}

/// `libm::acosf` with its square root on the FPU: the same algorithm and constants (FreeBSD's
/// `e_acosf.c`, Sun Microsystems 1993, as the `libm` crate ports it), so the same bits, as
/// its only square root is correctly rounded either way. libm's calls its software `sqrtf`,
/// about a hundred instructions on the flight part, for every |x| >= 0.5: the forward
/// model's incidence angles (eq 5.18) are all there, several hundred a cycle.
fn acos_f32(x: f32) -> f32 {
    // libm's constants, by their bits.
    const PIO2_HI: f32 = f32::from_bits(0x3fc90fda);
    const PIO2_LO: f32 = f32::from_bits(0x33a22168);
    const P_S0: f32 = f32::from_bits(0x3e2aaa75);
    const P_S1: f32 = f32::from_bits(0xbd2f13ba);
    const P_S2: f32 = f32::from_bits(0xbc0dd36b);
    const Q_S1: f32 = f32::from_bits(0xbf34e5ae);
    let r = |z: f32| {
        let p = z * (P_S0 + z * (P_S1 + z * P_S2));
        let q = 1.0 + z * Q_S1;
        p / q
    };
    let x1p_120 = f32::from_bits(0x0380_0000); // 2^-120
    let hx = x.to_bits();
    let ix = hx & 0x7fff_ffff;
    if ix >= 0x3f80_0000 {
        // |x| >= 1 or NaN.
        if ix == 0x3f80_0000 {
            return if (hx >> 31) != 0 {
                2.0 * PIO2_HI + x1p_120
            } else {
                0.0
            };
        }
        return f32::NAN; // |x| > 1 or NaN
    }
    if ix < 0x3f00_0000 {
        // |x| < 0.5.
        if ix <= 0x3280_0000 {
            return PIO2_HI + x1p_120;
        }
        return PIO2_HI - (x - (PIO2_LO - x * r(x * x)));
    }
    if (hx >> 31) != 0 {
        // x <= -0.5.
        let z = (1.0 + x) * 0.5;
        let s = sqrt_f32(z);
        let w = r(z) * s - PIO2_LO;
        return 2.0 * (PIO2_HI - (s + w));
    }
    // x >= 0.5.
    let z = (1.0 - x) * 0.5;
    let s = sqrt_f32(z);
    let df = f32::from_bits(s.to_bits() & 0xffff_f000);
    let c = (z - df * df) / (s + df);
    let w = r(z) * s + c;
    2.0 * (df + w)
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
    fn single_precision_acos_has_libms_bits() {
        // Every branch: |x| tiny, < 0.5, the two tails, +-1, beyond 1, NaN; and a sweep.
        let mut xs = alloc_free_sweep();
        xs[0] = 1e-9;
        xs[1] = -0.5;
        xs[2] = 0.5;
        xs[3] = 1.0;
        xs[4] = -1.0;
        xs[5] = 1.5;
        xs[6] = f32::NAN;
        xs[7] = 0.999_999_94;
        for x in xs {
            let (ours, theirs) = (x.portable_acos(), libm::acosf(x));
            assert!(
                ours.to_bits() == theirs.to_bits() || (ours.is_nan() && theirs.is_nan()),
                "acos({x}): {ours} against libm's {theirs}"
            );
        }
    }

    /// 4001 points over [-1.0005, 1.0005].
    fn alloc_free_sweep() -> [f32; 4001] {
        let mut xs = [0.0f32; 4001];
        for (k, x) in xs.iter_mut().enumerate() {
            *x = -1.0005 + 2.001 * (k as f32) / 4000.0;
        }
        xs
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
    fn fpu_cholesky_has_nalgebras_bits_and_refuses_what_it_refuses() {
        // A 6x6 SPD matrix with entries over several decades, in both precisions.
        let b = nalgebra::Matrix6::from_fn(|i, j| {
            let (i, j) = (i as f64, j as f64);
            libm::sin(1.3 * i + 0.7 * j + 0.1) * libm::pow(10.0, i - 2.0)
        });
        let a = b * b.transpose() + nalgebra::Matrix6::identity() * 1e-3;
        let ours = fpu_cholesky(a).unwrap();
        let theirs = a.cholesky().unwrap();
        assert_eq!(ours.l_dirty(), theirs.l_dirty());
        let af = a.map(<f32 as Real>::of);
        let (ours, theirs) = (fpu_cholesky(af).unwrap(), af.cholesky().unwrap());
        for (x, y) in ours.l_dirty().iter().zip(theirs.l_dirty().iter()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        // Not positive definite, zero pivot, NaN: refused as nalgebra refuses them.
        let indefinite = nalgebra::Matrix2::new(1.0, 2.0, 2.0, 1.0);
        assert!(fpu_cholesky(indefinite).is_none() && indefinite.cholesky().is_none());
        assert!(fpu_cholesky(nalgebra::Matrix2::<f64>::zeros()).is_none());
        assert!(fpu_cholesky(nalgebra::Matrix2::new(f64::NAN, 0.0, 0.0, 1.0)).is_none());
    }

    #[test]
    fn conversions_round_to_nearest_and_widen_exactly() {
        assert_eq!(<f64 as Real>::of(0.1), 0.1);
        assert_eq!(<f32 as Real>::of(0.1), 0.1_f32);
        assert_eq!(0.1_f32.widen(), f64::from(0.1_f32));
        assert_eq!(<f32 as Real>::of(1e300), f32::INFINITY);
    }
}
