use super::*;
use hcmpc_core::rng::{ControlRng, SeedableRng, uniform};

fn rng(seed: u64) -> ControlRng {
    ControlRng::seed_from_u64(seed)
}

fn random_net(sizes: &[usize], hidden: Activation, output: Activation, seed: u64) -> Net {
    let mut n = Net::new(sizes, hidden, output);
    let mut r = rng(seed);
    n.init(&mut r, 1.0);
    for p in n.params.iter_mut() {
        *p += uniform(&mut r, -0.05, 0.05); // nonzero biases too
    }
    n
}

/// Feature-major random inputs.
fn inputs(n_in: usize, batch: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut r = rng(seed);
    (0..n_in * batch).map(|_| uniform(&mut r, -scale, scale)).collect()
}

fn column(x: &[f32], n_in: usize, batch: usize, n: usize) -> Vec<f32> {
    (0..n_in).map(|i| x[i * batch + n]).collect()
}

/// f64 reference with the exact tanh, for finite differences.
fn reference(net: &Net, params: &[f64], x: &[f64]) -> Vec<f64> {
    let mut a = x.to_vec();
    let last = net.spans().len() - 1;
    for (l, s) in net.spans().iter().enumerate() {
        let act = if l == last { net.output } else { net.hidden };
        let mut out = vec![0.0; s.outputs];
        for (o, y) in out.iter_mut().enumerate() {
            let mut acc = params[s.bias + o];
            for (i, xi) in a.iter().enumerate() {
                acc += params[s.weight + o * s.inputs + i] * xi;
            }
            *y = match act {
                Activation::Identity => acc,
                Activation::Relu => acc.max(0.0),
                Activation::Tanh => acc.tanh(),
            };
        }
        a = out;
    }
    a
}

fn ref_loss(net: &Net, params: &[f64], x: &[f32], t: &[f32], batch: usize) -> f64 {
    let (ni, no) = (net.inputs(), net.outputs());
    let mut loss = 0.0;
    for n in 0..batch {
        let xn: Vec<f64> = column(x, ni, batch, n).iter().map(|v| *v as f64).collect();
        let y = reference(net, params, &xn);
        for o in 0..no {
            let e = y[o] - t[o * batch + n] as f64;
            loss += 0.5 * e * e;
        }
    }
    loss / batch as f64
}

#[test]
fn forward_equals_the_core_bitwise() {
    fn check<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        hidden: Activation,
        output: Activation,
        seed: u64,
    ) {
        let net = random_net(&[I, H1, H2, O], hidden, output, seed);
        let mlp = net.to_mlp::<I, H1, H2, O>().unwrap();
        let batch = 37;
        let x = inputs(I, batch, seed + 100, 3.0);
        let mut ws = Workspace::default();
        net.forward(&x, batch, &mut ws);
        for n in 0..batch {
            let xn: [f32; I] = column(&x, I, batch, n).try_into().unwrap();
            let y = mlp.forward(&xn);
            for (o, y) in y.iter().enumerate() {
                assert_eq!(y.to_bits(), ws.output()[o * batch + n].to_bits(), "sample {n} output {o}");
            }
        }
        assert_eq!(Net::from_mlp(&*mlp), net);
    }
    for seed in 0..4 {
        check::<8, 64, 64, 4>(Activation::Relu, Activation::Identity, seed);
        check::<13, 32, 32, 2>(Activation::Tanh, Activation::Tanh, seed);
        check::<7, 13, 9, 3>(Activation::Relu, Activation::Tanh, seed);
        check::<5, 6, 7, 1>(Activation::Tanh, Activation::Identity, seed);
    }
}

#[test]
fn gradients_match_finite_differences() {
    for (hidden, output, seed) in [
        (Activation::Tanh, Activation::Tanh, 1),
        (Activation::Relu, Activation::Identity, 2),
        (Activation::Tanh, Activation::Identity, 3),
    ] {
        let net = random_net(&[5, 7, 6, 3], hidden, output, seed);
        let batch = 9;
        let x = inputs(5, batch, seed + 10, 1.5);
        let t = inputs(3, batch, seed + 20, 0.8);
        let mut ws = Workspace::default();
        net.forward(&x, batch, &mut ws);
        let mut dy = Vec::new();
        let loss = mse_loss(ws.output(), &t, batch, &mut dy);
        let mut grad = vec![0.0f32; net.len()];
        net.backward(&mut ws, &dy, &mut grad);
        let p64: Vec<f64> = net.params.iter().map(|v| *v as f64).collect();
        let l64 = ref_loss(&net, &p64, &x, &t, batch);
        assert!((loss - l64).abs() < 1e-5 * l64.max(1e-3), "{loss} vs {l64}");
        let h = 1e-5;
        let mut worst = 0.0f64;
        for k in 0..net.len() {
            let mut p = p64.clone();
            p[k] += h;
            let up = ref_loss(&net, &p, &x, &t, batch);
            p[k] -= 2.0 * h;
            let down = ref_loss(&net, &p, &x, &t, batch);
            let fd = (up - down) / (2.0 * h);
            let err = (grad[k] as f64 - fd).abs() / (fd.abs() + 1e-3);
            worst = worst.max(err);
        }
        assert!(worst < 2e-3, "{hidden:?}/{output:?}: worst relative gradient error {worst:e}");
    }
}

