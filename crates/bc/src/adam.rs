//! Adam over all of a network's trainable weights at once.
//!
//! libtorch's Adam (`tch::nn::Adam`) updates one weight tensor after another: seven small
//! operations and a state lookup each, for the ~130 tensors of the CPU-default BC network, a
//! fixed cost that a small network's step feels. [`FlatAdam`] keeps every weight as a view of one
//! buffer and every gradient as a view of another, so the update is the same seven operations
//! once, on the whole network. Its update is libtorch's to rounding (`crate::bc`'s tests step
//! two copies of a network, one with each). Timed inside two `aquabot bench train` runs minutes
//! apart on 2 cores: the update took 1.8-2.0 ms of a 43 ms bf16 step with libtorch's Adam and
//! 0.5-0.7 ms with this one.

use tch::{nn, Kind, Tensor};

/// Adam (no weight decay, as `nn::Adam::default()`) over `vs`'s trainable variables, which it
/// turns into views of one buffer (saving, loading and inference see no difference).
pub struct FlatAdam {
    /// The variables (shallow clones of the store's), with each one's offset in the buffers.
    params: Vec<(Tensor, i64)>,
    /// All weights.
    weights: Tensor,
    /// All gradients: each variable's gradient is a view of it, zeroed before each backward.
    grads: Tensor,
    exp_avg: Tensor,
    exp_avg_sq: Tensor,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    steps: i32,
    /// An exponential moving average of the weights ([`FlatAdam::with_ema`]), updated after each
    /// step, with the steps it has averaged.
    ema: Option<(Tensor, Ema)>,
}

/// The averaging schedule of Diffusion Policy's `EMAModel` (Chi et al. 2023): after `n` steps
/// the average keeps `1 - (1 + n)^-power` of itself (0 at first, so it starts as the weights),
/// at most `max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ema {
    pub power: f64,
    pub max: f64,
    pub steps: u64,
}

impl Ema {
    /// Diffusion Policy's settings: power 0.75, at most 0.9999.
    pub fn diffusion_policy() -> Self {
        Ema { power: 0.75, max: 0.9999, steps: 0 }
    }

    /// The share of the old average kept at the next update.
    pub fn decay(&self) -> f64 {
        (1.0 - (1.0 + self.steps as f64).powf(-self.power)).clamp(0.0, self.max)
    }
}

impl FlatAdam {
    pub fn new(vs: &nn::VarStore, lr: f64) -> Self {
        let vars = vs.trainable_variables();
        let device = vs.device();
        let (weights, params) = tch::no_grad(|| {
            let weights = if vars.is_empty() {
                Tensor::zeros([0], (Kind::Float, device))
            } else {
                Tensor::cat(&vars.iter().map(|v| v.detach().reshape([-1])).collect::<Vec<_>>(), 0)
            };
            let mut offset = 0;
            let params = vars
                .into_iter()
                .map(|mut v| {
                    let n = v.numel() as i64;
                    let view = weights.narrow(0, offset, n).view(v.size().as_slice());
                    v.set_data(&view);
                    offset += n;
                    (v, offset - n)
                })
                .collect();
            (weights, params)
        });
        let zeros = || weights.zeros_like();
        FlatAdam {
            params,
            grads: zeros(),
            exp_avg: zeros(),
            exp_avg_sq: zeros(),
            weights,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            steps: 0,
            ema: None,
        }
    }

    /// Keeps an exponential moving average of the weights as well ([`Ema`]), from the weights
    /// as they are now.
    pub fn with_ema(mut self, ema: Ema) -> Self {
        self.ema = Some((tch::no_grad(|| self.weights.copy()), ema));
        self
    }

    /// Runs `f` with the averaged weights in the network's variables (the weights as trained
    /// are put back afterwards); without an average, with the weights as they are.
    pub fn with_averaged_weights<R>(&mut self, f: impl FnOnce() -> R) -> R {
        let Some((avg, _)) = &self.ema else { return f() };
        let trained = tch::no_grad(|| {
            let trained = self.weights.copy();
            self.weights.copy_(avg);
            trained
        });
        let r = f();
        tch::no_grad(|| {
            self.weights.copy_(&trained);
        });
        r
    }

    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Back-propagates `loss` and takes one Adam step.
    pub fn backward_step(&mut self, loss: &Tensor) {
        self.step_after(|| loss.backward())
    }

