//! The reset distribution and its seeded draws (splitmix64, reproduced bit for bit by
//! `scripts/parity/gym_systems.py`).

pub use crate::rng::SplitMix64;

/// The noise added to each entry of a reset vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Noise {
    /// `U(-half_width, half_width)`.
    Uniform {
        /// Half the interval's width.
        half_width: f64,
    },
    /// `std * N(0, 1)`.
    Normal {
        /// The standard deviation.
        std: f64,
    },
}

impl Noise {
    fn draw(self, rng: &mut SplitMix64) -> f64 {
        match self {
            Self::Uniform { half_width } => rng.uniform(-half_width, half_width),
            Self::Normal { std } => std * rng.normal(),
        }
    }
}

/// A reset distribution: `qpos[i] = qpos_center[i] + noise`, then `qvel[i] = qvel_center[i] +
/// noise`, drawn in that order (all of `qpos`, then all of `qvel`) from `SplitMix64::new(seed)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Reset {
    /// The centre of `qpos` (the model's `qpos0` for gymnasium's systems).
    pub qpos_center: Vec<f64>,
    /// The noise on each `qpos` entry.
    pub qpos_noise: Noise,
    /// The centre of `qvel`.
    pub qvel_center: Vec<f64>,
    /// The noise on each `qvel` entry.
    pub qvel_noise: Noise,
}

impl Reset {
    /// The start of seed `seed`: `(qpos, qvel)`.
    pub fn draw(&self, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = SplitMix64::new(seed);
        let qpos = self.qpos_center.iter().map(|c| c + self.qpos_noise.draw(&mut rng)).collect();
        let qvel = self.qvel_center.iter().map(|c| c + self.qvel_noise.draw(&mut rng)).collect();
        (qpos, qvel)
    }
}
