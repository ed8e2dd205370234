//! A vectorised f32 tanh for the host kernels, computed in f64 (AVX-512 or AVX2 where the CPU
//! has them, chosen at run time). The discriminator's fused loss-and-gradient pass (lfgp-learner)
//! runs on host buffers with it and [`super::host_matmul`] instead of candle tensor ops: every
//! candle op allocates a fresh output and every backward node adds into a zeroed gradient, which
//! cost more than the arithmetic at the paper's sizes.

/// `1.5 · 2⁵²`: adding it to a double of magnitude below 2⁵¹ rounds it to an integer held in
/// the low mantissa bits.
pub(super) const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// ln 2 split so that `k · LN2_HI` is exact for the small `k` used here.
pub(super) const LN2_HI: f64 = 6.931_471_803_691_238e-1;
pub(super) const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// Below this |x| the odd Taylor polynomial is used: `(e^{2x} − 1)` would lose relative
/// accuracy there, and the polynomial's first omitted term (62/2835 x⁹) is far below 1e-20.
pub(super) const TANH_TAYLOR_BELOW: f64 = 0.004;
/// tanh rounds to ±1 in f32 from |x| ≈ 9.01 on; clamping 2|x| at 40 keeps e^{2|x|} finite.
pub(super) const TANH_ARG_CLAMP: f64 = 40.0;

/// tanh of one f32, computed in f64: `(e^{2|x|} − 1) / (e^{2|x|} + 1)` with `e^y = 2^k e^r`,
/// `|r| ≤ ln2/2` and a degree-9 Taylor polynomial for `e^r` (relative error below 1e-11, a
/// hundredth of an f32 ulp), evaluated by Estrin's scheme (four levels of independent products
/// instead of a nine-step chain: the loop over a slice is bound by that chain's latency), or the
/// Taylor series of tanh for tiny |x|; the sign is copied back. NaN stays NaN, ±∞ gives ±1.
/// Straight-line code, so the loops below vectorise.
#[inline(always)]
pub(super) fn tanh_f32_via_f64(x: f32) -> f32 {
    let a = (x as f64).abs();
    let y = 2.0 * a;
    // Not f64::min: that would turn NaN into the clamp value.
    let y = if y > TANH_ARG_CLAMP { TANH_ARG_CLAMP } else { y };
    let z = y * std::f64::consts::LOG2_E + ROUND_MAGIC;
    let k = z - ROUND_MAGIC;
    let r = (y - k * LN2_HI) - k * LN2_LO;
    // e^r = Σ_{i ≤ 9} r^i / i!, as ((p01 + p23 r²) + (p45 + p67 r²) r⁴) + p89 r⁸.
    let (r2, c) = (r * r, [1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0, 1.0 / 720.0, 1.0 / 5_040.0, 1.0 / 40_320.0, 1.0 / 362_880.0]);
    let r4 = r2 * r2;
    let pair = |i: usize| c[i] + c[i + 1] * r;
    let p = ((pair(0) + pair(2) * r2) + (pair(4) + pair(6) * r2) * r4) + pair(8) * (r4 * r4);
    // 2^k from the integer in z's low bits (0 ≤ k ≤ 58 here).
    let scale = f64::from_bits(z.to_bits().wrapping_sub(ROUND_MAGIC.to_bits()).wrapping_add(1023) << 52);
    let e = p * scale;
    let big = (e - 1.0) / (e + 1.0);
    let a2 = a * a;
    let small = a + a * a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0)));
    let t = if a < TANH_TAYLOR_BELOW { small } else { big };
    (t as f32).copysign(x)
}

#[inline(always)]
pub(super) fn tanh_f32_loop(x: &mut [f32]) {
    for v in x {
        *v = tanh_f32_via_f64(*v);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(super) fn tanh_f32_avx512(x: &mut [f32]) {
    tanh_f32_loop(x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) fn tanh_f32_avx2(x: &mut [f32]) {
    tanh_f32_loop(x)
}

/// `x ← tanh x` elementwise, vectorised (AVX-512 or AVX2 when the CPU has them, checked at run
/// time; the arithmetic is the same on every path, so so are the results: no FMA contraction).
/// Within one ulp of the exact tanh; almost always the correctly rounded value.
pub fn tanh_f32_in_place(x: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above).
            return unsafe { tanh_f32_avx512(x) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { tanh_f32_avx2(x) };
        }
    }
    tanh_f32_loop(x)
}
