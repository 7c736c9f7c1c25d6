//! The ACT decoder (Zhao et al. 2023): a transformer encoder-decoder that predicts a chunk of
//! actions, with a CVAE "style" latent. In training a transformer encoder reads the true chunk
//! and gives the latent's posterior (KL against a unit Gaussian, weighted by `kl_weight`); at
//! inference the latent is zero (the prior's mean). Layers are post-norm as in the original;
//! the decoder's queries are learned, one per chunk step.
//!
//! What differs from the original: the observation tokens are the shared trunk's spatial-softmax
//! keypoints, one token per camera and frame of the observation horizon (the original flattens
//! each camera's ResNet feature map into tokens), plus one token for the proprioception where the
//! policy has any (the original's joint positions).

use tch::nn;
use tch::{Kind, Tensor};

use aquabot_spec::task::ActSettings;

/// Multi-head attention.
#[derive(Debug)]
struct Attention {
    q: nn::Linear,
    k: nn::Linear,
    v: nn::Linear,
    out: nn::Linear,
    heads: i64,
}

impl Attention {
    fn new(p: &nn::Path, d: i64, heads: i64) -> Self {
        let l = |name: &str| nn::linear(p / name, d, d, Default::default());
        Attention { q: l("q"), k: l("k"), v: l("v"), out: l("out"), heads }
    }
    /// x [N, S, D] attends to memory [N, M, D].
    fn forward(&self, x: &Tensor, memory: &Tensor, dropout: f64) -> Tensor {
        let (n, s, d) = x.size3().unwrap_or((1, 1, 1));
        let m = memory.size()[1];
        let split = |t: Tensor, len: i64| t.view([n, len, self.heads, d / self.heads]).transpose(1, 2);
        let q = split(x.apply(&self.q), s);
        let k = split(memory.apply(&self.k), m);
        let v = split(memory.apply(&self.v), m);
        let y = Tensor::scaled_dot_product_attention::<Tensor>(&q, &k, &v, None, dropout, false, None, false);
        y.transpose(1, 2).reshape([n, s, d]).apply(&self.out)
    }
}

/// A post-norm transformer layer: self-attention, optional cross-attention, feed-forward.
#[derive(Debug)]
struct Layer {
    attend: Attention,
    norm1: nn::LayerNorm,
    cross: Option<(Attention, nn::LayerNorm)>,
    ff: (nn::Linear, nn::Linear),
    norm2: nn::LayerNorm,
}

impl Layer {
    fn new(p: &nn::Path, s: &ActSettings, cross: bool) -> Self {
        let (d, h, f) = (s.dim as i64, s.heads as i64, s.feedforward as i64);
        let ln = |name: &str| nn::layer_norm(p / name, vec![d], Default::default());
        Layer {
            attend: Attention::new(&(p / "self"), d, h),
            norm1: ln("norm1"),
            cross: cross.then(|| (Attention::new(&(p / "cross"), d, h), ln("norm_cross"))),
            ff: (nn::linear(p / "ff0", d, f, Default::default()), nn::linear(p / "ff1", f, d, Default::default())),
            norm2: ln("norm2"),
        }
    }
    fn forward(&self, x: &Tensor, memory: Option<&Tensor>, dropout: f64, train: bool) -> Tensor {
        let attention_dropout = if train { dropout } else { 0.0 };
        let y = self.attend.forward(x, x, attention_dropout).dropout(dropout, train);
        let mut x = (x + y).apply(&self.norm1);
        if let (Some((cross, norm)), Some(mem)) = (&self.cross, memory) {
            let y = cross.forward(&x, mem, attention_dropout).dropout(dropout, train);
            x = (x + y).apply(norm);
        }
        let y = x.apply(&self.ff.0).relu().dropout(dropout, train).apply(&self.ff.1).dropout(dropout, train);
        (x + y).apply(&self.norm2)
    }
}

fn run(layers: &[Layer], x: Tensor, memory: Option<&Tensor>, dropout: f64, train: bool) -> Tensor {
    layers.iter().fold(x, |x, l| l.forward(&x, memory, dropout, train))
}

/// The ACT decoder over the observation features.
#[derive(Debug)]
pub struct ActHead {
    settings: ActSettings,
    /// Keypoints per camera and frame, and proprioceptive inputs, in the observation vector.
    token_features: i64,
    tokens: i64,
    proprio: i64,
    horizon: i64,
    // The policy.
    obs_in: nn::Linear,
    proprio_in: Option<nn::Linear>,
    latent_in: nn::Linear,
    encoder_pos: Tensor,
    encoder: Vec<Layer>,
    queries: Tensor,
    decoder: Vec<Layer>,
    out: nn::Linear,
    // The CVAE's encoder (training only).
    cls: Tensor,
    cvae_action_in: nn::Linear,
    cvae_proprio_in: Option<nn::Linear>,
    cvae_pos: Tensor,
    cvae: Vec<Layer>,
    posterior: nn::Linear,
}

