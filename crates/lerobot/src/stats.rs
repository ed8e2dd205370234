//! Per-dimension statistics of a feature, with the keys LeRobot's `meta/stats.json` uses: `min`,
//! `max`, `mean`, `std` (population), `count` and the quantiles `q01`, `q10`, `q50`, `q90`,
//! `q99` (linear interpolation between order statistics, as numpy's default).

use serde_json::{Value, json};

/// The quantiles LeRobot records, with their keys.
const QUANTILES: [(&str, f64); 5] = [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)];

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let position = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (position.floor() as usize, position.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (position - lo as f64)
}

/// Statistics of `values` taken as rows of `width`, one entry per dimension (`count` is the
/// number of rows, in a one-element array).
pub fn of_rows(values: &[f32], width: usize) -> Value {
    let rows = values.len() / width;
    let mut out = serde_json::Map::new();
    let mut columns: Vec<Vec<f64>> = (0..width).map(|d| (0..rows).map(|r| values[r * width + d] as f64).collect()).collect();
    let per_dim = |f: &dyn Fn(&[f64]) -> f64, columns: &[Vec<f64>]| -> Vec<f64> { columns.iter().map(|c| f(c)).collect() };
    let mean = |c: &[f64]| c.iter().sum::<f64>() / c.len().max(1) as f64;
    out.insert("mean".into(), json!(per_dim(&mean, &columns)));
    let std = |c: &[f64]| {
        let m = mean(c);
        (c.iter().map(|x| (x - m).powi(2)).sum::<f64>() / c.len().max(1) as f64).sqrt()
    };
    out.insert("std".into(), json!(per_dim(&std, &columns)));
    for c in &mut columns {
        c.sort_by(f64::total_cmp);
    }
    if rows > 0 {
        out.insert("min".into(), json!(per_dim(&|c: &[f64]| c[0], &columns)));
        out.insert("max".into(), json!(per_dim(&|c: &[f64]| c[c.len() - 1], &columns)));
        for (key, q) in QUANTILES {
            out.insert(key.into(), json!(per_dim(&|c: &[f64]| quantile(c, q), &columns)));
        }
    }
    out.insert("count".into(), json!([rows]));
    Value::Object(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_two_dimensions() {
        // Rows (0, 10), (1, 20), (2, 30), (3, 40), (4, 50).
        let values: Vec<f32> = (0..5).flat_map(|i| [i as f32, 10.0 * (i + 1) as f32]).collect();
        let s = of_rows(&values, 2);
        assert_eq!(s["mean"], json!([2.0, 30.0]));
        assert_eq!(s["min"], json!([0.0, 10.0]));
        assert_eq!(s["max"], json!([4.0, 50.0]));
        assert_eq!(s["q50"], json!([2.0, 30.0]));
        assert!((s["q10"][0].as_f64().unwrap() - 0.4).abs() < 1e-12, "numpy's linear quantile: {}", s["q10"]);
        assert!((s["std"][0].as_f64().unwrap() - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(s["count"], json!([5]));
    }
}
