//! Training mathematics for the dense MLPs f_θ and μ_φ: batched f32 forward and backward
//! passes, Jacobian-vector products with respect to the parameters, the Fisher-vector product
//! of a Gaussian policy (stage 3's TRPO), and Adam.
//!
//! # Why hand-written, not candle/burn/dfdx
//! * **The exported network is the one the core runs.** The forward pass here follows the
//!   core's arithmetic contract (`hcmpc_core::mlp`): every pre-activation is the chain
//!   `fma(w₁, x₁, fma(w₀, x₀, b))…` of correctly rounded fused multiply-adds (`f32::mul_add`)
//!   in input order, ReLU as the core's (NaN passes), tanh = [`hcmpc_core::mlp::tanh`]. Activations are stored
//!   feature-major (`x[i][n]`, one row per feature over the minibatch), so the inner loop runs
//!   over samples and vectorises while each sample's summation order stays the contract's: the
//!   training forward equals `Mlp::forward` **bit for bit** (tested on random networks), so the
//!   loss that is minimised is the loss of the network that ships. An ML framework picks its
//!   own GEMM blocking, FMA and tanh, and would leave us a bound instead of an equality.
//! * **The networks are small** (8→64→64→4 and 13→32→32→2; the thesis profile 2x500): a
//!   framework's graph, allocator and dependency tree (hundreds of crates, minutes of build)
//!   buy nothing at this size.
//! * Everything is deterministic: fixed summation orders, no threads inside a pass, so the same
//!   seed gives the same weights bit for bit.
//!
//! # Layout
//! A [`Net`] holds all parameters in one flat `Vec<f32>` ([`Net::params`]): per layer the
//! weight rows (`w[o][i]` at `o * inputs + i`, the core's `Dense::weight[o][i]`), then the
//! biases. Gradients, Adam's moments and the tangent vectors of [`Net::jvp`] use the same
//! layout, so TRPO's conjugate gradient works on plain slices.
//!
//! # Derivatives
//! ReLU: 1 where the output is > 0. tanh: `1 − y²` with `y` the core's approximation, i.e. the
//! derivative of the exact tanh at the point (the approximation's own derivative differs by
//! about 1e-6; the finite-difference tests bound it).

use hcmpc_core::mlp::{Activation, Dense, Mlp, tanh};
use rand_core::Rng;

/// A heap value with all bytes zero: the core's one helper (its large types are
/// `Zeroable`; building them on the stack first would overflow 2 MiB test stacks for the
/// thesis sizes).
pub use hcmpc_core::zeroable::boxed as boxed_zeroed;

#[inline(always)]
fn relu(x: f32) -> f32 {
    // The core's: NaN passes (x < 0 is false for NaN).
    if x < 0.0 { 0.0 } else { x }
}

#[inline(always)]
fn activate(act: Activation, xs: &mut [f32]) {
    match act {
        Activation::Identity => {}
        Activation::Relu => xs.iter_mut().for_each(|x| *x = relu(*x)),
        Activation::Tanh => xs.iter_mut().for_each(|x| *x = tanh(*x)),
    }
}

/// `d act / d z` expressed through the activation's output `y`, multiplied into `g`.
#[inline(always)]
fn activation_backward(act: Activation, y: &[f32], g: &mut [f32]) {
    match act {
        Activation::Identity => {}
        // Gradient only where the output is > 0 (also 0 for a NaN output).
        Activation::Relu => g.iter_mut().zip(y).for_each(|(g, y)| {
            if y.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
                *g = 0.0
            }
        }),
        Activation::Tanh => g.iter_mut().zip(y).for_each(|(g, y)| *g *= 1.0 - y * y),
    }
}

/// Sum of `a[n] * b[n]` with 16 fixed partial sums (vectorises; the order is fixed, so the
/// result is deterministic).
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, ra) = a.as_chunks::<16>();
    let (cb, rb) = b.as_chunks::<16>();
    for (x, y) in ca.iter().zip(cb) {
        for k in 0..16 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    acc.iter().sum::<f32>() + tail
}

#[inline]
fn sum(a: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, ra) = a.as_chunks::<16>();
    for x in ca {
        for k in 0..16 {
            acc[k] += x[k];
        }
    }
    acc.iter().sum::<f32>() + ra.iter().sum::<f32>()
}

/// Whether this CPU runs the AVX-512 copies of the backward pass and the JVP.
#[cfg(target_arch = "x86_64")]
fn wide() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("avx512f")
}

/// `y += w * x` elementwise.
#[inline]
fn axpy(w: f32, x: &[f32], y: &mut [f32]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += w * x;
    }
}

