//! Discrete actions factored into named dimensions.
//!
//! The copilot's control-sharing rule picks, among the actions it finds good enough, the one
//! that agrees with the pilot's action in the most dimensions. That needs nothing of a scene
//! but this table: which dimensions an action has and which value it takes in each.

/// One dimension of an action, e.g. the lander's steering with values left / none / right.
#[derive(Debug, PartialEq, Eq)]
pub struct ActionDim {
    pub name: &'static str,
    pub values: &'static [&'static str],
}

/// A scene's discrete action set. Action `a` takes value `components[a][d]` in dimension `d`.
#[derive(Debug, PartialEq, Eq)]
pub struct ActionSpace {
    pub dims: &'static [ActionDim],
    pub components: &'static [&'static [u8]],
}

impl ActionSpace {
    pub fn len(&self) -> usize {
        self.components.len()
    }

    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }

    pub fn components(&self, action: usize) -> &'static [u8] {
        self.components[action]
    }

    /// How many dimensions the two actions agree in (the similarity of the paper's eq. 3).
    pub fn agreement(&self, a: usize, b: usize) -> usize {
        self.components[a]
            .iter()
            .zip(self.components[b])
            .filter(|(x, y)| x == y)
            .count()
    }

    /// The action with the given components, if the space has one.
    pub fn find(&self, components: &[u8]) -> Option<usize> {
        self.components.iter().position(|c| *c == components)
    }

    /// A readable name such as `left+main`, for logs and the HUD.
    pub fn describe(&self, action: usize) -> String {
        self.components[action]
            .iter()
            .zip(self.dims)
            .map(|(&v, d)| d.values[v as usize])
            .collect::<Vec<_>>()
            .join("+")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    static DIMS: &[ActionDim] = &[
        ActionDim {
            name: "a",
            values: &["x", "y"],
        },
        ActionDim {
            name: "b",
            values: &["p", "q", "r"],
        },
    ];
    static SPACE: ActionSpace = ActionSpace {
        dims: DIMS,
        components: &[&[0, 0], &[0, 1], &[1, 2]],
    };

    #[test]
    fn agreement_counts_equal_dimensions() {
        assert_eq!(SPACE.agreement(0, 0), 2);
        assert_eq!(SPACE.agreement(0, 1), 1);
        assert_eq!(SPACE.agreement(0, 2), 0);
        assert_eq!(SPACE.find(&[1, 2]), Some(2));
        assert_eq!(SPACE.find(&[1, 0]), None);
        assert_eq!(SPACE.describe(2), "y+r");
    }
}
