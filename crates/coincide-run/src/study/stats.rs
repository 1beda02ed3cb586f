//! Summary statistics of a study's column.

use serde::{Deserialize, Serialize};

/// Mean, standard deviation (n − 1), min, max, range and median of a column.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub range: f64,
    pub median: f64,
}

impl Summary {
    /// The summary of `v`, `None` when it is empty. Sums run in the order given (a
    /// study passes its rows in index order, so shards merge to the same bits).
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        let mut sorted = v.to_vec();
        sorted.sort_by(f64::total_cmp);
        let min = sorted[0];
        let max = sorted[sorted.len() - 1];
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 {
            sorted[mid]
        } else {
            0.5 * (sorted[mid - 1] + sorted[mid])
        };
        Some(Self {
            n: v.len(),
            mean,
            std: var.sqrt(),
            min,
            max,
            range: max - min,
            median,
        })
    }
}

pub(crate) fn stats_line(name: &str, v: Option<&Summary>, unit: &str) -> String {
    match v {
        Some(v) => format!(
            "  {name:<16} mean {:>+10.1}  std {:>9.1}  median {:>+10.1}  min {:>+10.1}  max {:>+10.1}  range {:>9.1} {unit}\n",
            v.mean, v.std, v.median, v.min, v.max, v.range
        ),
        None => format!("  {name:<16} no run finished\n"),
    }
}

#[cfg(test)]
mod tests {
    use super::Summary;

    #[test]
    fn summary_of_a_small_column_by_hand() {
        let s = Summary::of(&[4.0, 1.0, 3.0, 2.0]).expect("not empty");
        assert_eq!((s.n, s.min, s.max, s.range), (4, 1.0, 4.0, 3.0));
        assert_eq!(s.mean, 2.5);
        assert_eq!(s.median, 2.5);
        // Sample variance of 1..4: 5/3.
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        let odd = Summary::of(&[5.0, -1.0, 2.0]).expect("not empty");
        assert_eq!(odd.median, 2.0);
        assert_eq!(Summary::of(&[7.0]).map(|s| s.std), Some(0.0));
        assert!(Summary::of(&[]).is_none());
    }
}
