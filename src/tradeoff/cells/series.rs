//! The cells study's series — a material on a rig geometry with a strategy, its captures at
//! each cells per side in budget order — and what is read off them: the rig time to reach a
//! table error (log-log between budgets) and the gain of N cells over one at equal error.
//! Running the study is `cells`', the text `report`'s.

use super::{CellsRow, CellsStudy, RigGeometry};

/// The captures that form one curve of rig time against table error, but for the cells: a
/// material on a rig geometry with a strategy, its tables made one way.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub material: String,
    pub rig: RigGeometry,
    pub strategy: String,
    /// How its tables were made (`TableKind::name`).
    pub table: String,
}

impl Series {
    /// The series `row` belongs to.
    pub fn of(row: &CellsRow) -> Series {
        Series {
            material: row.material.clone(),
            rig: row.rig,
            strategy: row.strategy.clone(),
            table: row.table.clone(),
        }
    }

    /// Its captures at `cells` per side, in budget order.
    pub fn rows<'a>(&self, rows: &'a [CellsRow], cells: u32) -> Vec<&'a CellsRow> {
        rows.iter()
            .filter(|r| {
                r.cells == cells
                    && r.material == self.material
                    && r.rig == self.rig
                    && r.strategy == self.strategy
                    && r.table == self.table
            })
            .collect()
    }

    /// Its (rig s, table error) points at `cells` per side, in budget order.
    pub fn points(&self, rows: &[CellsRow], cells: u32) -> Vec<(f64, f64)> {
        self.rows(rows, cells).iter().filter_map(|r| Some((r.rig_s, r.table_error?))).collect()
    }

    /// "glossy 20 mm @ 400 mm grid resampled".
    pub fn label(&self) -> String {
        format!("{} {} {} {}", self.material, self.rig.label(), self.strategy, self.table)
    }
}

/// The rig time to reach the target error per series and cells.
#[derive(Clone, Debug, PartialEq)]
pub struct CellsReach {
    pub series: Series,
    pub cells: u32,
    /// Rig seconds at which the table error falls to the target (log-log interpolation between
    /// budgets), `None` when no budget reached it.
    pub rig_s: Option<f64>,
    /// The smallest table error any budget gave.
    pub best_error: Option<f64>,
}

/// Rig time at which `points` (rig s, error), in budget order, first reach `target`:
/// log-log interpolation between the last point above and the first at or below it.
pub fn rig_time_to(points: &[(f64, f64)], target: f64) -> Option<f64> {
    let ok: Vec<(f64, f64)> =
        points.iter().copied().filter(|(t, e)| *t > 0.0 && *e > 0.0 && e.is_finite()).collect();
    let k = ok.iter().position(|&(_, e)| e <= target)?;
    if k == 0 {
        return Some(ok[0].0);
    }
    let ((t0, e0), (t1, e1)) = (ok[k - 1], ok[k]);
    let f = (target.ln() - e0.ln()) / (e1.ln() - e0.ln());
    Some((t0.ln() + f * (t1.ln() - t0.ln())).exp())
}

