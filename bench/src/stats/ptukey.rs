//! The studentized range distribution (statrs lacks it): its CDF `ptukey` and quantile `qtukey`.
//!
//! The CDF follows Copenhaver & Holland (1988), "Computation of the distribution of the maximum
//! studentized range statistic with application to multiple significance testing of simple
//! effects", J. Statist. Comput. Simul. 30, 1-15, which is also the algorithm of R's `ptukey`:
//! the range probability of `cc` normal means (`wprob`, Hartley's form integrated with 12-point
//! Gauss-Legendre quadrature) is integrated over the chi distribution of the studentizing
//! standard deviation with 16-point Gauss-Legendre quadrature on unit (or finer) sub-intervals.
//!
//! The quantile is found by root finding on the CDF (bracketing then bisection/secant, i.e. a
//! safeguarded Illinois method) instead of R's secant iteration from Odeh & Evans' start value:
//! slower but it cannot diverge, and `qtukey` is called a handful of times per report.

use statrs::function::erf::erfc;
use statrs::function::gamma::ln_gamma;
use std::f64::consts::{LN_2, SQRT_2};

/// Standard normal CDF.
fn pnorm(x: f64) -> f64 {
    0.5 * erfc(-x / SQRT_2)
}

/// 12-point Gauss-Legendre nodes (positive half) and weights, for `wprob`.
const XLEG: [f64; 6] = [
    0.981_560_634_246_719_3,
    0.904_117_256_370_474_9,
    0.769_902_674_194_304_7,
    0.587_317_954_286_617_4,
    0.367_831_498_998_180_2,
    0.125_233_408_511_468_9,
];
const ALEG: [f64; 6] = [
    0.047_175_336_386_511_83,
    0.106_939_325_995_318_4,
    0.160_078_328_543_346_2,
    0.203_167_426_723_065_9,
    0.233_492_536_538_354_8,
    0.249_147_045_813_402_8,
];

/// 16-point Gauss-Legendre nodes (positive half) and weights, for the outer integral.
const XLEGQ: [f64; 8] = [
    0.989_400_934_991_649_9,
    0.944_575_023_073_232_6,
    0.865_631_202_387_831_7,
    0.755_404_408_355_003,
    0.617_876_244_402_643_7,
    0.458_016_777_657_227_4,
    0.281_603_550_779_258_9,
    0.095_012_509_837_637_44,
];
const ALEGQ: [f64; 8] = [
    0.027_152_459_411_754_09,
    0.062_253_523_938_647_89,
    0.095_158_511_682_492_78,
    0.124_628_971_255_533_9,
    0.149_595_988_816_576_7,
    0.169_156_519_395_002_5,
    0.182_603_415_044_923_6,
    0.189_450_610_455_068_5,
];

/// Probability that the range of `cc` standard normal values is below `w`, raised to the power
/// `rr` (number of independent ranges; 1 for Tukey's test).
fn wprob(w: f64, rr: f64, cc: f64) -> f64 {
    const C1: f64 = -30.0;
    const C2: f64 = -50.0;
    const C3: f64 = 60.0;
    const BB: f64 = 8.0;
    const WLAR: f64 = 3.0;
    const WINCR1: f64 = 2.0;
    const WINCR2: f64 = 3.0;

    let qsqz = w * 0.5;
    // For w >= 16 the integral is 1 to 1e-14.
    if qsqz >= BB {
        return 1.0;
    }
    // First term of Hartley's form: (2 Phi(w/2) - 1)^cc.
    let mut pr_w = 2.0 * pnorm(qsqz) - 1.0;
    pr_w = if pr_w >= (C2 / cc).exp() { pr_w.powf(cc) } else { 0.0 };

    // Fewer intervals are needed when w is large (the second term is small).
    let wincr = if w > WLAR { WINCR1 } else { WINCR2 };
    let mut blb = qsqz;
    let binc = (BB - qsqz) / wincr;
    let mut bub = blb + binc;
    let mut einsum = 0.0;
    let cc1 = cc - 1.0;
    let mut wi = 1.0;
    while wi <= wincr {
        let mut elsum = 0.0;
        let a = 0.5 * (bub + blb);
        let b = 0.5 * (bub - blb);
        for jj in 1..=12usize {
            let (j, xx) = if jj > 6 { (12 - jj, XLEG[12 - jj]) } else { (jj - 1, -XLEG[jj - 1]) };
            let ac = a + b * xx;
            let qexpo = ac * ac;
            // exp(-qexpo/2) < 9e-14: no contribution from here on.
            if qexpo > C3 {
                break;
            }
            let pplus = 2.0 * pnorm(ac);
            let pminus = 2.0 * pnorm(ac - w);
            let rinsum = pplus * 0.5 - pminus * 0.5;
            if rinsum >= (C1 / cc1).exp() {
                elsum += ALEG[j] * (-(0.5 * qexpo)).exp() * rinsum.powf(cc1);
            }
        }
        elsum *= (2.0 * b) * cc / (2.0 * std::f64::consts::PI).sqrt();
        einsum += elsum;
        blb = bub;
        bub += binc;
        wi += 1.0;
    }
    pr_w += einsum;
    if pr_w <= (C1 / rr).exp() {
        return 0.0;
    }
    pr_w = pr_w.powf(rr);
    pr_w.min(1.0)
}

