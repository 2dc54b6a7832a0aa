//! The run's host key, read from its file (or [`KEY_VAR`]); what the key proves and how
//! frames are sealed with it are the protocol's ([`swarmrt_protocol::bridge::seal`]).

use std::path::Path;

pub use swarmrt_protocol::bridge::seal::*;

/// The key from `file`, or else from [`KEY_VAR`]. The file must be a regular file
/// that only its owner may read: a key others could read proves nothing.
pub fn load(file: Option<&Path>) -> Result<HostKey, KeyError> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    if let Some(path) = file {
        let name = path.display().to_string();
        let meta = std::fs::metadata(path).map_err(|e| KeyError::File(format!("{name}: {e}")))?;
        if !meta.is_file() || meta.len() > 4096 {
            return Err(KeyError::File(format!("{name}: not a host-key file")));
        }
        if meta.permissions().mode() & 0o077 != 0 {
            return Err(KeyError::File(format!(
                "{name}: mode {:o} lets other users read the run's host key: `chmod 600` it",
                meta.mode() & 0o777
            )));
        }
        let text =
            std::fs::read_to_string(path).map_err(|e| KeyError::File(format!("{name}: {e}")))?;
        return HostKey::from_hex(&text, &name);
    }
    match std::env::var(KEY_VAR) {
        Ok(text) => HostKey::from_hex(&text, KEY_VAR),
        Err(_) => Err(KeyError::Missing),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_file_others_may_read_is_refused() {
        let k = HostKey::new([0xab; 32]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("host-key");
        std::fs::write(&path, k.to_hex()).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load(Some(&path)).unwrap_err().to_string();
        assert!(e.contains("chmod 600"), "{e}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(load(Some(&path)).unwrap().to_hex(), k.to_hex());
    }
}
