//! The statistics against published values: studentized range quantiles from the standard
//! tables, the k = 2 identity with Student's t, and R's ANOVA / TukeyHSD output for the
//! PlantGrowth data (Dobson 1983), a textbook worked example.

use patrolbench::stats::{Group, Summary, median, one_way, ptukey, qtukey, tukey_hsd};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Published critical values q(p; k, df), tabulated to 3 decimals (e.g. Harter 1960, reproduced
/// in most textbooks' "studentized range" table).
const TABLE: &[(f64, f64, f64, f64)] = &[
    (0.95, 3.0, 12.0, 3.773),
    (0.95, 4.0, 20.0, 3.958),
    (0.95, 2.0, 10.0, 3.151),
    (0.95, 5.0, 30.0, 4.102),
    (0.99, 3.0, 10.0, 5.270),
    (0.95, 3.0, 27.0, 3.506),
    (0.95, 10.0, 60.0, 4.646),
    (0.99, 4.0, 120.0, 4.497),
];

#[test]
fn qtukey_matches_published_table() {
    for &(p, k, df, q) in TABLE {
        let got = qtukey(p, k, df).unwrap();
        assert!((got - q).abs() <= 0.0006, "q({p}; {k}, {df}) = {got}, table {q}");
        let back = ptukey(got, k, df).unwrap();
        assert!((back - p).abs() < 1e-9, "ptukey(qtukey) = {back} for p = {p}");
    }
}

#[test]
fn infinite_df_is_range_of_normals() {
    // With two means the range is sqrt(2) |Z|: q(0.95; 2, inf) = 1.959964 * sqrt(2).
    let q = qtukey(0.95, 2.0, f64::INFINITY).unwrap();
    assert!((q - 1.959_963_985 * 2f64.sqrt()).abs() < 1e-6, "{q}");
    // Tabulated q(0.95; 3, inf) = 3.314.
    let q3 = qtukey(0.95, 3.0, f64::INFINITY).unwrap();
    assert!((q3 - 3.314).abs() < 0.0006, "{q3}");
}

#[test]
fn two_means_equal_students_t() {
    // For k = 2, Q = sqrt(2) |T_df|, so P(Q < q) = 2 F_t(q / sqrt 2) - 1 exactly.
    // Copenhaver & Holland's quadrature is accurate to ~1e-10 from df = 3; at df = 2 the chi
    // density no longer damps the sqrt(u) kink of the integrand at 0 and the error grows to
    // ~2e-4 (R's ptukey shares this; Tukey tests in patrolbench have df in the hundreds).
    for (df, tol) in
        [(2.0, 5e-4), (3.0, 1e-8), (5.0, 1e-8), (12.0, 1e-8), (40.0, 1e-8), (250.0, 1e-8), (2000.0, 1e-8)]
    {
        let t = StudentsT::new(0.0, 1.0, df).unwrap();
        for q in [0.1, 0.3, 1.0, 2.5, 4.0, 7.0, 15.0] {
            let expected = 2.0 * t.cdf(q / 2f64.sqrt()) - 1.0;
            let got = ptukey(q, 2.0, df).unwrap();
            assert!((got - expected).abs() < tol, "df {df} q {q}: {got} vs {expected}");
        }
    }
}

#[test]
fn huge_df_uses_the_known_variance_limit() {
    // Above df = 25000 the algorithm uses the df = infinity form: 2 Phi(q / sqrt 2) - 1 for k = 2.
    let normal = statrs::distribution::Normal::standard();
    for q in [0.1, 1.0, 2.5, 5.0] {
        let expected = 2.0 * normal.cdf(q / 2f64.sqrt()) - 1.0;
        let got = ptukey(q, 2.0, 30000.0).unwrap();
        assert!((got - expected).abs() < 1e-9, "q {q}: {got} vs {expected}");
    }
}

#[test]
fn ptukey_rejects_bad_parameters() {
    assert!(ptukey(1.0, 1.0, 10.0).is_err());
    assert!(ptukey(1.0, 3.0, 1.0).is_err());
    assert!(qtukey(1.5, 3.0, 10.0).is_err());
    assert_eq!(ptukey(0.0, 3.0, 10.0).unwrap(), 0.0);
}

fn plant_growth() -> Vec<Group> {
    let g = |name: &str, v: &[f64]| Group { name: name.into(), values: v.to_vec() };
    vec![
        g("ctrl", &[4.17, 5.58, 5.18, 6.11, 4.50, 4.61, 5.17, 4.53, 5.33, 5.14]),
        g("trt1", &[4.81, 4.17, 4.41, 3.59, 5.87, 3.83, 6.03, 4.89, 4.32, 4.69]),
        g("trt2", &[6.31, 5.12, 5.54, 5.50, 5.37, 5.29, 4.92, 6.15, 5.80, 5.26]),
    ]
}

#[test]
fn anova_plant_growth_matches_r() {
    // R: summary(aov(weight ~ group, PlantGrowth)):
    // group 2 3.766 1.8832 4.846 0.0159; Residuals 27 10.492 0.3886
    let a = one_way(&plant_growth()).unwrap();
    assert_eq!((a.df_between, a.df_within), (2.0, 27.0));
    assert!((a.ss_between - 3.76634).abs() < 1e-4, "{}", a.ss_between);
    assert!((a.ss_within - 10.49209).abs() < 1e-4, "{}", a.ss_within);
    assert!((a.f - 4.846088).abs() < 1e-5, "{}", a.f);
    assert!((a.p - 0.01590996).abs() < 1e-6, "{}", a.p);
}

#[test]
fn tukey_plant_growth_matches_r() {
    // R: TukeyHSD(aov(weight ~ group, PlantGrowth)):
    //            diff        lwr       upr     p adj
    // trt1-ctrl -0.371 -1.0622161 0.3202161 0.3908711
    // trt2-ctrl  0.494 -0.1972161 1.1852161 0.1979960
    // trt2-trt1  0.865  0.1737839 1.5562161 0.0120064
    let t = tukey_hsd(&plant_growth(), 0.05).unwrap();
    let pair =
        |a: &str, b: &str| t.pairs.iter().find(|p| (p.a == a && p.b == b) || (p.a == b && p.b == a)).unwrap();
    let check = |a: &str, b: &str, diff: f64, half: f64, p: f64| {
        let c = pair(a, b);
        assert!((c.diff.abs() - diff).abs() < 1e-9, "{a}-{b} diff {}", c.diff);
        assert!(((c.ci_high - c.ci_low) / 2.0 - half).abs() < 1e-6, "{a}-{b} half width");
        assert!((c.p_adj - p).abs() < 1e-6, "{a}-{b} p {} vs {p}", c.p_adj);
    };
    check("trt1", "ctrl", 0.371, 0.6912161, 0.3908711);
    check("trt2", "ctrl", 0.494, 0.6912161, 0.1979960);
    check("trt2", "trt1", 0.865, 0.6912161, 0.0120064);
    assert!(pair("trt1", "trt2").significant);
    assert!(!pair("ctrl", "trt2").significant);

    let names: Vec<&str> = t.ranked.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["trt1", "ctrl", "trt2"]);
    let letters: Vec<&str> = t.ranked.iter().map(|r| r.letters.as_str()).collect();
    assert_eq!(letters, ["A", "AB", "B"]);
    assert_eq!(t.groups, vec![vec!["trt1", "ctrl"], vec!["ctrl", "trt2"]]);
    let pct: f64 = t.ranked.iter().map(|r| r.ls_mean_percent).sum();
    assert!((pct - 100.0).abs() < 1e-9);
    assert!((t.ranked[0].ls_mean_percent - 100.0 * 4.661 / (5.032 + 4.661 + 5.526)).abs() < 1e-9);
}

