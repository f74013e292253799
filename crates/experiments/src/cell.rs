//! A table's cell: the mean and standard error over seeds of one figure, shared by the
//! tables and the assistance comparison (its own file, so neither imports the other).

use serde::{Deserialize, Serialize};

use super::Rates;
use sa_stats::{mean, std_err};

/// Mean and standard error over seeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub mean: f64,
    pub se: f64,
}

impl Cell {
    pub fn of(xs: &[f64]) -> Cell {
        Cell {
            mean: mean(xs),
            se: std_err(xs),
        }
    }

    /// One rate of each seed's figures.
    pub fn of_rates(per_seed: &[Rates], f: impl Fn(&Rates) -> f64) -> Cell {
        Cell::of(&per_seed.iter().map(f).collect::<Vec<_>>())
    }
}
