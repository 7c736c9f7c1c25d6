//! A small multi-layer perceptron in f32 with hand-written kernels, for the surrogate.
//!
//! At batch 8 a general tensor library spends its time in per-op overhead (a tch loop takes
//! ~1.3 s for the paper's 1000 iterations here); this one does the whole step in a few fused loops
//! over preallocated buffers: forward, backward, and AdamW, with the inner loops written so LLVM
//! vectorises them (AVX2 + FMA when the CPU has them, chosen at run time).
//!
//! Layers: Linear -> GELU -> ... -> Linear(1). Weights are stored input-major (`w[i * out + o]`).

// Reviewed unsafe: the kernels are compiled with `#[target_feature(enable = "avx2,fma")]`,
// which makes them unsafe to call; every call is behind the run-time feature check
// (`has_fast`) or needs no features. Nothing else in this file is unsafe.
#![allow(unsafe_code)]

use aquabot_types::rng::Rng;

/// Training loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Loss {
    Huber,
    L1,
    Mse,
}

#[derive(Clone, Debug)]
struct Linear {
    inp: usize,
    out: usize,
    w: Vec<f32>,
    b: Vec<f32>,
    // AdamW moments
    mw: Vec<f32>,
    vw: Vec<f32>,
    mb: Vec<f32>,
    vb: Vec<f32>,
}

impl Linear {
    /// PyTorch's default init: U(-1/sqrt(in), 1/sqrt(in)) for weights and biases.
    fn new(inp: usize, out: usize, rng: &mut Rng) -> Self {
        let bound = 1.0 / (inp as f64).sqrt();
        let w = (0..inp * out).map(|_| rng.range(-bound, bound) as f32).collect();
        let b = (0..out).map(|_| rng.range(-bound, bound) as f32).collect();
        Linear {
            inp,
            out,
            w,
            b,
            mw: vec![0.0; inp * out],
            vw: vec![0.0; inp * out],
            mb: vec![0.0; out],
            vb: vec![0.0; out],
        }
    }
}

/// The MLP and its optimiser state.
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    step: u32,
}

/// Per-batch buffers, reused across steps.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    batch: usize,
    /// Pre-activations and activations per layer; acts[0] is the input.
    pre: Vec<Vec<f32>>,
    acts: Vec<Vec<f32>>,
    grad: Vec<Vec<f32>>,
    gw: Vec<f32>,
}

/// AdamW settings (PyTorch defaults for betas and eps).
#[derive(Clone, Copy, Debug)]
pub struct AdamW {
    pub lr: f32,
    pub weight_decay: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
}