impl ActHead {
    /// tokens: camera-frames in the observation vector, each of `token_features`; proprio: the
    /// proprioceptive inputs after them; horizon x actions: the chunk.
    pub fn new(
        p: &nn::Path,
        (tokens, token_features, proprio): (i64, i64, i64),
        horizon: i64,
        actions: i64,
        s: &ActSettings,
    ) -> Self {
        let d = s.dim as i64;
        let lin = |name: &str, i: i64, o: i64| nn::linear(p / name, i, o, Default::default());
        let has_proprio = i64::from(proprio > 0);
        let layers = |name: &str, n: u32, cross: bool| -> Vec<Layer> {
            (0..n).map(|i| Layer::new(&(p / format!("{name}{i}")), s, cross)).collect()
        };
        ActHead {
            settings: s.clone(),
            token_features,
            tokens,
            proprio,
            horizon,
            obs_in: lin("obs_in", token_features, d),
            proprio_in: (proprio > 0).then(|| lin("proprio_in", proprio, d)),
            latent_in: lin("latent_in", s.latent as i64, d),
            encoder_pos: p.randn("encoder_pos", &[1 + tokens + has_proprio, d], 0.0, 0.02),
            encoder: layers("encoder", s.encoder_layers, false),
            queries: p.randn("queries", &[horizon, d], 0.0, 0.02),
            decoder: layers("decoder", s.decoder_layers, true),
            out: lin("out", d, actions),
            cls: p.randn("cvae_cls", &[1, d], 0.0, 0.02),
            cvae_action_in: lin("cvae_action_in", actions, d),
            cvae_proprio_in: (proprio > 0).then(|| lin("cvae_proprio_in", proprio, d)),
            cvae_pos: p.randn("cvae_pos", &[1 + has_proprio + horizon, d], 0.0, 0.02),
            cvae: layers("cvae", s.encoder_layers, false),
            posterior: lin("posterior", d, 2 * s.latent as i64),
        }
    }

    fn proprio_part(&self, obs: &Tensor) -> Option<Tensor> {
        (self.proprio > 0).then(|| obs.narrow(1, self.tokens * self.token_features, self.proprio))
    }

    /// The chunk's raw outputs [N, T, A] (normalised continuous components, button logits) from
    /// obs [N, D] and a latent [N, L].
    fn decode(&self, obs: &Tensor, latent: &Tensor, train: bool) -> Tensor {
        let n = obs.size()[0];
        let dropout = self.settings.dropout;
        let keypoints = obs.narrow(1, 0, self.tokens * self.token_features).view([n, self.tokens, self.token_features]);
        let mut tokens = vec![latent.apply(&self.latent_in).unsqueeze(1), keypoints.apply(&self.obs_in)];
        if let (Some(lin), Some(p)) = (&self.proprio_in, self.proprio_part(obs)) {
            tokens.push(p.apply(lin).unsqueeze(1));
        }
        let memory = run(&self.encoder, Tensor::cat(&tokens, 1) + self.encoder_pos.unsqueeze(0), None, dropout, train);
        let queries = self.queries.unsqueeze(0).expand([n, self.horizon, self.settings.dim as i64], true);
        run(&self.decoder, queries.contiguous(), Some(&memory), dropout, train).apply(&self.out)
    }

    /// The posterior's mean and log-variance of the latent from the true chunk goal [N, T, A].
    fn posterior(&self, obs: &Tensor, goal: &Tensor, train: bool) -> (Tensor, Tensor) {
        let n = obs.size()[0];
        let d = self.settings.dim as i64;
        let mut tokens = vec![self.cls.unsqueeze(0).expand([n, 1, d], true)];
        if let (Some(lin), Some(p)) = (&self.cvae_proprio_in, self.proprio_part(obs)) {
            tokens.push(p.apply(lin).unsqueeze(1));
        }
        tokens.push(goal.apply(&self.cvae_action_in));
        let x =
            run(&self.cvae, Tensor::cat(&tokens, 1) + self.cvae_pos.unsqueeze(0), None, self.settings.dropout, train);
        let stats = x.select(1, 0).apply(&self.posterior);
        let l = self.settings.latent as i64;
        (stats.narrow(1, 0, l), stats.narrow(1, l, l))
    }

    /// Raw outputs [N, T, A] with the latent drawn from the posterior of the true chunk (its mean
    /// when not training), and the KL term (mean over the batch of the sum over the latent).
    pub fn forward_train(&self, obs: &Tensor, goal: &Tensor, train: bool) -> (Tensor, Tensor) {
        let (mu, logvar) = self.posterior(obs, goal, train);
        let latent = if train { &mu + (&logvar * 0.5).exp() * mu.randn_like() } else { mu.shallow_clone() };
        let kl = ((&logvar + 1.0 - mu.square() - logvar.exp()) * -0.5).sum_dim_intlist(
            [1i64].as_slice(),
            false,
            Kind::Float,
        );
        (self.decode(obs, &latent, train), kl.mean(Kind::Float))
    }

    /// Raw outputs [N, T, A] at inference: the zero latent.
    pub fn infer(&self, obs: &Tensor) -> Tensor {
        let n = obs.size()[0];
        let latent = Tensor::zeros([n, self.settings.latent as i64], (Kind::Float, obs.device()));
        self.decode(obs, &latent, false)
    }

    pub fn kl_weight(&self) -> f64 {
        self.settings.kl_weight
    }
}
