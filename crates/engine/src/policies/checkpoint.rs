//! What a `bc` checkpoint says of itself, read from its safetensors file without libtorch: the
//! file is an 8-byte little-endian header length, a JSON header naming each tensor's dtype and
//! byte range, then the bytes. `aquabot train` stores the network's configuration as the U8
//! tensor `__config_json`.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The configuration a `bc` checkpoint was trained with (`BcConfig` as JSON), or `None` when the
/// file is not such a checkpoint.
pub fn bc_config(path: &Path) -> Option<serde_json::Value> {
    let mut f = std::fs::File::open(path).ok()?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).ok()?;
    let len = u64::from_le_bytes(len);
    // A header of more than 100 MB is not one of ours.
    if len > 100_000_000 {
        return None;
    }
    let mut header = vec![0u8; len as usize];
    f.read_exact(&mut header).ok()?;
    let header: serde_json::Value = serde_json::from_slice(&header).ok()?;
    let entry = header.get("__config_json")?;
    if entry.get("dtype")?.as_str()? != "U8" {
        return None;
    }
    let range = entry.get("data_offsets")?.as_array()?;
    let (start, end) = (range.first()?.as_u64()?, range.get(1)?.as_u64()?);
    if end < start || end - start > 10_000_000 {
        return None;
    }
    f.seek(SeekFrom::Start(8 + len + start)).ok()?;
    let mut bytes = vec![0u8; (end - start) as usize];
    f.read_exact(&mut bytes).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// The decoder of a `bc` checkpoint (`mlp`, `diffusion`, `act`; checkpoints from before decoders
/// were selectable are MLPs), with `continuous` appended when its gripper is regressed rather
/// than pressed, e.g. `diffusion, continuous gripper`.
pub fn bc_decoder(path: &Path) -> Option<String> {
    let config = bc_config(path)?;
    let decoder = config.get("decoder").and_then(|d| d.as_str()).unwrap_or("mlp").to_string();
    let buttons = config.get("binary").and_then(|b| b.as_array()).is_some_and(|b| !b.is_empty());
    Some(if buttons { decoder } else { format!("{decoder}, continuous gripper") })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A safetensors file as `aquabot train` writes one: `__config_json` among other tensors.
    fn write(path: &Path, config: &str) {
        let weights = [0u8; 16];
        let header = format!(
            r#"{{"a.weight":{{"dtype":"F32","shape":[4],"data_offsets":[0,16]}},"__config_json":{{"dtype":"U8","shape":[{}],"data_offsets":[16,{}]}}}}"#,
            config.len(),
            16 + config.len()
        );
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend(header.as_bytes());
        bytes.extend(weights);
        bytes.extend(config.as_bytes());
        std::fs::write(path, bytes).unwrap();
    }

    #[test]
    fn reads_the_decoder_of_a_checkpoint_and_calls_an_old_one_an_mlp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.safetensors");
        write(&p, r#"{"width":16,"decoder":"diffusion","binary":[6,7]}"#);
        assert_eq!(bc_decoder(&p).as_deref(), Some("diffusion"));
        write(&p, r#"{"width":16,"binary":[6,7]}"#);
        assert_eq!(bc_decoder(&p).as_deref(), Some("mlp"));
        write(&p, r#"{"width":16,"decoder":"act","binary":[]}"#);
        assert_eq!(bc_decoder(&p).as_deref(), Some("act, continuous gripper"));
        std::fs::write(&p, b"not a checkpoint").unwrap();
        assert_eq!(bc_decoder(&p), None);
        assert_eq!(bc_decoder(&dir.path().join("missing")), None);
    }
}
