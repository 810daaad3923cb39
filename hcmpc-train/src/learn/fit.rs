//! Supervised fitting with Adam: the dynamics model on eq. 2.4 (normalized MSE) and the
//! imitation policy on eq. 2.8 (behaviour cloning). Both minimise the batch mean of
//! `½‖y − t‖²`; minibatches are drawn by a seeded permutation per epoch.

use crate::learn::nn::{Adam, Net, Workspace, mse_loss};
use hcmpc_core::rng::{ControlRng, SeedableRng, below};

/// Sample-major data: `x` is `n x inputs`, `y` is `n x outputs`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Samples {
    /// Inputs, `n x inputs`.
    pub x: Vec<f32>,
    /// Targets, `n x outputs`.
    pub y: Vec<f32>,
    /// Width of an input.
    pub inputs: usize,
    /// Width of a target.
    pub outputs: usize,
}

impl Samples {
    /// Samples from sample-major `x` and `y` (their lengths must agree).
    pub fn new(x: Vec<f32>, y: Vec<f32>, inputs: usize, outputs: usize) -> Self {
        assert_eq!(x.len() % inputs, 0);
        assert_eq!(x.len() / inputs, y.len() / outputs);
        Self { x, y, inputs, outputs }
    }
    /// Samples in the set.
    pub fn len(&self) -> usize {
        self.x.len() / self.inputs
    }
    /// Whether the set has no sample.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Feature-major copies of the samples `idx` (inputs and targets).
    fn gather(&self, idx: &[usize], xb: &mut Vec<f32>, yb: &mut Vec<f32>) {
        let b = idx.len();
        xb.clear();
        xb.resize(self.inputs * b, 0.0);
        yb.clear();
        yb.resize(self.outputs * b, 0.0);
        for (n, &k) in idx.iter().enumerate() {
            for i in 0..self.inputs {
                xb[i * b + n] = self.x[k * self.inputs + i];
            }
            for o in 0..self.outputs {
                yb[o * b + n] = self.y[k * self.outputs + o];
            }
        }
    }
}

/// Mean `½‖y − t‖²` of the net over all samples (in chunks; no gradient).
pub fn evaluate(net: &Net, data: &Samples) -> f64 {
    if data.is_empty() {
        return f64::NAN;
    }
    let (mut ws, mut xb, mut yb, mut dy) = (Workspace::default(), Vec::new(), Vec::new(), Vec::new());
    let idx: Vec<usize> = (0..data.len()).collect();
    let mut total = 0.0;
    for chunk in idx.chunks(2048) {
        data.gather(chunk, &mut xb, &mut yb);
        net.forward(&xb, chunk.len(), &mut ws);
        total += mse_loss(ws.output(), &yb, chunk.len(), &mut dy) * chunk.len() as f64;
    }
    total / data.len() as f64
}

/// Per-epoch losses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochLoss {
    /// Mean training loss of the epoch.
    pub train: f64,
    /// Validation loss after the epoch.
    pub val: f64,
}

/// `epochs` passes of Adam over `train` in minibatches of `batch` (the last one smaller),
/// shuffled by a stream seeded with `seed`; the validation loss after every epoch.
/// `on_epoch` sees each epoch's losses (progress reporting).
#[allow(clippy::too_many_arguments)]
pub fn fit(
    net: &mut Net,
    adam: &mut Adam,
    train: &Samples,
    val: &Samples,
    epochs: usize,
    batch: usize,
    seed: u64,
    mut on_epoch: impl FnMut(usize, EpochLoss),
) -> Vec<EpochLoss> {
    assert!(batch > 0);
    let mut rng = ControlRng::seed_from_u64(seed);
    let n = train.len();
    let mut order: Vec<usize> = (0..n).collect();
    let (mut ws, mut xb, mut yb, mut dy) = (Workspace::default(), Vec::new(), Vec::new(), Vec::new());
    let mut grad = vec![0.0f32; net.len()];
    let mut out = Vec::with_capacity(epochs);
    for e in 0..epochs {
        // Fisher-Yates with Lemire's bounded draw: deterministic for a seed.
        for i in (1..n).rev() {
            let j = below(&mut rng, (i + 1) as u32) as usize;
            order.swap(i, j);
        }
        let mut total = 0.0;
        for chunk in order.chunks(batch) {
            train.gather(chunk, &mut xb, &mut yb);
            net.forward(&xb, chunk.len(), &mut ws);
            total += mse_loss(ws.output(), &yb, chunk.len(), &mut dy) * chunk.len() as f64;
            grad.fill(0.0);
            net.backward(&mut ws, &dy, &mut grad);
            adam.step(&mut net.params, &grad);
        }
        let l = EpochLoss { train: if n > 0 { total / n as f64 } else { f64::NAN }, val: evaluate(net, val) };
        on_epoch(e, l);
        out.push(l);
    }
    out
}