#[test]
fn tukey_letters_separate_clearly_different_groups() {
    let g = |name: &str, base: f64| Group {
        name: name.into(),
        values: (0..8).map(|i| base + (i % 4) as f64 * 0.1).collect(),
    };
    let t = tukey_hsd(&[g("slow", 50.0), g("fast", 10.0), g("fast2", 10.05)], 0.05).unwrap();
    let letters: Vec<(&str, &str)> = t.ranked.iter().map(|r| (r.name.as_str(), r.letters.as_str())).collect();
    assert_eq!(letters, [("fast", "A"), ("fast2", "A"), ("slow", "B")]);
}

#[test]
fn descriptive_uses_population_std() {
    let d = Summary::of(&[1.0, 3.0]).unwrap();
    assert_eq!(d.std, 1.0);
    assert_eq!(median(&[1.0, 3.0]), Some(2.0));
}

#[test]
fn tukey_kramer_with_two_unequal_groups_is_the_pooled_t_test() {
    // With k = 2 the Tukey-Kramer p value must equal the two-sided pooled-variance t test's.
    let a = Group { name: "a".into(), values: vec![12.0, 15.0, 11.0, 14.0, 13.0, 16.0, 12.5] };
    let b = Group { name: "b".into(), values: vec![15.5, 17.0, 14.0, 18.5] };
    let t = tukey_hsd(&[a.clone(), b.clone()], 0.05).unwrap();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (ma, mb) = (mean(&a.values), mean(&b.values));
    let ss = |v: &[f64], m: f64| v.iter().map(|x| (x - m) * (x - m)).sum::<f64>();
    let df = (a.values.len() + b.values.len() - 2) as f64;
    let sp2 = (ss(&a.values, ma) + ss(&b.values, mb)) / df;
    let tstat = (ma - mb).abs() / (sp2 * (1.0 / 7.0 + 1.0 / 4.0)).sqrt();
    let p = 2.0 * (1.0 - StudentsT::new(0.0, 1.0, df).unwrap().cdf(tstat));
    assert!((t.pairs[0].p_adj - p).abs() < 1e-8, "{} vs {p}", t.pairs[0].p_adj);
    assert!((t.pairs[0].q - tstat * 2f64.sqrt()).abs() < 1e-9);
}
