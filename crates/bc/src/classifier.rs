//! The object classifier of trash sorting (tch): what the gripper holds, from the front camera.
//!
//! A small CNN (four 3x3 conv/batch-norm/ReLU stages, stride 2, global average pooling, a linear
//! layer) on 64x64 front frames, trained with cross-entropy on frames of held objects labelled
//! with their category. Its data comes from the project's own command (`aquabot classifier
//! collect`: objects held in the jaws, frames recorded while the robot hovers and turns), stored
//! as an image folder (`<dir>/<category>/<file>.png`, the layout torchvision's `ImageFolder`
//! reads). The checkpoint is a safetensors file carrying its class names, so it is
//! self-contained.

use std::path::{Path, PathBuf};

use tch::nn::{self, ModuleT, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use super::bc::{image_input, BcError};

/// Input side, pixels.
pub const INPUT: i64 = 64;
const WIDTHS: [i64; 4] = [16, 32, 64, 64];

pub struct Classifier {
    vs: nn::VarStore,
    net: nn::SequentialT,
    pub classes: Vec<String>,
}

fn stage(p: nn::Path, cin: i64, cout: i64) -> nn::SequentialT {
    let conv = nn::ConvConfig { stride: 2, padding: 1, bias: false, ..Default::default() };
    nn::seq_t()
        .add(nn::conv2d(&p / "conv", cin, cout, 3, conv))
        .add(nn::batch_norm2d(&p / "bn", cout, Default::default()))
        .add_fn(|x| x.relu())
}

impl Classifier {
    pub fn new(classes: Vec<String>, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let mut net = nn::seq_t();
        let mut cin = 3;
        for (i, &w) in WIDTHS.iter().enumerate() {
            net = net.add(stage(&root / format!("s{i}"), cin, w));
            cin = w;
        }
        let n = classes.len() as i64;
        net = net.add_fn(|x| x.mean_dim(&[2i64, 3][..], false, Kind::Float)).add(nn::linear(
            &root / "fc",
            cin,
            n,
            Default::default(),
        ));
        Classifier { vs, net, classes }
    }

    /// Logits [N, classes] for images [N, 3, INPUT, INPUT] in [0, 1].
    pub fn logits(&self, x: &Tensor, train: bool) -> Tensor {
        self.net.forward_t(&(x - 0.5), train)
    }

    /// Class probabilities of one RGB8 frame.
    pub fn probabilities(&self, rgb: &[u8], width: usize, height: usize) -> Vec<f64> {
        tch::no_grad(|| {
            let x = image_input(rgb, width as i64, height as i64, INPUT).to_device(self.vs.device());
            let p = self.logits(&x, false).softmax(-1, Kind::Float).view([-1]).to_device(Device::Cpu);
            Vec::<f32>::try_from(&p).unwrap_or_default().into_iter().map(f64::from).collect()
        })
    }

    pub fn save(&self, path: &Path) -> Result<(), BcError> {
        let mut named: Vec<(String, Tensor)> =
            self.vs.variables().into_iter().collect::<Vec<_>>().into_iter().map(|(k, v)| (k, v.detach())).collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let classes = serde_json::to_vec(&self.classes).unwrap_or_default();
        named.push(("__classes_json".into(), Tensor::from_slice(&classes)));
        let tmp = path.with_extension("safetensors.tmp");
        Tensor::write_safetensors(&named, &tmp)?;
        std::fs::rename(&tmp, path)
            .map_err(|e| BcError::Checkpoint { path: path.display().to_string(), message: e.to_string() })
    }

    pub fn load(path: &Path) -> Result<Self, BcError> {
        let err = |m: String| BcError::Checkpoint { path: path.display().to_string(), message: m };
        let tensors = Tensor::read_safetensors(path).map_err(|e| err(crate::bc::damaged(&e)))?;
        let (_, classes) = tensors
            .iter()
            .find(|(n, _)| n == "__classes_json")
            .ok_or_else(|| err("not a classifier checkpoint (no class names)".into()))?;
        let bytes = Vec::<u8>::try_from(classes).map_err(|e| err(e.to_string()))?;
        let classes: Vec<String> = serde_json::from_slice(&bytes).map_err(|e| err(e.to_string()))?;
        let mut model = Classifier::new(classes, Device::Cpu);
        let mut vars = model.vs.variables();
        for (name, t) in &tensors {
            if name.starts_with("__") {
                continue;
            }
            let v = vars.get_mut(name).ok_or_else(|| err(format!("unexpected tensor `{name}`")))?;
            if v.size() != t.size() {
                return Err(err(format!("`{name}` is {:?}, the network expects {:?}", t.size(), v.size())));
            }
            tch::no_grad(|| v.copy_(t));
        }
        model.vs.freeze();
        Ok(model)
    }
}

/// An image folder: (path, class index) per image, and the class names (the folders, sorted).
pub type ImageFolder = (Vec<(PathBuf, usize)>, Vec<String>);

/// Reads an [`ImageFolder`].
pub fn read_image_folder(dir: &Path) -> Result<ImageFolder, BcError> {
    let io = |e: std::io::Error| BcError::Dataset(format!("{}: {e}", dir.display()));
    let mut classes: Vec<String> = std::fs::read_dir(dir)
        .map_err(io)?
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    classes.sort();
    if classes.len() < 2 {
        return Err(BcError::Dataset(format!("{}: needs a folder per class, at least 2", dir.display())));
    }
    let mut items = Vec::new();
    for (c, name) in classes.iter().enumerate() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join(name))
            .map_err(io)?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "png" || x == "jpg"))
            .collect();
        files.sort();
        items.extend(files.into_iter().map(|f| (f, c)));
    }
    Ok((items, classes))
}

