//! Tukey's honestly significant difference test (Tukey-Kramer for unequal group sizes) after a
//! one-way ANOVA, summarised as the paper does: ranks by mean, groups (compact letter display)
//! and each method's LS mean as a percentage of the total of LS means (the x axis of the
//! critical-difference diagram).
//!
//! In a one-way layout the least-squares mean of a group is its arithmetic mean, so "LS mean"
//! here is the group mean; the percentage is `100 * mean_i / sum_j mean_j`.

use super::anova::{self, Anova, AnovaError, Group};
use super::ptukey::{TukeyDistError, ptukey, qtukey};
use serde::{Deserialize, Serialize};

/// One method's place in the Tukey summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RankedGroup {
    pub name: String,
    pub n: usize,
    /// The LS mean (= group mean in a one-way layout).
    pub mean: f64,
    /// `100 * mean / sum of all means`.
    pub ls_mean_percent: f64,
    /// 1 = lowest mean (lowest waiting time is best).
    pub rank: usize,
    /// Compact letter display: methods sharing a letter are not significantly different.
    pub letters: String,
}

/// One pairwise comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairComparison {
    pub a: String,
    pub b: String,
    /// mean(a) - mean(b).
    pub diff: f64,
    /// Simultaneous confidence interval of the difference at level 1 - alpha.
    pub ci_low: f64,
    pub ci_high: f64,
    /// Studentized range statistic |diff| / sqrt(MSE / 2 * (1/n_a + 1/n_b)).
    pub q: f64,
    /// Tukey-adjusted p value, 1 - ptukey(q, k, df_within).
    pub p_adj: f64,
    pub significant: bool,
}

/// ANOVA plus Tukey HSD.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TukeyHsd {
    pub alpha: f64,
    pub anova: Anova,
    /// Critical value q(1 - alpha; k, df_within).
    pub q_critical: f64,
    /// Sorted by rank.
    pub ranked: Vec<RankedGroup>,
    /// Pairs in rank order (a ranked before b).
    pub pairs: Vec<PairComparison>,
    /// The groups (letters) as lists of method names in rank order; letter i is `groups[i]`.
    pub groups: Vec<Vec<String>>,
}

/// Why the Tukey test could not be computed.
#[derive(Clone, Debug, PartialEq)]
pub enum TukeyError {
    Anova(AnovaError),
    Distribution(TukeyDistError),
}