/// Why a studentized-range probability could not be computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TukeyDistError {
    /// Needs at least 2 means, 1 range and df >= 2 (Copenhaver & Holland's domain).
    BadParameters { k: f64, df: f64 },
    /// The probability must lie strictly between 0 and 1.
    BadProbability(f64),
}

impl std::fmt::Display for TukeyDistError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TukeyDistError::BadParameters { k, df } => write!(
                f,
                "studentized range needs at least 2 groups and 2 error degrees of freedom (got k = {k}, df = {df})"
            ),
            TukeyDistError::BadProbability(p) => write!(f, "probability {p} is not in (0, 1)"),
        }
    }
}

impl std::error::Error for TukeyDistError {}

/// P(Q < q) for the studentized range Q of `k` means with `df` error degrees of freedom.
/// `df` may be `f64::INFINITY` (known variance).
pub fn ptukey(q: f64, k: f64, df: f64) -> Result<f64, TukeyDistError> {
    ptukey_ranges(q, 1.0, k, df)
}

/// As [`ptukey`] with `rr` independent ranges (R's `nranges`).
pub fn ptukey_ranges(q: f64, rr: f64, cc: f64, df: f64) -> Result<f64, TukeyDistError> {
    const EPS1: f64 = -30.0;
    const EPS2: f64 = 1.0e-14;
    const DHAF: f64 = 100.0;
    const DQUAR: f64 = 800.0;
    const DEIGH: f64 = 5000.0;
    const DLARG: f64 = 25000.0;

    if df.is_nan() || df < 2.0 || rr < 1.0 || cc < 2.0 || q.is_nan() {
        return Err(TukeyDistError::BadParameters { k: cc, df });
    }
    if q <= 0.0 {
        return Ok(0.0);
    }
    if q.is_infinite() {
        return Ok(1.0);
    }
    if df > DLARG {
        return Ok(wprob(q, rr, cc));
    }

    // Leading constant of the chi density of s, in logs.
    let f2 = df * 0.5;
    let mut f2lf = f2 * df.ln() - df * LN_2 - ln_gamma(f2);
    let f21 = f2 - 1.0;
    let ff4 = df * 0.25;
    let ulen: f64 = if df <= DHAF {
        1.0
    } else if df <= DQUAR {
        0.5
    } else if df <= DEIGH {
        0.25
    } else {
        0.125
    };
    f2lf += ulen.ln();

    let mut ans = 0.0;
    for i in 1..=50 {
        let mut otsum = 0.0;
        let twa1 = (2 * i - 1) as f64 * ulen;
        for jj in 1..=16usize {
            let (j, upper) = if jj > 8 { (jj - 9, true) } else { (jj - 1, false) };
            let x = XLEGQ[j] * ulen;
            let t1 = if upper {
                f2lf + f21 * (twa1 + x).ln() - (x + twa1) * ff4
            } else {
                f2lf + f21 * (twa1 - x).ln() + (x - twa1) * ff4
            };
            // exp(t1) < 9e-14: no contribution.
            if t1 >= EPS1 {
                let u = if upper { twa1 + x } else { twa1 - x };
                let qsqz = q * (u * 0.5).sqrt();
                otsum += wprob(qsqz, rr, cc) * ALEGQ[j] * t1.exp();
            }
        }
        // Stop once an interval adds < 1e-14, but cover at least [0, 1] to keep the left tail.
        if i as f64 * ulen >= 1.0 && otsum <= EPS2 {
            break;
        }
        ans += otsum;
    }
    Ok(ans.min(1.0))
}

/// The `p` quantile of the studentized range of `k` means with `df` error degrees of freedom,
/// to about 1e-10 in q.
pub fn qtukey(p: f64, k: f64, df: f64) -> Result<f64, TukeyDistError> {
    if !(p > 0.0 && p < 1.0) {
        return Err(TukeyDistError::BadProbability(p));
    }
    let f = |q: f64| ptukey(q, k, df).map(|c| c - p);
    // Bracket: F(0) - p = -p < 0; grow the upper end until F(hi) >= p.
    let mut lo = 0.0;
    let mut flo = -p;
    let mut hi = 2.0;
    let mut fhi = f(hi)?;
    while fhi < 0.0 {
        lo = hi;
        flo = fhi;
        hi *= 2.0;
        fhi = f(hi)?;
        if hi > 1e6 {
            return Ok(hi);
        }
    }
    // Illinois (modified regula falsi): superlinear and always bracketed.
    let mut side = 0i8;
    for _ in 0..200 {
        let mid = (lo * fhi - hi * flo) / (fhi - flo);
        let mid = if mid.is_finite() && mid > lo && mid < hi { mid } else { 0.5 * (lo + hi) };
        let fm = f(mid)?;
        if fm == 0.0 || (hi - lo) < 1e-11 {
            return Ok(mid);
        }
        if fm < 0.0 {
            lo = mid;
            flo = fm;
            if side == -1 {
                fhi *= 0.5;
            }
            side = -1;
        } else {
            hi = mid;
            fhi = fm;
            if side == 1 {
                flo *= 0.5;
            }
            side = 1;
        }
    }
    Ok(0.5 * (lo + hi))
}