/// `y = fma(w, x, y)` elementwise: the core's contract per sample. `f32::mul_add` is a call
/// into the C library's `fmaf` unless FMA is enabled where it is inlined, so on x86-64 the
/// loop runs in an FMA-enabled copy (vectorised `vfmadd`) when the CPU has FMA; the result is
/// the same correctly rounded value either way.
#[inline]
fn fused_axpy(w: f32, x: &[f32], y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2,fma")]
        fn with_fma(w: f32, x: &[f32], y: &mut [f32]) {
            for (y, x) in y.iter_mut().zip(x) {
                *y = w.mul_add(*x, *y);
            }
        }
        // SAFETY: the CPU has AVX2 and FMA (checked just above).
        unsafe { with_fma(w, x, y) };
        return;
    }
    for (y, x) in y.iter_mut().zip(x) {
        *y = w.mul_add(*x, *y);
    }
}

/// Where one layer's parameters live in the flat vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerSpan {
    /// Fan-in.
    pub inputs: usize,
    /// Fan-out.
    pub outputs: usize,
    /// Offset of `w[0][0]`.
    pub weight: usize,
    /// Offset of `b[0]`.
    pub bias: usize,
}

/// A dense MLP `sizes[0] → sizes[1] → … → sizes[L]`, the hidden activation after every layer
/// but the last, `output` after the last.
#[derive(Clone, Debug, PartialEq)]
pub struct Net {
    sizes: Vec<usize>,
    spans: Vec<LayerSpan>,
    /// Activation after every hidden layer.
    pub hidden: Activation,
    /// Activation after the last layer.
    pub output: Activation,
    /// Every weight and bias (see the module notes for the layout).
    pub params: Vec<f32>,
}

/// Activations of one minibatch, kept for the backward pass and reused between batches.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    batch: usize,
    /// `acts[0]` the input, `acts[l + 1]` layer l's output; feature-major.
    acts: Vec<Vec<f32>>,
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
}

impl Workspace {
    /// The network output of the last [`Net::forward`], feature-major (`y[o * batch + n]`).
    pub fn output(&self) -> &[f32] {
        self.acts.last().map_or(&[], |v| v.as_slice())
    }
    /// Samples in the last forward pass.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

impl Net {
    /// Zero parameters.
    pub fn new(sizes: &[usize], hidden: Activation, output: Activation) -> Self {
        assert!(sizes.len() >= 2 && sizes.iter().all(|&s| s > 0), "bad sizes {sizes:?}");
        let mut spans = Vec::new();
        let mut off = 0;
        for w in sizes.windows(2) {
            let (i, o) = (w[0], w[1]);
            spans.push(LayerSpan { inputs: i, outputs: o, weight: off, bias: off + i * o });
            off += i * o + o;
        }
        Self { sizes: sizes.to_vec(), spans, hidden, output, params: vec![0.0; off] }
    }

    /// Random initialisation: weights uniform in `±sqrt(6 / (fan_in + fan_out))` (Glorot),
    /// biases 0. The last layer is scaled by `last_scale` (small outputs at the start).
    pub fn init<R: Rng + ?Sized>(&mut self, rng: &mut R, last_scale: f32) {
        let n = self.spans.len();
        for (l, s) in self.spans.clone().iter().enumerate() {
            let lim = (6.0 / (s.inputs + s.outputs) as f64).sqrt() as f32;
            let scale = if l + 1 == n { lim * last_scale } else { lim };
            for w in &mut self.params[s.weight..s.bias] {
                *w = (hcmpc_core::rng::uniform01(rng) * 2.0 - 1.0) * scale;
            }
            self.params[s.bias..s.bias + s.outputs].fill(0.0);
        }
    }