/// What training reports.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ClassifierReport {
    pub images: usize,
    pub classes: Vec<String>,
    pub train_images: usize,
    pub validation_images: usize,
    /// Held-out accuracy per epoch.
    pub validation_accuracy: Vec<f64>,
    pub seconds: f64,
}

/// Trains on an image folder. Validation: every image whose file name's group (the part before
/// the last `_`, one held object in one episode) hashes into the last fifth, so frames of one
/// episode are never on both sides.
pub fn train(dir: &Path, epochs: usize, seed: i64, out: &Path) -> Result<ClassifierReport, BcError> {
    let start = std::time::Instant::now();
    tch::manual_seed(seed);
    let (items, classes) = read_image_folder(dir)?;
    let mut images = Vec::with_capacity(items.len());
    for (path, _) in &items {
        let (w, h, rgb) = aquabot_perception::decode_png(path).map_err(|e| BcError::Dataset(e.to_string()))?;
        images.push(image_input(&rgb, w as i64, h as i64, INPUT));
    }
    let group = |p: &Path| {
        let stem = p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        let g = stem.rsplit_once('_').map(|(g, _)| g.to_string()).unwrap_or(stem);
        g.bytes().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3))
    };
    let (mut tr, mut va) = (Vec::new(), Vec::new());
    for (i, (p, _)) in items.iter().enumerate() {
        if group(p) % 5 == 4 {
            va.push(i as i64)
        } else {
            tr.push(i as i64)
        }
    }
    if tr.is_empty() || va.is_empty() {
        return Err(BcError::Dataset(format!(
            "{}: too few episodes to hold some out ({} images)",
            dir.display(),
            items.len()
        )));
    }
    let x = Tensor::cat(&images, 0);
    let y = Tensor::from_slice(&items.iter().map(|(_, c)| *c as i64).collect::<Vec<_>>());
    let model = Classifier::new(classes.clone(), Device::Cpu);
    let mut opt = nn::Adam::default().build(&model.vs, 2e-3)?;
    let (tr_idx, va_idx) = (Tensor::from_slice(&tr), Tensor::from_slice(&va));
    let mut accuracy = Vec::new();
    let mut best = -1.0;
    for _ in 0..epochs {
        let perm = tr_idx.index_select(0, &Tensor::randperm(tr.len() as i64, (Kind::Int64, Device::Cpu)));
        for b in perm.split(64, 0) {
            let xb = x.index_select(0, &b);
            // Colour and brightness jitter: water and light vary between pools and depths.
            let gain = Tensor::rand([xb.size()[0], 3, 1, 1], (Kind::Float, Device::Cpu)) * 0.3 + 0.85;
            let xb = (xb * gain).clamp(0.0, 1.0);
            let loss = model.logits(&xb, true).cross_entropy_for_logits(&y.index_select(0, &b));
            opt.backward_step(&loss);
        }
        let acc = tch::no_grad(|| {
            let pred = model.logits(&x.index_select(0, &va_idx), false).argmax(-1, false);
            pred.eq_tensor(&y.index_select(0, &va_idx)).to_kind(Kind::Float).mean(Kind::Float).double_value(&[])
        });
        accuracy.push(acc);
        if acc > best {
            best = acc;
            model.save(out)?;
        }
    }
    Ok(ClassifierReport {
        images: items.len(),
        classes,
        train_images: tr.len(),
        validation_images: va.len(),
        validation_accuracy: accuracy,
        seconds: start.elapsed().as_secs_f64(),
    })
}