impl std::fmt::Display for TukeyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TukeyError::Anova(e) => e.fmt(f),
            TukeyError::Distribution(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for TukeyError {}

impl From<AnovaError> for TukeyError {
    fn from(e: AnovaError) -> Self {
        TukeyError::Anova(e)
    }
}
impl From<TukeyDistError> for TukeyError {
    fn from(e: TukeyDistError) -> Self {
        TukeyError::Distribution(e)
    }
}

/// Runs the one-way ANOVA and Tukey HSD at significance level `alpha` (e.g. 0.05).
pub fn tukey_hsd(groups: &[Group], alpha: f64) -> Result<TukeyHsd, TukeyError> {
    let anova = anova::one_way(groups)?;
    let k = groups.len() as f64;
    let df = anova.df_within;
    let q_critical = if df >= 2.0 { qtukey(1.0 - alpha, k, df)? } else { f64::NAN };

    let means: Vec<f64> =
        groups.iter().map(|g| g.values.iter().sum::<f64>() / g.values.len() as f64).collect();
    let total: f64 = means.iter().sum();
    // Rank order: mean ascending, ties by name, so the output never depends on input order.
    let mut order: Vec<usize> = (0..groups.len()).collect();
    order.sort_by(|&a, &b| means[a].total_cmp(&means[b]).then(groups[a].name.cmp(&groups[b].name)));

    let mut pairs = Vec::new();
    let mut differs = vec![vec![false; groups.len()]; groups.len()];
    for (ia, &a) in order.iter().enumerate() {
        for &b in &order[ia + 1..] {
            let (na, nb) = (groups[a].values.len() as f64, groups[b].values.len() as f64);
            let se = (anova.ms_within / 2.0 * (1.0 / na + 1.0 / nb)).sqrt();
            let diff = means[a] - means[b];
            let q = diff.abs() / se;
            let p_adj = if q.is_nan() || df < 2.0 { 1.0 } else { (1.0 - ptukey(q, k, df)?).max(0.0) };
            let half = q_critical * se;
            let significant = p_adj < alpha;
            differs[a][b] = significant;
            differs[b][a] = significant;
            pairs.push(PairComparison {
                a: groups[a].name.clone(),
                b: groups[b].name.clone(),
                diff,
                ci_low: diff - half,
                ci_high: diff + half,
                q,
                p_adj,
                significant,
            });
        }
    }

    let cliques = letter_groups(&order, &differs);
    let ranked = order
        .iter()
        .enumerate()
        .map(|(r, &i)| RankedGroup {
            name: groups[i].name.clone(),
            n: groups[i].values.len(),
            mean: means[i],
            ls_mean_percent: if total != 0.0 { 100.0 * means[i] / total } else { f64::NAN },
            rank: r + 1,
            letters: cliques
                .iter()
                .enumerate()
                .filter(|(_, c)| c.contains(&i))
                .map(|(l, _)| letter_of(l))
                .collect(),
        })
        .collect();
    let groups_named = cliques.iter().map(|c| c.iter().map(|&i| groups[i].name.clone()).collect()).collect();
    Ok(TukeyHsd { alpha, anova, q_critical, ranked, pairs, groups: groups_named })
}

/// Letter number `l`: A..Z, then a..z, then A27, A28...
pub fn letter_of(l: usize) -> String {
    match l {
        0..=25 => ((b'A' + l as u8) as char).to_string(),
        26..=51 => ((b'a' + (l - 26) as u8) as char).to_string(),
        _ => format!("A{}", l + 1),
    }
}

/// The letter groups: the maximal sets of methods with no significant difference between any
/// two members (maximal cliques of the "not different" graph, Bron-Kerbosch), each listed in
/// rank order, the groups ordered by their best-ranked member. Every non-different pair shares
/// a group and no different pair does, which is what a compact letter display must satisfy.
fn letter_groups(order: &[usize], differs: &[Vec<bool>]) -> Vec<Vec<usize>> {
    fn expand(
        r: &mut Vec<usize>,
        p: Vec<usize>,
        mut x: Vec<usize>,
        differs: &[Vec<bool>],
        out: &mut Vec<Vec<usize>>,
    ) {
        if p.is_empty() && x.is_empty() {
            out.push(r.clone());
            return;
        }
        let mut p = p;
        while let Some(&v) = p.first() {
            let keep = |w: &&usize| **w != v && !differs[v][**w];
            let np: Vec<usize> = p.iter().filter(keep).copied().collect();
            let nx: Vec<usize> = x.iter().filter(keep).copied().collect();
            r.push(v);
            expand(r, np, nx, differs, out);
            r.pop();
            p.remove(0);
            x.push(v);
        }
    }
    let mut out = Vec::new();
    expand(&mut Vec::new(), order.to_vec(), Vec::new(), differs, &mut out);
    let pos = |i: usize| order.iter().position(|&o| o == i).unwrap_or(usize::MAX);
    for c in &mut out {
        c.sort_by_key(|&i| pos(i));
    }
    out.sort_by(|a, b| {
        let ka: Vec<usize> = a.iter().map(|&i| pos(i)).collect();
        let kb: Vec<usize> = b.iter().map(|&i| pos(i)).collect();
        ka.cmp(&kb)
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `differs` from a list of significantly different pairs.
    fn differs(n: usize, pairs: &[(usize, usize)]) -> Vec<Vec<bool>> {
        let mut d = vec![vec![false; n]; n];
        for &(a, b) in pairs {
            d[a][b] = true;
            d[b][a] = true;
        }
        d
    }

    #[test]
    fn overlapping_groups_get_chained_letters() {
        // 0-2, 0-3 and 1-3 differ: groups {0,1}, {1,2}, {2,3}.
        let g = letter_groups(&[0, 1, 2, 3], &differs(4, &[(0, 2), (0, 3), (1, 3)]));
        assert_eq!(g, vec![vec![0, 1], vec![1, 2], vec![2, 3]]);
    }

    #[test]
    fn no_difference_is_one_group_and_all_different_is_one_each() {
        assert_eq!(letter_groups(&[2, 0, 1], &differs(3, &[])), vec![vec![2, 0, 1]]);
        let all = differs(3, &[(0, 1), (0, 2), (1, 2)]);
        assert_eq!(letter_groups(&[2, 0, 1], &all), vec![vec![2], vec![0], vec![1]]);
    }

    #[test]
    fn letters_run_past_z() {
        assert_eq!(letter_of(0), "A");
        assert_eq!(letter_of(25), "Z");
        assert_eq!(letter_of(26), "a");
        assert_eq!(letter_of(52), "A53");
    }
}