/// [`fit`] as the stages run it: a progress bar `label` from `ctx`, every epoch's losses
/// appended to `log` as `[round, epoch, train, val]`; returns the last epoch's (NaN without
/// epochs).
#[allow(clippy::too_many_arguments)]
pub fn fit_logged(
    ctx: &crate::run::Ctx<'_>,
    label: &str,
    round: usize,
    net: &mut Net,
    adam: &mut Adam,
    (train, val): (&Samples, &Samples),
    (epochs, batch, seed): (usize, usize, u64),
    log: &mut Vec<[f64; 4]>,
) -> EpochLoss {
    let bar = ctx.bar(epochs, label);
    let losses = fit(net, adam, train, val, epochs, batch, seed, |_, l| {
        bar.set_message(format!("train {:.4} val {:.4}", l.train, l.val));
        bar.inc(1);
    });
    bar.finish_and_clear();
    for (e, l) in losses.iter().enumerate() {
        log.push([round as f64, (e + 1) as f64, l.train, l.val]);
    }
    losses.last().copied().unwrap_or(EpochLoss { train: f64::NAN, val: f64::NAN })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::OBS;
    use hcmpc_core::mlp::Activation;
    use hcmpc_core::rng::uniform;

    /// Behaviour cloning of a known expert `a = tanh(W o)`: the loss falls far and the fit is
    /// deterministic for a seed.
    #[test]
    fn cloning_a_known_target_reduces_the_loss_deterministically() {
        let mut r = ControlRng::seed_from_u64(3);
        let w: Vec<f32> = (0..26).map(|_| uniform(&mut r, -1.0, 1.0)).collect();
        let expert = |o: &[f32]| -> [f32; 2] {
            core::array::from_fn(|k| {
                hcmpc_core::mlp::tanh((0..OBS).map(|i| w[k * OBS + i] * o[i]).sum::<f32>())
            })
        };
        let make = |n: usize, r: &mut ControlRng| {
            let x: Vec<f32> = (0..n * OBS).map(|_| uniform(r, -1.0, 1.0)).collect();
            let y: Vec<f32> = x.chunks(OBS).flat_map(expert).collect();
            Samples::new(x, y, OBS, 2)
        };
        let (train, val) = (make(2000, &mut r), make(300, &mut r));
        let run = || {
            let mut net = Net::new(&[OBS, 32, 32, 2], Activation::Tanh, Activation::Tanh);
            net.init(&mut ControlRng::seed_from_u64(9), 1.0);
            let before = evaluate(&net, &val);
            let mut adam = Adam::new(net.len(), 3e-3);
            let losses = fit(&mut net, &mut adam, &train, &val, 40, 64, 17, |_, _| {});
            (before, losses, net)
        };
        let (before, losses, net) = run();
        let after = losses.last().unwrap().val;
        assert!(after < before / 20.0, "{before} -> {after}");
        assert!(losses.last().unwrap().train < losses[0].train);
        let (_, losses2, net2) = run();
        assert_eq!(losses, losses2);
        assert!(net.params.iter().zip(&net2.params).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
