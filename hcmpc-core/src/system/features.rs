//! The model's input layout, as data.

use crate::error::ConfigError;
use crate::zeroable::Zeroable;

/// One input feature of a system's model.
///
/// `repr(C, u16)`: a tag and a `u16`, so that all-zero bytes are `State(0)` (a model is
/// allocated zeroed, [`Zeroable`], then loaded).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C, u16)]
pub enum Feature {
    /// State component `i` as it is (a position, a velocity).
    State(u16),
    /// The cosine of state component `i` (an angle: the model sees it without its winding).
    Cos(u16),
    /// The sine of state component `i`.
    Sin(u16),
    /// Action component `j`.
    Action(u16),
}

impl Feature {
    /// Whether the feature names a component of a system of `state` states and `action`
    /// actions.
    pub const fn fits(self, state: usize, action: usize) -> bool {
        match self {
            Feature::State(i) | Feature::Cos(i) | Feature::Sin(i) => (i as usize) < state,
            Feature::Action(j) => (j as usize) < action,
        }
    }

    /// The feature's value for state `s` and action `a` (0 for a component out of range,
    /// which [`FeatureMap::new`] refuses beforehand).
    #[inline]
    pub fn value(self, s: &[f32], a: &[f32]) -> f32 {
        match self {
            Feature::State(i) => s.get(i as usize).copied().unwrap_or(0.0),
            Feature::Cos(i) => libm::cosf(s.get(i as usize).copied().unwrap_or(0.0)),
            Feature::Sin(i) => libm::sinf(s.get(i as usize).copied().unwrap_or(0.0)),
            Feature::Action(j) => a.get(j as usize).copied().unwrap_or(0.0),
        }
    }
}

/// The `F` features of a model, in the order its network reads them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct FeatureMap<const F: usize> {
    features: [Feature; F],
}

// SAFETY: `repr(C, u16)`: the tag 0 is `State` and its payload a `u16`; zero is `State(0)`.
unsafe impl Zeroable for Feature {}
// SAFETY: an array of `Feature`s.
unsafe impl<const F: usize> Zeroable for FeatureMap<F> {}

impl<const F: usize> FeatureMap<F> {
    /// Checked: every feature names a component of a system of `state` states and `action`
    /// actions, else [`ConfigError::Feature`] with the first one that does not. A `const fn`.
    pub const fn new(features: [Feature; F], state: usize, action: usize) -> Result<Self, ConfigError> {
        let mut i = 0;
        while i < F {
            #[allow(clippy::indexing_slicing)] // i < F: the loop bound is the array's length.
            let f = features[i];
            if !f.fits(state, action) {
                return Err(ConfigError::Feature { index: i });
            }
            i += 1;
        }
        Ok(Self { features })
    }

    /// The features.
    pub fn features(&self) -> &[Feature; F] {
        &self.features
    }

    /// Whether every feature fits a system of `state` states and `action` actions.
    pub fn fits(&self, state: usize, action: usize) -> bool {
        self.check(state, action).is_ok()
    }

    /// [`fits`](Self::fits), naming the first feature that does not
    /// ([`ConfigError::Feature`]).
    pub fn check(&self, state: usize, action: usize) -> Result<(), ConfigError> {
        match self.features.iter().position(|f| !f.fits(state, action)) {
            Some(index) => Err(ConfigError::Feature { index }),
            None => Ok(()),
        }
    }

    /// The raw (unnormalized) features of `(s, a)`.
    #[inline]
    pub fn raw<const S: usize, const A: usize>(&self, s: &[f32; S], a: &[f32; A]) -> [f32; F] {
        core::array::from_fn(|i| self.features.get(i).map_or(0.0, |f| f.value(s, a)))
    }
}
