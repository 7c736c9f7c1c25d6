//! Decoded frames kept beside a dataset, so that training decodes each JPEG once.
//!
//! One episode camera's frames, decoded and resized to the network's input size, are kept as
//! raw bytes `[T, 3, S, S]` in `DATASET.frames/KEY.u8`. KEY is the SHA-256 of the format
//! version, the size and every JPEG's bytes in order: it names the content, so a DAgger round
//! that adds episodes only adds files, a dataset collected again under the same name never reads
//! another dataset's frames, and a file whose length is not `T * 3 * S * S` is decoded again.
//! Files are written to a temporary name and renamed, so an interrupted write leaves no file
//! that could be read. The directory can be deleted at any time; only decoding time is lost.

use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use tch::{Kind, Tensor};

/// Bumped when what is stored for the same JPEGs changes (decoder, resize, layout).
const FORMAT: &str = "aquabot-frames-1";

/// Where decoded frames are kept, or nowhere.
#[derive(Clone, Debug)]
pub struct FrameCache {
    dir: Option<PathBuf>,
}

impl FrameCache {
    /// The cache of `dataset`: the directory `DATASET.frames` beside it.
    pub fn beside(dataset: &Path) -> FrameCache {
        let mut name = dataset.as_os_str().to_owned();
        name.push(".frames");
        FrameCache { dir: Some(PathBuf::from(name)) }
    }

    /// No cache: every load decodes.
    pub fn disabled() -> FrameCache {
        FrameCache { dir: None }
    }

    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// The key of a sequence of JPEGs decoded at `size`.
    pub fn key<'a>(jpegs: impl IntoIterator<Item = &'a [u8]>, size: i64) -> String {
        let mut h = Sha256::new();
        h.update(FORMAT.as_bytes());
        h.update(size.to_le_bytes());
        for j in jpegs {
            // The length first, so that two sequences cannot hash alike by moving a boundary.
            h.update((j.len() as u64).to_le_bytes());
            h.update(j);
        }
        hex::encode(h.finalize())
    }

    fn file(&self, key: &str) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join(format!("{key}.u8")))
    }

    /// The kept frames of `key` as `[frames, 3, size, size]` u8, if a complete file is there.
    pub fn load(&self, key: &str, frames: i64, size: i64) -> Option<Tensor> {
        let bytes = std::fs::read(self.file(key)?).ok()?;
        if bytes.len() as i64 != frames * 3 * size * size {
            return None;
        }
        Some(Tensor::from_slice(&bytes).view([frames, 3, size, size]))
    }

    /// Keeps `frames` ([T, 3, S, S] u8) under `key`. Does nothing when disabled.
    pub fn store(&self, key: &str, frames: &Tensor) -> std::io::Result<()> {
        let (Some(dir), Some(path)) = (self.dir.as_ref(), self.file(key)) else {
            return Ok(());
        };
        std::fs::create_dir_all(dir)?;
        let bytes = Vec::<u8>::try_from(frames.to_kind(Kind::Uint8).contiguous().view(-1))
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        let tmp = dir.join(format!("{key}.{}.tmp", std::process::id()));
        let written = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            std::fs::rename(&tmp, &path)
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_come_back_as_stored_and_a_short_file_is_not_read() {
        let _rng = crate::torch_rng();
        let dir = tempfile::tempdir().unwrap();
        let cache = FrameCache::beside(&dir.path().join("demos.db"));
        let jpegs: Vec<Vec<u8>> = vec![vec![1, 2, 3], vec![4, 5]];
        let key = FrameCache::key(jpegs.iter().map(|j| j.as_slice()), 4);
        assert_eq!(cache.load(&key, 2, 4).map(|t| t.size()), None, "nothing kept yet");
        let frames = Tensor::randint(256, [2, 3, 4, 4], (Kind::Uint8, tch::Device::Cpu));
        cache.store(&key, &frames).unwrap();
        assert!(cache.dir().unwrap().ends_with("demos.db.frames"));
        let back = cache.load(&key, 2, 4).expect("kept");
        assert!(back.equal(&frames));
        // Another size, another key; another frame count does not match the file.
        assert_ne!(key, FrameCache::key(jpegs.iter().map(|j| j.as_slice()), 8));
        assert!(cache.load(&key, 3, 4).is_none());
        // A boundary moved between two JPEGs is another sequence.
        let moved: Vec<Vec<u8>> = vec![vec![1, 2], vec![3, 4, 5]];
        assert_ne!(key, FrameCache::key(moved.iter().map(|j| j.as_slice()), 4));
        // A truncated file (a write cut short by hand) is not read.
        let path = cache.dir().unwrap().join(format!("{key}.u8"));
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        assert!(cache.load(&key, 2, 4).is_none());
        // No temporary file is left behind.
        let names: Vec<String> = std::fs::read_dir(cache.dir().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names, vec![format!("{key}.u8")]);
        let off = FrameCache::disabled();
        off.store(&key, &frames).unwrap();
        assert!(off.load(&key, 2, 4).is_none());
    }
}