    /// Layer sizes, input first.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Input width.
    pub fn inputs(&self) -> usize {
        self.sizes[0]
    }
    /// Output width.
    pub fn outputs(&self) -> usize {
        *self.sizes.last().expect("sizes has >= 2 entries")
    }
    /// Where each layer's parameters are.
    pub fn spans(&self) -> &[LayerSpan] {
        &self.spans
    }
    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.params.len()
    }
    /// Whether the network has no parameter.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    fn act_of(&self, l: usize) -> Activation {
        if l + 1 == self.spans.len() { self.output } else { self.hidden }
    }

    /// Forward pass over `batch` samples given feature-major (`x[i * batch + n]`); the output
    /// is [`Workspace::output`]. Follows the core's arithmetic contract per sample.
    pub fn forward(&self, x: &[f32], batch: usize, ws: &mut Workspace) {
        assert_eq!(x.len(), self.inputs() * batch, "input is not inputs x batch");
        ws.batch = batch;
        ws.acts.resize(self.sizes.len(), Vec::new());
        ws.acts[0].clear();
        ws.acts[0].extend_from_slice(x);
        for (l, s) in self.spans.iter().enumerate() {
            let (done, rest) = ws.acts.split_at_mut(l + 1);
            let input = &done[l];
            let out = &mut rest[0];
            out.clear();
            out.resize(s.outputs * batch, 0.0);
            let w = &self.params[s.weight..s.bias];
            let b = &self.params[s.bias..s.bias + s.outputs];
            for o in 0..s.outputs {
                let acc = &mut out[o * batch..(o + 1) * batch];
                acc.fill(b[o]);
                let row = &w[o * s.inputs..(o + 1) * s.inputs];
                for (i, &wi) in row.iter().enumerate() {
                    fused_axpy(wi, &input[i * batch..(i + 1) * batch], acc);
                }
            }
            activate(self.act_of(l), out);
        }
    }

    /// One sample, the plain way (what `Mlp::forward` computes).
    pub fn forward_one(&self, x: &[f32]) -> Vec<f32> {
        let mut ws = Workspace::default();
        self.forward(x, 1, &mut ws);
        ws.output().to_vec()
    }

    /// Backward pass after [`forward`](Self::forward): `dy` is dL/d(output), feature-major;
    /// the parameter gradient is **added** into `grad` (same layout as `params`). This is the
    /// vector-Jacobian product `Jᵀ dy` summed over the batch.
    pub fn backward(&self, ws: &mut Workspace, dy: &[f32], grad: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if wide() {
            #[target_feature(enable = "avx2,fma,avx512f")]
            fn wide_copy(net: &Net, ws: &mut Workspace, dy: &[f32], grad: &mut [f32]) {
                net.backward_body(ws, dy, grad)
            }
            // SAFETY: the CPU has AVX2, FMA and AVX-512F (`wide`).
            unsafe { wide_copy(self, ws, dy, grad) };
            return;
        }
        self.backward_body(ws, dy, grad)
    }

    /// [`backward`](Self::backward)'s body, inlined into a copy compiled for the CPU's widest
    /// vectors: the same operations in the same order (fixed partial sums, no contraction), so
    /// the same bits; a plain build ran it on SSE2 only (a native build's stage 1 was faster).
    #[inline(always)]
    fn backward_body(&self, ws: &mut Workspace, dy: &[f32], grad: &mut [f32]) {
        let batch = ws.batch;
        assert_eq!(dy.len(), self.outputs() * batch);
        assert_eq!(grad.len(), self.params.len());
        let mut g = std::mem::take(&mut ws.grad_a);
        let mut gin = std::mem::take(&mut ws.grad_b);
        g.clear();
        g.extend_from_slice(dy);
        for l in (0..self.spans.len()).rev() {
            let s = self.spans[l];
            // g: dL/d(output of layer l) -> dL/dz.
            activation_backward(self.act_of(l), &ws.acts[l + 1], &mut g);
            let x = &ws.acts[l];
            let (gw, gb) = grad[s.weight..].split_at_mut(s.inputs * s.outputs);
            for o in 0..s.outputs {
                let go = &g[o * batch..(o + 1) * batch];
                gb[o] += sum(go);
                let row = &mut gw[o * s.inputs..(o + 1) * s.inputs];
                for (i, gwi) in row.iter_mut().enumerate() {
                    *gwi += dot(go, &x[i * batch..(i + 1) * batch]);
                }
            }
            if l == 0 {
                break;
            }
            gin.clear();
            gin.resize(s.inputs * batch, 0.0);
            let w = &self.params[s.weight..s.bias];
            for i in 0..s.inputs {
                let gi = &mut gin[i * batch..(i + 1) * batch];
                for o in 0..s.outputs {
                    axpy(w[o * s.inputs + i], &g[o * batch..(o + 1) * batch], gi);
                }
            }
            std::mem::swap(&mut g, &mut gin);
        }
        ws.grad_a = g;
        ws.grad_b = gin;
    }

    /// Jacobian-vector product with respect to the parameters: the directional derivative of
    /// the outputs along the parameter tangent `v` (flat layout), feature-major over the
    /// batch of the last [`forward`](Self::forward) (which must have run on the same input).
    pub fn jvp(&self, ws: &Workspace, v: &[f32]) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if wide() {
            #[target_feature(enable = "avx2,fma,avx512f")]
            fn wide_copy(net: &Net, ws: &Workspace, v: &[f32]) -> Vec<f32> {
                net.jvp_body(ws, v)
            }
            // SAFETY: the CPU has AVX2, FMA and AVX-512F (`wide`).
            return unsafe { wide_copy(self, ws, v) };
        }
        self.jvp_body(ws, v)
    }

    /// [`jvp`](Self::jvp)'s body (as [`backward_body`](Self::backward_body)).
    #[inline(always)]
    fn jvp_body(&self, ws: &Workspace, v: &[f32]) -> Vec<f32> {
        let batch = ws.batch;
        assert_eq!(v.len(), self.params.len());
        let mut dx: Vec<f32> = vec![0.0; self.inputs() * batch];
        for (l, s) in self.spans.iter().enumerate() {
            let x = &ws.acts[l];
            let y = &ws.acts[l + 1];
            let w = &self.params[s.weight..s.bias];
            let vw = &v[s.weight..s.bias];
            let vb = &v[s.bias..s.bias + s.outputs];
            let mut dz = vec![0.0f32; s.outputs * batch];
            for o in 0..s.outputs {
                let acc = &mut dz[o * batch..(o + 1) * batch];
                acc.fill(vb[o]);
                for i in 0..s.inputs {
                    axpy(vw[o * s.inputs + i], &x[i * batch..(i + 1) * batch], acc);
                    if l > 0 {
                        axpy(w[o * s.inputs + i], &dx[i * batch..(i + 1) * batch], acc);
                    }
                }
            }
            activation_backward(self.act_of(l), y, &mut dz);
            dx = dz;
        }
        dx
    }

    /// The core's network with these parameters (sizes must be `I → H1 → H2 → O`).
    pub fn to_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &self,
    ) -> Result<Box<Mlp<I, H1, H2, O>>, String> {
        let mut m = boxed_zeroed::<Mlp<I, H1, H2, O>>();
        self.write_mlp(&mut m)?;
        Ok(m)
    }

    /// Writes these parameters into a core network in place (no large stack temporaries).
    pub fn write_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        &self,
        m: &mut Mlp<I, H1, H2, O>,
    ) -> Result<(), String> {
        if self.sizes != [I, H1, H2, O] {
            return Err(format!("network has sizes {:?}, expected {:?}", self.sizes, [I, H1, H2, O]));
        }
        m.hidden = self.hidden;
        m.output = self.output;
        fn copy<const A: usize, const B: usize>(p: &[f32], s: &LayerSpan, d: &mut Dense<A, B>) {
            for (o, row) in d.weight.iter_mut().enumerate() {
                row.copy_from_slice(&p[s.weight + o * A..s.weight + (o + 1) * A]);
            }
            d.bias.copy_from_slice(&p[s.bias..s.bias + B]);
        }
        copy(&self.params, &self.spans[0], &mut m.l1);
        copy(&self.params, &self.spans[1], &mut m.l2);
        copy(&self.params, &self.spans[2], &mut m.l3);
        Ok(())
    }

    /// Appends the network to a run file.
    pub fn encode(&self, e: &mut crate::learn::data::Enc) {
        e.usize(self.sizes.len());
        self.sizes.iter().for_each(|s| e.usize(*s));
        e.usize(self.hidden as usize);
        e.usize(self.output as usize);
        e.f32s(&self.params);
    }

    /// Reads what [`encode`](Self::encode) wrote.
    pub fn decode(d: &mut crate::learn::data::Dec<'_>) -> Result<Self, crate::learn::data::DecodeError> {
        let n = d.usize()?;
        if !(2..=8).contains(&n) {
            return Err(crate::learn::data::DecodeError::NetDepth(n));
        }
        let sizes = (0..n).map(|_| d.usize()).collect::<Result<Vec<_>, _>>()?;
        if sizes.iter().any(|s| !(1..=100_000).contains(s)) {
            return Err(crate::learn::data::DecodeError::NetSizes(sizes));
        }
        let act = |c: usize| {
            u8::try_from(c)
                .ok()
                .and_then(Activation::from_code)
                .ok_or(crate::learn::data::DecodeError::Activation(c))
        };
        let (hidden, output) = (act(d.usize()?)?, act(d.usize()?)?);
        let mut net = Net::new(&sizes, hidden, output);
        let p = d.f32s_exact(net.len(), "network parameters")?;
        net.params = p;
        Ok(net)
    }

    /// A trainer network holding the core network's parameters.
    pub fn from_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        m: &Mlp<I, H1, H2, O>,
    ) -> Self {
        let mut n = Net::new(&[I, H1, H2, O], m.hidden, m.output);
        let mut put = |l: usize, w: &[f32], b: &[f32]| {
            let s = n.spans[l];
            n.params[s.weight..s.bias].copy_from_slice(w);
            n.params[s.bias..s.bias + s.outputs].copy_from_slice(b);
        };
        put(0, m.l1.weight.as_flattened(), &m.l1.bias);
        put(1, m.l2.weight.as_flattened(), &m.l2.bias);
        put(2, m.l3.weight.as_flattened(), &m.l3.bias);
        n
    }
}

