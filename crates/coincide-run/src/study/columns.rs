//! A study's runs as columns: one typed vector per field, named as the CSV's header
//! names them, for front ends that work in columns (numpy, pandas). A value a run does
//! not have is NaN in a number column and empty in a text column, as in the CSV.

use super::{RunResult, RunRow};

/// One column of a study's runs.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Numbers (NaN where a run has none).
    F64(Vec<f64>),
    /// Whole numbers (run indices, seeds).
    U64(Vec<u64>),
    /// Half-steps (0 where a run failed; `status` tells).
    I64(Vec<i64>),
    Bool(Vec<bool>),
    /// Words (`ok`, `failed`, an error's text; empty where absent).
    Text(Vec<String>),
}

impl Column {
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::U64(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::Bool(v) => v.len(),
            Column::Text(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The columns of [`super::runs_csv`], in its order, with its names.
pub fn run_columns(rows: &[RunRow]) -> Vec<(&'static str, Column)> {
    let f = |g: &dyn Fn(&RunRow) -> f64| Column::F64(rows.iter().map(g).collect());
    let side_status = |v: &Option<RunResult>| match v {
        None => String::new(),
        Some(u) if u.error_um().is_some() => "ok".to_string(),
        Some(_) => "failed".to_string(),
    };
    let side_error = |v: &Option<RunResult>, k: usize| {
        v.as_ref()
            .and_then(RunResult::error_um)
            .map_or(f64::NAN, |e| e[k])
    };
    let error = |r: &RunRow, k: usize| r.result.error_um().map_or(f64::NAN, |e| e[k]);
    let joint = |k: usize| {
        Column::I64(
            rows.iter()
                .map(|r| r.result.joint_error_half_steps().map_or(0, |j| j[k]))
                .collect(),
        )
    };
    vec![
        ("run", Column::U64(rows.iter().map(|r| r.index).collect())),
        ("value", f(&|r| r.value.unwrap_or(f64::NAN))),
        (
            "seed",
            Column::U64(rows.iter().map(|r| r.draw.seed).collect()),
        ),
        ("start_waist_deg", f(&|r| r.draw.start_deg[0])),
        ("start_shoulder_deg", f(&|r| r.draw.start_deg[1])),
        ("start_elbow_deg", f(&|r| r.draw.start_deg[2])),
        ("travel_waist_deg", f(&|r| r.draw.travel_deg[0])),
        ("travel_shoulder_deg", f(&|r| r.draw.travel_deg[1])),
        ("travel_elbow_deg", f(&|r| r.draw.travel_deg[2])),
        (
            "lowest_face_mm",
            f(&|r| r.lowest_face_mm.unwrap_or(f64::NAN)),
        ),
        (
            "status",
            Column::Text(
                rows.iter()
                    .map(|r| side_status(&Some(r.result.clone())))
                    .collect(),
            ),
        ),
        ("error_x_um", f(&|r| error(r, 0))),
        ("error_y_um", f(&|r| error(r, 1))),
        ("waist_half_steps", joint(0)),
        ("shoulder_half_steps", joint(1)),
        ("elbow_half_steps", joint(2)),
        (
            "contact",
            Column::Bool(
                rows.iter()
                    .map(|r| matches!(r.result, RunResult::Failed { contact: true, .. }))
                    .collect(),
            ),
        ),
        (
            "error",
            Column::Text(
                rows.iter()
                    .map(|r| match &r.result {
                        RunResult::Failed { error, .. } => error.clone(),
                        RunResult::Ok { .. } => String::new(),
                    })
                    .collect(),
            ),
        ),
        (
            "uncompensated_status",
            Column::Text(rows.iter().map(|r| side_status(&r.uncompensated)).collect()),
        ),
        (
            "uncompensated_error_x_um",
            f(&|r| side_error(&r.uncompensated, 0)),
        ),
        (
            "uncompensated_error_y_um",
            f(&|r| side_error(&r.uncompensated, 1)),
        ),
        (
            "model_only_status",
            Column::Text(rows.iter().map(|r| side_status(&r.model_only)).collect()),
        ),
        (
            "model_only_error_x_um",
            f(&|r| side_error(&r.model_only, 0)),
        ),
        (
            "model_only_error_y_um",
            f(&|r| side_error(&r.model_only, 1)),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::Draw;

    fn row(index: u64, result: RunResult) -> RunRow {
        RunRow {
            index,
            draw: Draw {
                seed: 7 + index,
                start_deg: [-8.0, 38.0, 277.0],
                travel_deg: [1.0, -1.0, 0.5],
            },
            value: None,
            lowest_face_mm: Some(4.5),
            result,
            uncompensated: None,
            model_only: None,
        }
    }

    #[test]
    fn the_columns_are_the_csvs_in_its_order_and_values() {
        let rows = vec![
            row(
                0,
                RunResult::Ok {
                    error_x_um: 12.5,
                    error_y_um: -3.25,
                    joint_error_half_steps: [1, 0, -1],
                },
            ),
            row(1, RunResult::failed("a seek found nothing")),
        ];
        let csv = crate::study::runs_csv(&rows);
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
        let cols = run_columns(&rows);
        let names: Vec<&str> = cols.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, header);
        assert!(cols.iter().all(|(_, c)| c.len() == 2));
        // Every number of the CSV's first row is the column's first value.
        let first: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
        for ((name, col), text) in cols.iter().zip(&first) {
            match col {
                Column::F64(v) if text.is_empty() => assert!(v[0].is_nan(), "{name}"),
                Column::F64(v) => {
                    assert_eq!(v[0], text.parse::<f64>().unwrap_or(f64::NAN), "{name}")
                }
                Column::U64(v) => assert_eq!(v[0].to_string(), *text, "{name}"),
                Column::I64(v) => assert_eq!(v[0].to_string(), *text, "{name}"),
                Column::Bool(v) => assert_eq!(v[0].to_string(), *text, "{name}"),
                Column::Text(v) => assert_eq!(v[0], *text, "{name}"),
            }
        }
        let Column::Text(errors) = &cols[17].1 else {
            panic!("error is a text column")
        };
        assert_eq!(errors[1], "a seek found nothing");
    }
}