/// Every series of `rows` in row order (the study's: material, rig, strategy).
pub fn series_of(rows: &[CellsRow]) -> Vec<Series> {
    let mut out: Vec<Series> = Vec::new();
    for r in rows {
        let s = Series::of(r);
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out
}

/// [`CellsReach`] of every series and cells in study order.
pub(super) fn reach_of(study: &CellsStudy, rows: &[CellsRow]) -> Vec<CellsReach> {
    let mut out = Vec::new();
    for series in series_of(rows) {
        for &n in &study.cells {
            let points = series.points(rows, n);
            out.push(CellsReach {
                series: series.clone(),
                cells: n,
                rig_s: rig_time_to(&points, study.target_error),
                best_error: points.iter().map(|p| p.1).min_by(f64::total_cmp),
            });
        }
    }
    out
}

/// The gain of `n` cells over one in `series` at the least error both reach: at the target
/// when both reach it, else at the larger of their best errors ([`gain_at`] there). (error
/// level, gain).
pub fn gain(rows: &[CellsRow], series: &Series, n: u32, target: f64) -> Option<(f64, Gain)> {
    let (one, many) = (series.points(rows, 1), series.points(rows, n));
    let best = |p: &[(f64, f64)]| p.iter().map(|x| x.1).min_by(f64::total_cmp);
    let level = best(&one)?.max(best(&many)?).max(target);
    Some((level, gain_at(rows, series, n, level)?))
}

/// The gain of `n` cells over one in `series` at the table error `level`, t₁/t_n: `Exact`
/// when both reach it between budgets; `AtLeast` when t_n is only bounded above — `n` cells
/// were at or below `level` already at their smallest budget — or t₁ below — one cell was
/// still above it at its largest budget (the table error falls with the budget). `None` when
/// `n` cells never reach it, or one cell reaches it at its smallest budget (t₁ bounded above
/// only).
pub fn gain_at(rows: &[CellsRow], series: &Series, n: u32, level: f64) -> Option<Gain> {
    let (one, many) = (series.points(rows, 1), series.points(rows, n));
    let first_below = |p: &[(f64, f64)]| p.first().is_some_and(|&(_, e)| e <= level);
    let t_many = rig_time_to(&many, level)?;
    let bounded = first_below(&many);
    match rig_time_to(&one, level) {
        Some(_) if first_below(&one) => None,
        Some(t) if bounded => Some(Gain::AtLeast(t / t_many)),
        Some(t) => Some(Gain::Exact(t / t_many)),
        None => one.iter().map(|p| p.0).max_by(f64::total_cmp).map(|t| Gain::AtLeast(t / t_many)),
    }
}

/// A gain in rig time at equal table error ([`gain_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Gain {
    Exact(f64),
    AtLeast(f64),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_time_to_a_target_interpolates_log_log_between_budgets() {
        // Error ∝ t^(−1/2): 10 % at 100 s, 5 % at 400 s; 7.07 % is reached at 200 s.
        let pts = [(100.0, 0.1), (400.0, 0.05), (1600.0, 0.025)];
        let t = rig_time_to(&pts, 0.1 / 2f64.sqrt()).unwrap();
        assert!((t / 200.0 - 1.0).abs() < 1e-12, "{t}");
        assert_eq!(rig_time_to(&pts, 0.2), Some(100.0));
        assert_eq!(rig_time_to(&pts, 0.01), None);
        // Four times less rig time for the same error: a gain of 4.
        let row = |cells, rig_s, e| CellsRow {
            material: "m".into(),
            rig: RigGeometry { sample_mm: 20.0, camera_mm: 400.0 },
            strategy: "grid".into(),
            table: "binned".into(),
            cells,
            rig_s,
            table_error: Some(e),
            ..CellsRow::default()
        };
        let rows: Vec<CellsRow> = pts
            .iter()
            .map(|&(t, e)| row(1, t, e))
            .chain(pts.iter().map(|&(t, e)| row(8, t / 4.0, e)))
            .collect();
        let series = Series::of(&rows[0]);
        let (level, g) = gain(&rows, &series, 8, 0.03).unwrap();
        assert!((level - 0.03).abs() < 1e-15, "{level}");
        assert!(matches!(g, Gain::Exact(g) if (g - 4.0).abs() < 1e-9), "{g:?}");
        // Both at 10 % at their smallest budgets: neither time is known, nor the gain.
        assert_eq!(gain_at(&rows, &series, 8, 0.1), None);
        match gain_at(&rows, &series, 8, 0.03) {
            Some(Gain::Exact(g)) => assert!((g - 4.0).abs() < 1e-9, "{g}"),
            other => panic!("{other:?}"),
        }
        // Four cells at half the error: one cell stops at 2.5 % (1,600 s of rig time), four
        // reach 2 % between their 100 and 400 s budgets, so one cell needs over 1,600 s.
        let mut rows = rows;
        rows.extend(pts.iter().map(|&(t, e)| row(4, t / 4.0, e / 2.0)));
        let four = rig_time_to(&series.points(&rows, 4), 0.02).unwrap();
        assert!(four > 100.0 && four < 400.0, "{four}");
        match gain_at(&rows, &series, 4, 0.02) {
            Some(Gain::AtLeast(g)) => assert!((g - 1600.0 / four).abs() < 1e-9, "{g}"),
            other => panic!("{other:?}"),
        }
        // Four cells are at 5 % at their smallest budget (25 s), which bounds their time only:
        // one cell's 400 s over it is a lower bound.
        match gain_at(&rows, &series, 4, 0.05) {
            Some(Gain::AtLeast(g)) => assert!((g - 16.0).abs() < 1e-9, "{g}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(gain_at(&rows, &series, 8, 0.001), None);
    }
}
