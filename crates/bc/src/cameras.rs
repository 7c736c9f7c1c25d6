//! Training with each camera's encoder on a thread of its own.
//!
//! A BC network has one encoder per camera, and they meet only in the decoder, which is small.
//! libtorch on the CPU splits every operation across the cores instead, so on two cores each of
//! the few hundred small operations of a step waits for both threads at its end, and the
//! thread that dispatches works alone in between (on the grasping network at batch 32, perf
//! found a fifth of the time in libgomp's spin-wait). [`CameraThreads`] gives each camera's
//! encoder its own thread and its share of the cores as intra-op threads: the encoders' forward
//! passes run side by side, the decoder's forward and backward run on the calling thread, and
//! the encoders' backward passes run side by side again. The arithmetic is the single thread's:
//! each encoder sees all its camera's frames of the batch (its batch norm too), and the decoder
//! hands each the gradient of its keypoints.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::thread::JoinHandle;

use tch::{Device, Kind, Tensor};

use crate::bc::{BcNet, Encoder, Precision};

/// What a camera's thread does.
enum Job {
    /// Keypoints [B, T, F] of frames [B, T, 3, H, W], with their graph when `grad`.
    Encode { frames: Tensor, train: bool, grad: bool },
    /// Back-propagates `grad` (the loss's gradient with respect to `keypoints`).
    Backward { keypoints: Tensor, grad: Tensor },
}

/// A job's result: the keypoints of an `Encode`, or the message of a panic.
type Reply = Result<Option<Tensor>, String>;

struct Worker {
    jobs: Option<Sender<Job>>,
    replies: Receiver<Reply>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    fn spawn(camera: usize, encoder: Encoder, image: i64, precision: Precision, threads: i32) -> Worker {
        let (jobs, job_rx) = channel::<Job>();
        let (reply_tx, replies) = channel::<Reply>();
        let thread = std::thread::Builder::new()
            .name(format!("camera{camera}-encoder"))
            .spawn(move || {
                // This thread's intra-op threads (libtorch keeps the count per thread once read).
                tch::set_num_threads(threads);
                let _ = tch::get_num_threads();
                let _ = reply_tx.send(Ok(None));
                while let Some(job) = spin_then_recv(&job_rx) {
                    let reply = catch_unwind(AssertUnwindSafe(|| match job {
                        Job::Encode { frames, train, grad } => {
                            let encode = || encoder.encode_clips(&frames, image, train, precision);
                            Some(if grad { encode() } else { tch::no_grad(encode) })
                        }
                        Job::Backward { keypoints, grad } => {
                            (keypoints * grad).sum(Kind::Float).backward();
                            None
                        }
                    }))
                    .map_err(|p| panic_message(&*p));
                    if reply_tx.send(reply).is_err() {
                        break;
                    }
                }
            })
            .expect("spawning a camera's encoder thread");
        let w = Worker { jobs: Some(jobs), replies, thread: Some(thread) };
        w.wait(camera);
        w
    }

    fn send(&self, job: Job) {
        let sent = self.jobs.as_ref().map(|j| j.send(job).is_ok()).unwrap_or(false);
        assert!(sent, "a camera's encoder thread has stopped");
    }

    /// The reply to the last job; a panic on the camera's thread panics here, with its message.
    fn wait(&self, camera: usize) -> Option<Tensor> {
        match spin_then_recv(&self.replies) {
            Some(Ok(t)) => t,
            Some(Err(message)) => panic!("camera {camera}'s encoder: {message}"),
            None => panic!("camera {camera}'s encoder thread has stopped"),
        }
    }
}

/// How long a thread spins on its channel before it sleeps: longer than the calling thread's
/// work between two jobs (the batch's making, the decoder, the update: a few milliseconds at
/// batch 32), as libgomp spins before it sleeps. With a plain blocking receive, which wakes a
/// sleeping thread several times a step, `aquabot bench train` on a slow hour of this 2-core
/// virtual machine gave 1.00x and 0.85x the shared threads' samples per second; spinning, a
/// median of 1.11x over nine runs.
const SPIN: std::time::Duration = std::time::Duration::from_millis(10);

