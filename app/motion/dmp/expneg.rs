//! `exp(-x)` of the basis functions' arguments, four at a time where the CPU has AVX2 and FMA.
//!
//! A rollout spends a third of its time in `exp` (every basis function, twice a step). The
//! standard library's `exp` is one libm call per value, and `wide`'s vector `exp` is compiled
//! for the build's target, which on x86-64 is SSE2 (two lanes; measured slower than libm). So
//! the kernel below is compiled for AVX2 and FMA and chosen when the CPU has them (checked once
//! by the standard library); other CPUs use libm.
//!
//! The method is the usual one: `exp(y) = 2^k exp(r)` with `k = round(y / ln 2)` and
//! `r = y - k ln 2` (Cody and Waite's two-part `ln 2`, so `r` is exact to the last bits),
//! `exp(r)` from its Taylor series to `r^13 / 13!` (the next term is under 5e-18 of the result
//! for `|r| <= ln 2 / 2`), and `2^k` put straight into the exponent bits. Results are within
//! 2 ulp of libm's (tested).

/// Arguments over this give 0 (`exp(-40)` is 4e-18; see `Basis::activations`).
pub(super) const CUT_OFF: f64 = 40.0;

/// Whether this CPU runs the AVX2 and FMA code (the standard library checks once).
#[inline]
pub(super) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Replaces each `x` by `exp(-x)`, or by 0 where `x > CUT_OFF` (NaN stays NaN).
pub(super) fn exp_neg_cut(xs: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU has the features the function is compiled for (checked above).
        unsafe { exp_neg_cut_avx2(xs) };
        return;
    }
    exp_neg_cut_libm(xs);
}

/// [`exp_neg_cut`] with libm.
#[inline(always)]
pub(super) fn exp_neg_cut_libm(xs: &mut [f64]) {
    for v in xs {
        *v = if *v > CUT_OFF { 0.0 } else { (-*v).exp() };
    }
}

/// [`exp_neg_cut`] with the kernel below: for code compiled with AVX2 and FMA, into which
/// it is inlined (a plain loop over a branch-free body, which LLVM makes four lanes wide).
#[inline(always)]
pub(super) fn exp_neg_cut_fma(xs: &mut [f64]) {
    for v in xs {
        let e = exp_neg(if *v > 700.0 { 700.0 } else { *v });
        *v = if *v > CUT_OFF { 0.0 } else { e };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn exp_neg_cut_avx2(xs: &mut [f64]) {
    exp_neg_cut_fma(xs);
}

/// `exp(-x)` for `x` in `[0, 700]` (NaN gives NaN). Written with `mul_add`, so it is only
/// fast where it is inlined into code compiled with FMA.
#[inline(always)]
fn exp_neg(x: f64) -> f64 {
    // fdlibm's split of ln 2: the high part has 32 bits, so `k * LN2_HI` is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // Adding 1.5 * 2^52 rounds to an integer, which then sits in the low bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    // 1 / n! for n = 13 down to 2.
    const INV_FACT: [f64; 12] = [
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
    ];
    let y = -x;
    let t = y.mul_add(std::f64::consts::LOG2_E, SHIFT);
    let k = t - SHIFT;
    let r = k.mul_add(-LN2_LO, k.mul_add(-LN2_HI, y));
    let mut p = INV_FACT[0];
    for c in &INV_FACT[1..] {
        p = p.mul_add(r, *c);
    }
    p = p.mul_add(r, 1.0);
    p = p.mul_add(r, 1.0);
    // k (from -1010 to 0 here) as two's complement in t's low bits; 2^k from its exponent.
    let k_bits = t.to_bits().wrapping_sub(SHIFT.to_bits());
    p * f64::from_bits(k_bits.wrapping_add(1023) << 52)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn agrees_with_libm_within_two_ulp_and_cuts_off_past_forty() {
        let n = 200_001;
        let x: Vec<f64> = (0..n)
            .map(|i| 45.0 * i as f64 / (n - 1) as f64)
            .chain([0.0, 1e-300, 1e-17, 0.5 * std::f64::consts::LN_2, 40.0, 1e9])
            .chain([f64::INFINITY])
            .collect();
        let mut out = x.clone();
        exp_neg_cut(&mut out);
        let mut worst = 0;
        for (&v, &e) in x.iter().zip(&out) {
            if v > CUT_OFF {
                assert_eq!(e, 0.0, "exp(-{v}) is cut off");
            } else {
                let libm = (-v).exp();
                worst = worst.max(ulps(e, libm));
                assert!(ulps(e, libm) <= 2, "exp(-{v}): {e} against libm's {libm}");
            }
        }
        assert!(worst <= 2, "{worst}");
        // Over the whole range the kernel itself handles (the cut-off aside).
        for i in 0..=70_000 {
            let v = i as f64 * 0.01;
            let (e, libm) = (exp_neg_checked(v), (-v).exp());
            assert!(ulps(e, libm) <= 2, "exp(-{v}): {e} against libm's {libm}");
        }
        let mut nan = [f64::NAN];
        exp_neg_cut(&mut nan);
        assert!(nan[0].is_nan());
    }

    /// The kernel on its own, through the AVX2 path where the CPU has it.
    fn exp_neg_checked(v: f64) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if has_avx2_fma() {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn one(v: f64) -> f64 {
                exp_neg(v)
            }
            // SAFETY: the features were checked just above.
            return unsafe { one(v) };
        }
        exp_neg(v)
    }
}
