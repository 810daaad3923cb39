//! The reset distribution and its seeded draws (splitmix64, reproduced bit for bit by
//! `scripts/parity/gym_systems.py`).

use std::f64::consts::PI;

/// splitmix64: tiny, and the same numbers in the reference script (`engine` imports nothing of
/// the crate, so it has its own copy of `sim::parity`'s).
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// The generator of `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` from the top 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// `lo + (hi - lo) * u`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// A standard normal from two consecutive draws (Box–Muller, the cosine branch):
    /// `sqrt(-2 ln(1 - u1)) cos(2 pi u2)`; `1 - u1` is in `(0, 1]`, so the log is finite.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.unit();
        let u2 = self.unit();
        (-2.0 * (1.0 - u1).ln()).sqrt() * (2.0 * PI * u2).cos()
    }
}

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
