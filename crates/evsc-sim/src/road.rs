//! Road friction under each wheel.

use serde::{Deserialize, Serialize};

/// A stretch of road with its own friction, between two X positions [m].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Patch {
    pub x_from: f64,
    pub x_to: f64,
    pub mu: f64,
}

/// Friction as a function of the contact point's global position.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Road {
    /// The same μ everywhere.
    Uniform { mu: f64 },
    /// `mu_left` where Y > `y_split`, `mu_right` elsewhere (μ-split).
    Split {
        mu_left: f64,
        mu_right: f64,
        #[serde(default)]
        y_split: f64,
    },
    /// `mu` except on the patches (μ changing along the path); the first patch containing X wins.
    Patches { mu: f64, patches: Vec<Patch> },
}

impl Default for Road {
    fn default() -> Self {
        Road::Uniform { mu: 0.85 }
    }
}

impl Road {
    /// μ at global position (x, y).
    pub fn mu_at(&self, x: f64, y: f64) -> f64 {
        match self {
            Road::Uniform { mu } => *mu,
            Road::Split { mu_left, mu_right, y_split } => {
                if y > *y_split {
                    *mu_left
                } else {
                    *mu_right
                }
            }
            Road::Patches { mu, patches } => {
                patches.iter().find(|p| x >= p.x_from && x < p.x_to).map_or(*mu, |p| p.mu)
            }
        }
    }

    /// Replaces every friction value by `mu` (the `--mu` override): a split or patched road
    /// becomes uniform.
    pub fn with_mu(&self, mu: f64) -> Road {
        Road::Uniform { mu }
    }

    /// Every friction value on the road with a key naming it.
    pub fn values(&self) -> Vec<(String, f64)> {
        match self {
            Road::Uniform { mu } => vec![("road.mu".into(), *mu)],
            Road::Split { mu_left, mu_right, .. } => {
                vec![("road.mu_left".into(), *mu_left), ("road.mu_right".into(), *mu_right)]
            }
            Road::Patches { mu, patches } => {
                let mut v = vec![("road.mu".into(), *mu)];
                for (i, p) in patches.iter().enumerate() {
                    v.push((format!("road.patches[{i}].mu"), p.mu));
                }
                v
            }
        }
    }

    /// The lowest friction anywhere on this road (the summary's `mu`; during a run the controller is
    /// told the lowest μ under the four wheels at that moment).
    pub fn nominal(&self) -> f64 {
        self.values().iter().map(|(_, m)| *m).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups() {
        assert_eq!(Road::Uniform { mu: 0.3 }.mu_at(5.0, -2.0), 0.3);
        let s = Road::Split { mu_left: 0.9, mu_right: 0.2, y_split: 0.0 };
        assert_eq!((s.mu_at(0.0, 0.5), s.mu_at(0.0, -0.5)), (0.9, 0.2));
        let p = Road::Patches { mu: 0.9, patches: vec![Patch { x_from: 10.0, x_to: 20.0, mu: 0.3 }] };
        assert_eq!((p.mu_at(5.0, 0.0), p.mu_at(15.0, 0.0), p.mu_at(25.0, 0.0)), (0.9, 0.3, 0.9));
    }

    #[test]
    fn toml_forms() {
        let r: Road = toml::from_str("kind = \"split\"\nmu_left = 0.8\nmu_right = 0.1\n").unwrap();
        assert_eq!(r, Road::Split { mu_left: 0.8, mu_right: 0.1, y_split: 0.0 });
        assert!(toml::from_str::<Road>("kind = \"uniform\"\nmu = 0.8\nfoo = 1\n").is_err());
        assert!(toml::from_str::<Road>("kind = \"ice\"\n").is_err());
    }
}