/// The next message, spinning for up to [`SPIN`] before sleeping; None once the sender is gone.
fn spin_then_recv<T>(rx: &Receiver<T>) -> Option<T> {
    let start = std::time::Instant::now();
    loop {
        for _ in 0..64 {
            match rx.try_recv() {
                Ok(v) => return Some(v),
                Err(TryRecvError::Disconnected) => return None,
                Err(TryRecvError::Empty) => std::hint::spin_loop(),
            }
        }
        if start.elapsed() > SPIN {
            return rx.recv().ok();
        }
    }
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "panicked".into())
}

/// Threads for the encoders of cameras 1.. of a network (camera 0's runs on the caller's), for
/// as long as the value lives; libtorch's intra-op thread count is divided among them meanwhile
/// and given back when it is dropped.
pub struct CameraThreads {
    workers: Vec<Worker>,
    /// The caller's intra-op thread count before.
    restore: i32,
}

impl CameraThreads {
    /// Threads for `net`'s encoders: on the CPU, with at least two cameras and at least as many
    /// intra-op threads as cameras, in channels-last training (`fp32_nchw`, the baseline that
    /// `aquabot bench train` keeps, stays as it was). None otherwise. Measured on two cores only
    /// (about 1.1x the samples per second of the shared threads); with more cores each camera
    /// gets an equal share of them.
    pub fn new(net: &BcNet) -> Option<CameraThreads> {
        let cameras = net.encoders().len();
        let threads = tch::get_num_threads();
        let precision = net.training_precision();
        if net.vs.device() != Device::Cpu || cameras < 2 || threads < cameras as i32 || precision == Precision::Fp32Nchw
        {
            return None;
        }
        let per_camera = threads / cameras as i32;
        tch::set_num_threads(per_camera);
        let workers = net.encoders()[1..]
            .iter()
            .enumerate()
            .map(|(i, e)| Worker::spawn(i + 1, e.shallow_clone(), net.config.image, precision, per_camera))
            .collect();
        Some(CameraThreads { workers, restore: threads })
    }

    /// Each camera's keypoints of `images` (per camera [B, T, 3, H, W]), camera 0's on this thread.
    fn keypoints(&self, net: &BcNet, images: &[Tensor], train: bool, grad: bool) -> Vec<Tensor> {
        for (w, x) in self.workers.iter().zip(&images[1..]) {
            w.send(Job::Encode { frames: x.shallow_clone(), train, grad });
        }
        let encode = || net.encoders()[0].encode_clips(&images[0], net.config.image, train, net.training_precision());
        let first = if grad { encode() } else { tch::no_grad(encode) };
        std::iter::once(first)
            .chain(self.workers.iter().enumerate().map(|(i, w)| w.wait(i + 1).expect("an encoder's keypoints")))
            .collect()
    }

    /// [`BcNet::loss`] in training, back-propagated into the weights' gradients; returns the loss
    /// (its graph freed).
    pub fn loss_backward(&self, net: &BcNet, images: &[Tensor], proprio: Option<&Tensor>, targets: &Tensor) -> Tensor {
        let keypoints = self.keypoints(net, images, true, true);
        // The decoder's graph starts at leaves that stand for the keypoints, so its backward
        // stops there and each encoder's backward runs on its own thread.
        let leaves: Vec<Tensor> = keypoints.iter().map(|k| k.detach().set_requires_grad(true)).collect();
        let loss = net.decoder_loss(&net.observations(&leaves, proprio), targets, true);
        loss.backward();
        for ((w, k), leaf) in self.workers.iter().zip(&keypoints[1..]).zip(&leaves[1..]) {
            w.send(Job::Backward { keypoints: k.shallow_clone(), grad: leaf.grad() });
        }
        (&keypoints[0] * leaves[0].grad()).sum(Kind::Float).backward();
        for (i, w) in self.workers.iter().enumerate() {
            w.wait(i + 1);
        }
        loss.detach()
    }

    /// [`BcNet::loss`] in evaluation, without gradients (validation).
    pub fn validation_loss(
        &self,
        net: &BcNet,
        images: &[Tensor],
        proprio: Option<&Tensor>,
        targets: &Tensor,
    ) -> Tensor {
        let keypoints = self.keypoints(net, images, false, false);
        tch::no_grad(|| net.decoder_loss(&net.observations(&keypoints, proprio), targets, false))
    }
}

impl Drop for CameraThreads {
    fn drop(&mut self) {
        for w in &mut self.workers {
            w.jobs = None;
        }
        for w in &mut self.workers {
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
        tch::set_num_threads(self.restore);
    }
}