impl AdamW {
    pub fn new(lr: f64, weight_decay: f64) -> Self {
        AdamW { lr: lr as f32, weight_decay: weight_decay as f32, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

// GELU with a rational tanh: accurate to ~1e-3, and cheap.
const GELU_C: f32 = 0.797_884_6; // sqrt(2/pi)

#[inline(always)]
fn tanh_approx(x: f32) -> f32 {
    let x = x.clamp(-3.0, 3.0);
    let x2 = x * x;
    x * (27.0 + x2) / (27.0 + 9.0 * x2)
}

#[inline(always)]
fn gelu(x: f32) -> f32 {
    let u = GELU_C * (x + 0.044715 * x * x * x);
    0.5 * x * (1.0 + tanh_approx(u))
}

#[inline(always)]
fn gelu_grad(x: f32) -> f32 {
    let u = GELU_C * (x + 0.044715 * x * x * x);
    let t = tanh_approx(u);
    let du = GELU_C * (1.0 + 3.0 * 0.044715 * x * x);
    let dt = if u.abs() >= 3.0 {
        0.0
    } else {
        let u2 = u * u;
        // d/du [u (27 + u^2) / (27 + 9 u^2)]
        let num = (27.0 + 3.0 * u2) * (27.0 + 9.0 * u2) - u * (27.0 + u2) * 18.0 * u;
        num / ((27.0 + 9.0 * u2) * (27.0 + 9.0 * u2))
    };
    0.5 * (1.0 + t) + 0.5 * x * dt * du
}

// ---------------------------------------------------------------- kernels

macro_rules! kernels {
    ($($attr:meta)?; $fwd:ident, $bwd_in:ident, $bwd_w:ident) => {
        /// y[b, :] = bias + x[b, :] . W   (x: batch x inp, W: inp x out)
        $(#[$attr])?
        pub(super) unsafe fn $fwd(x: &[f32], batch: usize, inp: usize, w: &[f32], bias: &[f32], out: usize, y: &mut [f32]) {
            for bi in 0..batch {
                y[bi * out..(bi + 1) * out].copy_from_slice(bias);
            }
            for k in 0..inp {
                let wrow = &w[k * out..(k + 1) * out];
                for bi in 0..batch {
                    let xv = x[bi * inp + k];
                    if xv == 0.0 {
                        continue;
                    }
                    let yrow = &mut y[bi * out..(bi + 1) * out];
                    for (yj, wj) in yrow.iter_mut().zip(wrow) {
                        *yj = xv.mul_add(*wj, *yj);
                    }
                }
            }
        }
        /// dx[b, k] = sum_j dy[b, j] W[k, j]
        $(#[$attr])?
        pub(super) unsafe fn $bwd_in(dy: &[f32], batch: usize, out: usize, w: &[f32], inp: usize, dx: &mut [f32]) {
            for k in 0..inp {
                let wrow = &w[k * out..(k + 1) * out];
                for bi in 0..batch {
                    let drow = &dy[bi * out..(bi + 1) * out];
                    let mut acc = [0f32; 8];
                    let chunks = out / 8;
                    for c in 0..chunks {
                        for l in 0..8 {
                            acc[l] = drow[c * 8 + l].mul_add(wrow[c * 8 + l], acc[l]);
                        }
                    }
                    let mut s: f32 = acc.iter().sum();
                    for j in chunks * 8..out {
                        s += drow[j] * wrow[j];
                    }
                    dx[bi * inp + k] = s;
                }
            }
        }
        /// gw[k, :] = sum_b x[b, k] dy[b, :], then an AdamW step on W row by row (fused).
        $(#[$attr])?
        #[allow(clippy::too_many_arguments)]
        pub(super) unsafe fn $bwd_w(
            x: &[f32], dy: &[f32], batch: usize, inp: usize, out: usize,
            w: &mut [f32], m: &mut [f32], v: &mut [f32], gw: &mut [f32], opt: &AdamW, c1: f32, c2: f32,
        ) {
            let g = &mut gw[..out];
            for k in 0..inp {
                g.fill(0.0);
                for bi in 0..batch {
                    let xv = x[bi * inp + k];
                    if xv == 0.0 {
                        continue;
                    }
                    let drow = &dy[bi * out..(bi + 1) * out];
                    for (gj, dj) in g.iter_mut().zip(drow) {
                        *gj = xv.mul_add(*dj, *gj);
                    }
                }
                let r = k * out..(k + 1) * out;
                adamw_row(&mut w[r.clone()], &mut m[r.clone()], &mut v[r], g, opt, c1, c2);
            }
        }
    };
}

#[inline(always)]
fn adamw_row(w: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], opt: &AdamW, c1: f32, c2: f32) {
    let (b1, b2) = (opt.beta1, opt.beta2);
    let decay = 1.0 - opt.lr * opt.weight_decay;
    for i in 0..w.len() {
        let gi = g[i];
        m[i] = b1 * m[i] + (1.0 - b1) * gi;
        v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
        let mhat = m[i] * c1;
        let vhat = v[i] * c2;
        w[i] = w[i] * decay - opt.lr * mhat / (vhat.sqrt() + opt.eps);
    }
}

#[cfg(target_arch = "x86_64")]
mod fast {
    use super::{adamw_row, AdamW};
    kernels!(target_feature(enable = "avx2,fma"); fwd, bwd_in, bwd_w);
}

mod portable {
    use super::{adamw_row, AdamW};
    kernels!(; fwd, bwd_in, bwd_w);
}

fn has_fast() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn forward_kernel(x: &[f32], batch: usize, inp: usize, w: &[f32], bias: &[f32], out: usize, y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if has_fast() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above); slices are sized by the caller.
        unsafe { fast::fwd(x, batch, inp, w, bias, out, y) };
        return;
    }
    // SAFETY: no target features are required.
    unsafe { portable::fwd(x, batch, inp, w, bias, out, y) }
}

fn backward_input_kernel(dy: &[f32], batch: usize, out: usize, w: &[f32], inp: usize, dx: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if has_fast() {
        // SAFETY: as above.
        unsafe { fast::bwd_in(dy, batch, out, w, inp, dx) };
        return;
    }
    // SAFETY: no target features are required.
    unsafe { portable::bwd_in(dy, batch, out, w, inp, dx) }
}

#[allow(clippy::too_many_arguments)]
fn backward_weight_kernel(
    x: &[f32],
    dy: &[f32],
    batch: usize,
    inp: usize,
    out: usize,
    layer: &mut Linear,
    gw: &mut [f32],
    opt: &AdamW,
    c1: f32,
    c2: f32,
) {
    let (w, m, v) = (&mut layer.w, &mut layer.mw, &mut layer.vw);
    #[cfg(target_arch = "x86_64")]
    if has_fast() {
        // SAFETY: as above.
        unsafe { fast::bwd_w(x, dy, batch, inp, out, w, m, v, gw, opt, c1, c2) };
        return;
    }
    // SAFETY: no target features are required.
    unsafe { portable::bwd_w(x, dy, batch, inp, out, w, m, v, gw, opt, c1, c2) }
}

impl Mlp {
    /// `dims` = [input, hidden..., 1].
    pub fn new(dims: &[usize], rng: &mut Rng) -> Self {
        let layers = dims.windows(2).map(|d| Linear::new(d[0], d[1], rng)).collect();
        Mlp { layers, step: 0 }
    }

    pub fn input_dim(&self) -> usize {
        self.layers[0].inp
    }

    fn workspace(&self, ws: &mut Workspace, batch: usize) {
        if ws.batch == batch && ws.acts.len() == self.layers.len() + 1 {
            return;
        }
        ws.batch = batch;
        ws.acts = std::iter::once(batch * self.layers[0].inp)
            .chain(self.layers.iter().map(|l| batch * l.out))
            .map(|n| vec![0.0; n])
            .collect();
        ws.pre = self.layers.iter().map(|l| vec![0.0; batch * l.out]).collect();
        ws.grad = std::iter::once(batch * self.layers[0].inp)
            .chain(self.layers.iter().map(|l| batch * l.out))
            .map(|n| vec![0.0; n])
            .collect();
        ws.gw = vec![0.0; self.layers.iter().map(|l| l.out).max().unwrap_or(1)];
    }

    /// Forward pass of `batch` inputs (row-major); outputs land in `ws.acts.last()`.
    fn forward_ws(&self, x: &[f32], batch: usize, ws: &mut Workspace) {
        self.workspace(ws, batch);
        ws.acts[0].copy_from_slice(&x[..batch * self.layers[0].inp]);
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            let (inputs, rest) = ws.acts.split_at_mut(i + 1);
            let pre = &mut ws.pre[i];
            forward_kernel(&inputs[i], batch, l.inp, &l.w, &l.b, l.out, pre);
            let act = &mut rest[0];
            if i + 1 < n {
                for (a, z) in act.iter_mut().zip(pre.iter()) {
                    *a = gelu(*z);
                }
            } else {
                act.copy_from_slice(pre);
            }
        }
    }

    /// Predictions for `batch` inputs.
    pub fn predict(&self, x: &[f32], batch: usize, ws: &mut Workspace) -> Vec<f32> {
        self.forward_ws(x, batch, ws);
        ws.acts[self.layers.len()].clone()
    }

    /// Backpropagates `dout` (d loss / d output, one per sample) through the layers into
    /// `ws.grad`; with `opt`, also updates the weights (AdamW), else only input gradients.
    fn backward_ws(&mut self, batch: usize, ws: &mut Workspace, opt: Option<&AdamW>, need_input_grad: bool) {
        let n = self.layers.len();
        let (c1, c2) = if opt.is_some() {
            self.step += 1;
            let o = opt.map(|o| (o.beta1, o.beta2)).unwrap_or((0.9, 0.999));
            (1.0 / (1.0 - o.0.powi(self.step as i32)), 1.0 / (1.0 - o.1.powi(self.step as i32)))
        } else {
            (1.0, 1.0)
        };
        for i in (0..n).rev() {
            // grad[i + 1] holds d loss / d (activation of layer i); turn it into d / d pre.
            if i + 1 < n {
                let (g, pre) = (&mut ws.grad[i + 1], &ws.pre[i]);
                for (gj, z) in g.iter_mut().zip(pre.iter()) {
                    *gj *= gelu_grad(*z);
                }
            }
            let (lower, upper) = ws.grad.split_at_mut(i + 1);
            let dy = &upper[0];
            let l = &mut self.layers[i];
            if i > 0 || need_input_grad {
                backward_input_kernel(dy, batch, l.out, &l.w, l.inp, &mut lower[i]);
            }
            if let Some(o) = opt {
                // Bias gradient and update.
                let mut gb = vec![0.0f32; l.out];
                for bi in 0..batch {
                    for (g, d) in gb.iter_mut().zip(&dy[bi * l.out..(bi + 1) * l.out]) {
                        *g += d;
                    }
                }
                let (inp, out) = (l.inp, l.out);
                backward_weight_kernel(&ws.acts[i], dy, batch, inp, out, l, &mut ws.gw, o, c1, c2);
                adamw_row(&mut l.b, &mut l.mb, &mut l.vb, &gb, o, c1, c2);
            }
        }
    }

    /// One training step on a batch; returns the batch loss.
    pub fn train_step(
        &mut self,
        x: &[f32],
        y: &[f32],
        batch: usize,
        loss: Loss,
        opt: &AdamW,
        ws: &mut Workspace,
    ) -> f32 {
        self.forward_ws(x, batch, ws);
        let n = self.layers.len();
        let mut total = 0.0;
        #[allow(clippy::needless_range_loop)] // `bi` indexes two buffers of the batch
        for bi in 0..batch {
            let d = ws.acts[n][bi] - y[bi];
            let (l, g) = match loss {
                Loss::Mse => (d * d, 2.0 * d),
                Loss::L1 => (d.abs(), d.signum()),
                Loss::Huber => {
                    if d.abs() < 1.0 {
                        (0.5 * d * d, d)
                    } else {
                        (d.abs() - 0.5, d.signum())
                    }
                }
            };
            total += l;
            ws.grad[n][bi] = g / batch as f32;
        }
        self.backward_ws(batch, ws, Some(opt), false);
        total / batch as f32
    }

    /// Predictions and d prediction / d input for `batch` inputs (for inverse optimisation).
    pub fn predict_with_input_grad(&mut self, x: &[f32], batch: usize, ws: &mut Workspace) -> (Vec<f32>, Vec<f32>) {
        self.forward_ws(x, batch, ws);
        let n = self.layers.len();
        let out = ws.acts[n].clone();
        ws.grad[n].iter_mut().for_each(|g| *g = 1.0);
        self.backward_ws(batch, ws, None, true);
        (out, ws.grad[0].clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gelu_gradient_matches_finite_differences() {
        for &x in &[-3.5f32, -1.2, -0.3, 0.0, 0.4, 1.7, 2.9] {
            let h = 1e-3;
            let fd = (gelu(x + h) - gelu(x - h)) / (2.0 * h);
            assert!((fd - gelu_grad(x)).abs() < 2e-3, "x {x}: fd {fd} vs {}", gelu_grad(x));
        }
    }

    #[test]
    fn input_gradient_matches_finite_differences() {
        let mut rng = Rng::new(3);
        let mut m = Mlp::new(&[3, 16, 16, 1], &mut rng);
        let mut ws = Workspace::default();
        let x = [0.2f32, -0.4, 0.7];
        let (_, g) = m.predict_with_input_grad(&x, 1, &mut ws);
        for k in 0..3 {
            let mut a = x;
            let mut b = x;
            a[k] += 1e-3;
            b[k] -= 1e-3;
            let fa = m.predict(&a, 1, &mut ws)[0];
            let fb = m.predict(&b, 1, &mut ws)[0];
            let fd = (fa - fb) / 2e-3;
            assert!((fd - g[k]).abs() < 1e-2, "dim {k}: fd {fd} vs {}", g[k]);
        }
    }

    #[test]
    fn training_fits_a_smooth_function() {
        let mut rng = Rng::new(9);
        let mut m = Mlp::new(&[2, 64, 64, 1], &mut rng);
        let mut ws = Workspace::default();
        let opt = AdamW::new(0.01, 0.0);
        let f = |a: f32, b: f32| (a * 2.0).sin() + b * b;
        let data: Vec<([f32; 2], f32)> = (0..64)
            .map(|_| {
                let a = rng.range(-1.0, 1.0) as f32;
                let b = rng.range(-1.0, 1.0) as f32;
                ([a, b], f(a, b))
            })
            .collect();
        let mut x = vec![0f32; 16];
        let mut y = vec![0f32; 8];
        let mut first = 0.0;
        let mut last = 0.0;
        for it in 0..600 {
            for bi in 0..8 {
                let (p, v) = data[rng.below(data.len())];
                x[2 * bi..2 * bi + 2].copy_from_slice(&p);
                y[bi] = v;
            }
            let l = m.train_step(&x, &y, 8, Loss::Mse, &opt, &mut ws);
            if it < 20 {
                first += l;
            }
            if it >= 580 {
                last += l;
            }
        }
        assert!(last < first * 0.1, "loss went from {first} to {last}");
    }
}