    /// Runs `backward` (which back-propagates a loss into the weights' gradients) on zeroed
    /// gradients and takes one Adam step.
    pub fn step_after<R>(&mut self, backward: impl FnOnce() -> R) -> R {
        let _ = self.grads.zero_();
        let r = backward();
        tch::no_grad(|| {
            self.gather_grads();
            self.update();
        });
        r
    }

    /// Makes each variable's gradient its view of `grads`. After the first backward they are
    /// (autograd adds into a gradient that exists); a gradient autograd made anew (the first
    /// step, or a variable another path replaced) is copied into its view, which it then becomes.
    /// A variable the loss did not reach keeps its zeros, so its moments decay where libtorch's
    /// Adam would skip it (every weight of the BC networks is reached in every step).
    fn gather_grads(&mut self) {
        for (v, offset) in &self.params {
            let mut g = v.grad();
            if !g.defined() || self.is_view(&g, *offset) {
                continue;
            }
            let mut view = self.grads.narrow(0, *offset, v.numel() as i64).view(v.size().as_slice());
            view.copy_(&g);
            g.set_data(&view);
        }
    }

    /// Whether every variable's gradient (where it has one) is its view of the buffer.
    pub fn grads_are_views(&self) -> bool {
        self.params.iter().all(|(v, offset)| {
            let g = v.grad();
            !g.defined() || self.is_view(&g, *offset)
        })
    }

    /// Whether `g` starts where the gradient at `offset` lies in the buffer.
    fn is_view(&self, g: &Tensor, offset: i64) -> bool {
        let size = self.grads.kind().elt_size_in_bytes();
        g.data_ptr() as usize == self.grads.data_ptr() as usize + offset as usize * size
    }

    /// Adam's step (as libtorch's, torch/csrc/api/src/optim/adam.cpp), on the whole buffer.
    fn update(&mut self) {
        self.steps += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let bias1 = 1.0 - b1.powi(self.steps);
        let bias2 = 1.0 - b2.powi(self.steps);
        // m <- b1 m + (1 - b1) g;  v <- b2 v + (1 - b2) g^2
        let _ = self.exp_avg.lerp_(&self.grads, 1.0 - b1);
        let _ = self.exp_avg_sq.g_mul_scalar_(b2).addcmul_(&(&self.grads * (1.0 - b2)), &self.grads);
        // w <- w - lr / bias1 * m / (sqrt(v) / sqrt(bias2) + eps)
        let mut denom = self.exp_avg_sq.sqrt();
        let _ = denom.g_div_scalar_(bias2.sqrt()).g_add_scalar_(self.eps);
        let _ = self.weights.addcdiv_(&(&self.exp_avg * (-self.lr / bias1)), &denom);
        if let Some((avg, ema)) = &mut self.ema {
            // avg <- d avg + (1 - d) w
            let _ = avg.lerp_(&self.weights, 1.0 - ema.decay());
            ema.steps += 1;
        }
    }
}

/// The optimiser a training run steps: [`FlatAdam`], or libtorch's per-tensor Adam (how
/// training ran before it, which `aquabot bench train`'s baseline keeps).
pub enum Adam {
    Flat(FlatAdam),
    Libtorch(nn::Optimizer),
}

impl Adam {
    pub fn set_lr(&mut self, lr: f64) {
        match self {
            Adam::Flat(a) => a.set_lr(lr),
            Adam::Libtorch(o) => o.set_lr(lr),
        }
    }

    /// Back-propagates `loss` and takes one step.
    pub fn backward_step(&mut self, loss: &Tensor) {
        self.step_after(|| loss.backward())
    }

    /// [`FlatAdam::with_averaged_weights`]; libtorch's Adam keeps no average, so `f` sees the
    /// weights as trained.
    pub fn with_averaged_weights<R>(&mut self, f: impl FnOnce() -> R) -> R {
        match self {
            Adam::Flat(a) => a.with_averaged_weights(f),
            Adam::Libtorch(_) => f(),
        }
    }

    /// Runs `backward` (which back-propagates a loss into the weights' gradients) on zeroed
    /// gradients and takes one step.
    pub fn step_after<R>(&mut self, backward: impl FnOnce() -> R) -> R {
        match self {
            Adam::Flat(a) => a.step_after(backward),
            Adam::Libtorch(o) => {
                o.zero_grad();
                let r = backward();
                o.step();
                r
            }
        }
    }
}