#[test]
fn jvp_matches_finite_differences_and_is_the_adjoint_of_backward() {
    let net = random_net(&[6, 8, 8, 2], Activation::Tanh, Activation::Tanh, 7);
    let batch = 5;
    let x = inputs(6, batch, 8, 1.0);
    let mut ws = Workspace::default();
    net.forward(&x, batch, &mut ws);
    let v = inputs(net.len(), 1, 9, 1.0);
    let jv = net.jvp(&ws, &v);
    let p64: Vec<f64> = net.params.iter().map(|v| *v as f64).collect();
    let h = 1e-5;
    for n in 0..batch {
        let xn: Vec<f64> = column(&x, 6, batch, n).iter().map(|v| *v as f64).collect();
        let up: Vec<f64> = p64.iter().zip(&v).map(|(p, v)| p + h * *v as f64).collect();
        let down: Vec<f64> = p64.iter().zip(&v).map(|(p, v)| p - h * *v as f64).collect();
        let (yu, yd) = (reference(&net, &up, &xn), reference(&net, &down, &xn));
        for o in 0..2 {
            let fd = (yu[o] - yd[o]) / (2.0 * h);
            let got = jv[o * batch + n] as f64;
            assert!((got - fd).abs() < 2e-3 * fd.abs() + 1e-4, "jvp {got} vs fd {fd}");
        }
    }
    // <u, J v> = <Jᵀ u, v>.
    let u = inputs(2, batch, 10, 1.0);
    let mut jtu = vec![0.0f32; net.len()];
    net.backward(&mut ws, &u, &mut jtu);
    let a: f64 = u.iter().zip(&jv).map(|(a, b)| *a as f64 * *b as f64).sum();
    let b: f64 = jtu.iter().zip(&v).map(|(a, b)| *a as f64 * *b as f64).sum();
    assert!((a - b).abs() < 1e-4 * a.abs().max(1.0), "{a} vs {b}");
}

#[test]
fn fisher_vector_product_equals_the_explicit_matrix() {
    let net = random_net(&[3, 4, 4, 2], Activation::Tanh, Activation::Tanh, 11);
    let batch = 4;
    let x = inputs(3, batch, 12, 1.0);
    let std = [0.5f32, 2.0];
    let mut ws = Workspace::default();
    net.forward(&x, batch, &mut ws);
    // Explicit J (outputs*batch x params) from unit tangents.
    let p = net.len();
    let mut jac = vec![vec![0.0f64; p]; 2 * batch];
    for k in 0..p {
        let mut e = vec![0.0f32; p];
        e[k] = 1.0;
        let col = net.jvp(&ws, &e);
        for (r, c) in col.iter().enumerate() {
            jac[r][k] = *c as f64;
        }
    }
    let v = inputs(p, 1, 13, 1.0);
    let fv = fisher_vector_product(&net, &mut ws, &std, &v);
    for k in 0..p {
        let mut expect = 0.0f64;
        for (r, row) in jac.iter().enumerate() {
            let o = r / batch;
            let jv: f64 = row.iter().zip(&v).map(|(a, b)| a * *b as f64).sum();
            expect += row[k] * jv / (std[o] as f64 * std[o] as f64) / batch as f64;
        }
        assert!((fv[k] as f64 - expect).abs() < 1e-4 * expect.abs().max(1e-2), "{k}: {} vs {expect}", fv[k]);
    }
}

#[test]
fn adam_minimises_a_quadratic_and_follows_the_paper() {
    let mut adam = Adam::new(2, 0.1);
    let mut p = vec![3.0f32, -2.0];
    // First step: m̂ = g, v̂ = g², so the step is lr * g / (|g| + ε) = lr * sign(g).
    adam.step(&mut p, &[4.0, -0.5]);
    assert!((p[0] - 2.9).abs() < 1e-6 && (p[1] + 1.9).abs() < 1e-6, "{p:?}");
    for _ in 0..2000 {
        let g = [2.0 * p[0], 2.0 * p[1]];
        adam.step(&mut p, &g);
    }
    assert!(p[0].abs() < 1e-2 && p[1].abs() < 1e-2, "{p:?}");
}

#[test]
fn training_fits_a_known_function() {
    // y = sin(x0) * x1 on [-1, 1]^2 with Adam: the loss falls by two orders of magnitude.
    let mut net = Net::new(&[2, 32, 32, 1], Activation::Tanh, Activation::Identity);
    let mut r = rng(5);
    net.init(&mut r, 1.0);
    let batch = 64;
    let mut adam = Adam::new(net.len(), 1e-2);
    let (mut ws, mut dy, mut grad) = (Workspace::default(), Vec::new(), vec![0.0f32; net.len()]);
    let mut first = None;
    let mut last = 0.0;
    for step in 0..600 {
        let x = inputs(2, batch, 1000 + step, 1.0);
        let t: Vec<f32> = (0..batch).map(|n| x[n].sin() * x[batch + n]).collect();
        net.forward(&x, batch, &mut ws);
        last = mse_loss(ws.output(), &t, batch, &mut dy);
        first.get_or_insert(last);
        grad.fill(0.0);
        net.backward(&mut ws, &dy, &mut grad);
        adam.step(&mut net.params, &grad);
    }
    assert!(last < first.unwrap() / 100.0, "{first:?} -> {last}");
}
