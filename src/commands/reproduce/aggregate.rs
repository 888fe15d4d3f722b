//! Statistics over seeds: mean, standard deviation, worst case.

use serde::Serialize;

/// Mean ± std (sample standard deviation, n − 1; 0 for one value), min and max of values over
/// seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// How many values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 when n = 1).
    pub std: f64,
    /// Smallest value (the worst case for returns).
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Stat {
    /// The statistics of `values`; `None` when empty or when a value is not finite.
    pub fn of(values: &[f64]) -> Option<Stat> {
        if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Some(Stat {
            n,
            mean,
            std,
            min,
            max,
        })
    }

    /// `mean ± std` with `digits` decimals.
    pub fn pm(&self, digits: usize) -> String {
        format!("{:.digits$} ± {:.digits$}", self.mean, self.std)
    }
}

/// A difference of means over seeds with Welch's statistics: the effect, its standard error,
/// the Welch–Satterthwaite degrees of freedom and the two-sided p-value of "no difference from
/// `null`".
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Welch {
    /// mean(a) − mean(b).
    pub effect: f64,
    /// Its standard error.
    pub se: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// The effect the test is against (0, or a claim's threshold).
    pub null: f64,
    /// Two-sided p-value of effect = null.
    pub p: f64,
}

impl Welch {
    /// Welch's test of mean(a) − mean(b) against `null`; `None` with fewer than 2 values on a
    /// side or no variance at all.
    pub fn of(a: &Stat, b: &Stat, null: f64) -> Option<Welch> {
        if a.n < 2 || b.n < 2 {
            return None;
        }
        let (va, vb) = (a.std.powi(2) / a.n as f64, b.std.powi(2) / b.n as f64);
        let se2 = va + vb;
        if se2 <= 0.0 || !se2.is_finite() {
            return None;
        }
        let df = se2.powi(2) / (va.powi(2) / (a.n - 1) as f64 + vb.powi(2) / (b.n - 1) as f64);
        let effect = a.mean - b.mean;
        let t = (effect - null) / se2.sqrt();
        Some(Welch {
            effect,
            se: se2.sqrt(),
            df,
            null,
            p: 2.0 * (1.0 - student_t_cdf(t.abs(), df)),
        })
    }

    /// The two-sided confidence interval of the effect at level `1 − alpha`.
    pub fn interval(&self, alpha: f64) -> (f64, f64) {
        let h = student_t_quantile(1.0 - alpha / 2.0, self.df) * self.se;
        (self.effect - h, self.effect + h)
    }
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, nine terms; about 15 digits).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let sum = C[1..]
        .iter()
        .enumerate()
        .fold(C[0], |acc, (i, c)| acc + c / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The regularized incomplete beta function I_x(a, b), by its continued fraction (modified
/// Lentz), using the symmetry I_x(a, b) = 1 − I_{1−x}(b, a) where that converges faster.
fn incomplete_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - incomplete_beta(1.0 - x, b, a);
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp() / a;
    const TINY: f64 = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = if d.abs() < TINY { 1.0 / TINY } else { 1.0 / d };
    let mut f = d;
    for m in 1..500 {
        let m = m as f64;
        // The even and the odd term of the fraction.
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = if d.abs() < TINY { 1.0 / TINY } else { 1.0 / d };
            c = 1.0 + num / c;
            if c.abs() < TINY {
                c = TINY;
            }
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    front * f
}

/// P(T ≤ t) for Student's t with `df` degrees of freedom.
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * incomplete_beta(df / (df + t * t), df / 2.0, 0.5);
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The `q` quantile of Student's t with `df` degrees of freedom (bisection on the CDF).
pub fn student_t_quantile(q: f64, df: f64) -> f64 {
    if q == 0.5 {
        return 0.0;
    }
    if q < 0.5 {
        return -student_t_quantile(1.0 - q, df);
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    while student_t_cdf(hi, df) < q && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, df) < q {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Holm's step-down adjustment of the p-values `p` (in their order): the adjusted p of the
/// k-th smallest is max over j ≤ k of min(1, (m − j + 1) p_(j)). An adjusted p below α is a
/// rejection at family-wise error α.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut out = vec![1.0; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// Relative change of `ours` against `base`, in percent of |base| (`None` when base is 0).
pub fn relative_pct(ours: f64, base: f64) -> Option<f64> {
    (base != 0.0 && ours.is_finite() && base.is_finite())
        .then(|| 100.0 * (ours - base) / base.abs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_numbers() {
        let s = Stat::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).expect("stat");
        assert_eq!(s.n, 8);
        assert!((s.mean - 5.0).abs() < 1e-12);
        // Sample variance: 32 / 7.
        assert!((s.std - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.max), (2.0, 9.0));
        assert_eq!(s.pm(1), "5.0 ± 2.1");
        let one = Stat::of(&[-3.5]).expect("one");
        assert_eq!((one.mean, one.std, one.min), (-3.5, 0.0, -3.5));
        assert!(Stat::of(&[]).is_none());
        assert!(Stat::of(&[1.0, f64::NAN]).is_none());
    }

    #[test]
    fn student_t_and_welch_intervals_match_the_tables() {
        // Two-sided 95 % critical values of Student's t.
        for (df, t) in [
            (1.0, 12.706_2),
            (4.0, 2.776_4),
            (8.0, 2.306_0),
            (30.0, 2.042_3),
        ] {
            assert!((student_t_quantile(0.975, df) - t).abs() < 1e-3, "df {df}");
        }
        assert!((student_t_cdf(0.0, 5.0) - 0.5).abs() < 1e-12);
        assert!((student_t_cdf(2.015_0, 5.0) - 0.95).abs() < 1e-4);
        // Equal n and variance: df = 2(n − 1), the pooled case.
        let a = Stat::of(&[10.0, 12.0, 11.0, 13.0, 9.0]).expect("a");
        let b = Stat::of(&[5.0, 7.0, 6.0, 8.0, 4.0]).expect("b");
        let w = Welch::of(&a, &b, 0.0).expect("w");
        assert!((w.df - 8.0).abs() < 1e-12);
        assert!((w.effect - 5.0).abs() < 1e-12);
        let (lo, hi) = w.interval(0.05);
        assert!((hi - lo - 2.0 * 2.306_0 * w.se).abs() < 1e-3);
        // t = 5 on 8 degrees of freedom.
        assert!((w.p - 0.001_052).abs() < 2e-5, "{}", w.p);
        assert!(Welch::of(&Stat::of(&[1.0]).expect("one"), &b, 0.0).is_none());
    }

    #[test]
    fn holm_adjusts_in_step_down_order() {
        let adj = holm(&[0.01, 0.04, 0.03, 0.5]);
        // Sorted: 0.01×4, 0.03×3, 0.04×2, 0.5×1, made monotone.
        assert_eq!(adj, vec![0.04, 0.09, 0.09, 0.5]);
        assert_eq!(holm(&[0.03]), vec![0.03]);
    }

    #[test]
    fn welch_and_relative() {
        let a = Stat::of(&[10.0, 12.0]).expect("a");
        let b = Stat::of(&[4.0, 6.0]).expect("b");
        // se² = 2/2 + 2/2 = 2.
        let w = Welch::of(&a, &b, 0.0).expect("w");
        assert!((w.effect - 6.0).abs() < 1e-12 && (w.se - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(relative_pct(135.0, 100.0), Some(35.0));
        assert_eq!(relative_pct(-50.0, -100.0), Some(50.0));
        assert_eq!(relative_pct(1.0, 0.0), None);
    }
}
