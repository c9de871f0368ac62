//! The cells study's budgets per cells count (and strategy): `--cells-budgets
//! [STRATEGY:]CELLS=BUDGET,…`, its parsing, its check against the study, and which budgets
//! each (strategy, cells) pair is captured at. Running the captures is `cells`'.

use super::CellsStudy;
use crate::tradeoff::{StrategyKind, TradeoffError};

/// The budgets of one cells count, for one strategy or (`strategy: None`) for every one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CellsBudgets {
    pub strategy: Option<StrategyKind>,
    pub cells: u32,
    /// Budgets in poses.
    pub budgets: Vec<u32>,
}

impl std::str::FromStr for CellsBudgets {
    type Err = String;

    /// "8=300,1000,3000" or "adaptive:1=10000,20000".
    fn from_str(s: &str) -> Result<CellsBudgets, String> {
        let (key, list) = s.split_once('=').ok_or_else(|| {
            format!("`{s}` is not [STRATEGY:]CELLS=BUDGET,BUDGET,… (e.g. 8=300,1000,3000)")
        })?;
        let (strategy, cells) = match key.split_once(':') {
            Some((k, n)) => {
                (Some(k.parse::<StrategyKind>().map_err(|e| format!("`{s}`: {e}"))?), n)
            }
            None => (None, key),
        };
        let cells = cells
            .trim()
            .parse()
            .map_err(|_| format!("`{s}`: `{}` is not a cells count", cells.trim()))?;
        let budgets = list
            .split(',')
            .map(|b| {
                b.trim()
                    .parse()
                    .map_err(|_| format!("`{s}`: `{}` is not a budget in poses", b.trim()))
            })
            .collect::<Result<Vec<u32>, String>>()?;
        Ok(CellsBudgets { strategy, cells, budgets })
    }
}

impl CellsBudgets {
    /// "adaptive:1" or "8": what the entry names.
    fn key(&self) -> String {
        match self.strategy {
            Some(k) => format!("{}:{}", k.name(), self.cells),
            None => self.cells.to_string(),
        }
    }
}

impl CellsStudy {
    /// The budgets of `strategy` at `cells` per side: its own entry of `cells_budgets`, else
    /// the cells count's for every strategy, else `budgets`.
    pub fn budgets_of(&self, strategy: StrategyKind, cells: u32) -> &[u32] {
        let find = |s: Option<StrategyKind>| {
            self.cells_budgets.iter().find(|e| e.cells == cells && e.strategy == s)
        };
        find(Some(strategy)).or_else(|| find(None)).map_or(&self.budgets, |e| &e.budgets)
    }

    /// Every budget some cells count of `strategy` is captured at, in increasing order.
    pub(super) fn budgets_of_strategy(&self, strategy: StrategyKind) -> Vec<u32> {
        let mut all: Vec<u32> =
            self.cells.iter().flat_map(|&n| self.budgets_of(strategy, n)).copied().collect();
        all.sort_unstable();
        all.dedup();
        all
    }

    /// Captures per material and rig: every (strategy, cells, budget).
    pub(super) fn captures(&self) -> usize {
        let per = |k: StrategyKind| self.cells.iter().map(move |&n| self.budgets_of(k, n).len());
        self.strategies.iter().flat_map(|&k| per(k)).sum()
    }
}

/// Every entry of `cells_budgets` names one of the study's cells counts (and strategies),
/// once, with at least one budget and none of 0 poses; every pair has a budget.
pub(super) fn check(study: &CellsStudy) -> Result<(), TradeoffError> {
    let bad =
        |message: String| TradeoffError::BadArgument { what: "--cells-budgets".into(), message };
    for (k, e) in study.cells_budgets.iter().enumerate() {
        if !study.cells.contains(&e.cells) {
            let n = e.cells;
            return Err(bad(format!("{n} cells is not one of --cells ({:?})", study.cells)));
        }
        if let Some(s) = e.strategy.filter(|s| !study.strategies.contains(s)) {
            return Err(bad(format!("{} is not one of the study's strategies", s.name())));
        }
        if study.cells_budgets[..k].iter().any(|f| f.key() == e.key()) {
            return Err(bad(format!("{} cells is named twice", e.key())));
        }
        if e.budgets.is_empty() || e.budgets.contains(&0) {
            return Err(bad(format!(
                "{} cells: budgets must be at least 1 pose each ({:?})",
                e.key(),
                e.budgets
            )));
        }
    }
    for &k in &study.strategies {
        if let Some(&n) = study.cells.iter().find(|&&n| study.budgets_of(k, n).is_empty()) {
            return Err(TradeoffError::BadArgument {
                what: "--budgets".into(),
                message: format!("no budget for {} at {n} cells", k.name()),
            });
        }
    }
    Ok(())
}