/// Fisher-vector product of a Gaussian policy N(μ_φ(o), diag σ²) with fixed σ:
/// `F v = (1/N) Σ_n J_nᵀ diag(σ⁻²) J_n v`, J_n = ∂μ(o_n)/∂φ (TRPO's curvature, stage 3). `ws`
/// holds the forward pass over the N observations.
pub fn fisher_vector_product(net: &Net, ws: &mut Workspace, std: &[f32], v: &[f32]) -> Vec<f32> {
    let batch = ws.batch;
    assert_eq!(std.len(), net.outputs());
    let mut jv = net.jvp(ws, v);
    for (o, s) in std.iter().enumerate() {
        let w = 1.0 / (s * s * batch as f32);
        jv[o * batch..(o + 1) * batch].iter_mut().for_each(|x| *x *= w);
    }
    let mut out = vec![0.0f32; net.len()];
    net.backward(ws, &jv, &mut out);
    out
}

/// Adam (Kingma & Ba) on a flat parameter vector.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first-moment estimate.
    pub beta1: f32,
    /// Decay of the second-moment estimate.
    pub beta2: f32,
    /// ε of the denominator.
    pub eps: f32,
    /// First-moment estimate per parameter.
    pub m: Vec<f32>,
    /// Second-moment estimate per parameter.
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl Adam {
    /// Appends the optimiser state to a run file.
    pub fn encode(&self, e: &mut crate::learn::data::Enc) {
        for v in [self.lr, self.beta1, self.beta2, self.eps] {
            e.f32(v);
        }
        e.u64(self.t);
        e.f32s(&self.m);
        e.f32s(&self.v);
    }

    /// Reads what [`encode`](Self::encode) wrote, for `n` parameters.
    pub fn decode(
        d: &mut crate::learn::data::Dec<'_>,
        n: usize,
    ) -> Result<Self, crate::learn::data::DecodeError> {
        let (lr, beta1, beta2, eps) = (d.f32()?, d.f32()?, d.f32()?, d.f32()?);
        let t = d.u64()?;
        let m = d.f32s_exact(n, "Adam first moments")?;
        let v = d.f32s_exact(n, "Adam second moments")?;
        Ok(Self { lr, beta1, beta2, eps, m, v, t })
    }

    /// Moments zero; β₁ = 0.9, β₂ = 0.999, ε = 1e-8 (the paper's defaults).
    pub fn new(n: usize, lr: f32) -> Self {
        Self { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// One update `θ ← θ − lr · m̂ / (sqrt(v̂) + ε)` with bias-corrected moments.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        assert_eq!(params.len(), self.m.len());
        assert_eq!(grad.len(), self.m.len());
        self.t += 1;
        let t = self.t.min(i32::MAX as u64) as i32;
        let c1 = 1.0 - (self.beta1 as f64).powi(t);
        let c2 = 1.0 - (self.beta2 as f64).powi(t);
        let step = (self.lr as f64 * c2.sqrt() / c1) as f32;
        let eps = (self.eps as f64 * c2.sqrt()) as f32;
        let (b1, b2) = (self.beta1, self.beta2);
        for ((p, g), (m, v)) in params.iter_mut().zip(grad).zip(self.m.iter_mut().zip(self.v.iter_mut())) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() + eps);
        }
    }
}

/// Mean over the batch of `½‖y − t‖²` and its gradient `(y − t) / batch` (feature-major,
/// `t` the targets in the output's layout). Loss accumulated in f64.
pub fn mse_loss(y: &[f32], t: &[f32], batch: usize, dy: &mut Vec<f32>) -> f64 {
    assert_eq!(y.len(), t.len());
    dy.clear();
    let inv = 1.0 / batch as f32;
    let mut loss = 0.0f64;
    for (a, b) in y.iter().zip(t) {
        let e = a - b;
        loss += 0.5 * (e as f64) * (e as f64);
        dy.push(e * inv);
    }
    loss / batch as f64
}

#[cfg(test)]
mod tests;
