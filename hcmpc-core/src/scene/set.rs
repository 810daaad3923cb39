//! A scene: up to `M` shapes, stored inline.

use super::shape::{Disc, Shape};
use crate::arm::Obstacle;
use crate::error::ConfigError;

/// The default capacity of a scene: eight shapes.
pub const MAX_SHAPES: usize = 8;

/// Up to `M` shapes, stored inline (no allocation). Pass [`as_slice`](Self::as_slice) on, so
/// that code is not copied per `M`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Scene<const M: usize = MAX_SHAPES> {
    shapes: heapless::Vec<Shape, M>,
}

/// A scene of the default capacity, [`MAX_SHAPES`].
pub type Scene8 = Scene<MAX_SHAPES>;

impl<const M: usize> Scene<M> {
    /// The empty scene (nothing to keep clear of: every clearance is `+∞`).
    pub const fn new() -> Self {
        Self { shapes: heapless::Vec::new() }
    }

    /// A scene of `shapes` (each already checked by its constructor); more than `M` is
    /// [`ConfigError::TooManyShapes`].
    pub fn new_checked(shapes: &[Shape]) -> Result<Self, ConfigError> {
        heapless::Vec::from_slice(shapes)
            .map(|shapes| Self { shapes })
            .map_err(|_| ConfigError::TooManyShapes)
    }

    /// The scene of today's sphere obstacles, one disc each, in their order; more than `M` is
    /// [`ConfigError::TooManyShapes`]. The clearance of a 2-link chain to it is the arm's to
    /// its obstacles, bit for bit.
    pub fn from_obstacles(obstacles: &[Obstacle]) -> Result<Self, ConfigError> {
        let mut scene = Self::new();
        for o in obstacles {
            // An obstacle passed the same checks a disc makes; this cannot fail.
            scene.push(Shape::Disc(Disc::new(o.centre(), o.radius())?))?;
        }
        Ok(scene)
    }

    /// Appends a shape; a full scene is [`ConfigError::TooManyShapes`] (and stays as it was).
    pub fn push(&mut self, shape: Shape) -> Result<(), ConfigError> {
        self.shapes.push(shape).map_err(|_| ConfigError::TooManyShapes)
    }

    /// The shapes, in the order they were given.
    pub fn as_slice(&self) -> &[Shape] {
        self.shapes.as_slice()
    }

    /// The number of shapes.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// No shape.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// The capacity `M`.
    pub const fn capacity(&self) -> usize {
        M
    }
}

impl<const M: usize> TryFrom<&[Obstacle]> for Scene<M> {
    type Error = ConfigError;
    /// [`Scene::from_obstacles`].
    fn try_from(obstacles: &[Obstacle]) -> Result<Self, ConfigError> {
        Self::from_obstacles(obstacles)
    }
}

#[cfg(feature = "defmt")]
impl<const M: usize> defmt::Format for Scene<M> {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "Scene {}", self.as_slice())
    }
}
