//! `[road]`: the road surface (friction coefficient μ), its default and field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// Road surface.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Road {
    /// Tire–road friction coefficient μ [-].
    pub mu: f64,
}

impl Default for Road {
    fn default() -> Self {
        Road { mu: 0.85 }
    }
}

impl Road {
    /// Every numeric field with its allowed range.
    pub fn fields(&self) -> [Field; 1] {
        [Field::new("road.mu", self.mu, 0.05, 1.5, "-")]
    }
}
