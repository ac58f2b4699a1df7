//! Key files for signed datagrams: 64 hexadecimal digits (32 bytes) and a newline, readable
//! by their owner only (a key readable by the group or others is refused, as ssh refuses
//! such a private key). `helictl rig keygen FILE` writes one.

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::Path;

use crate::protocol::Key;

/// Why a key file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    /// It could not be read or written.
    #[error("key file {path}: {error}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// The group or others may read it.
    #[error(
        "key file {path}: permissions {mode:04o} are too open; it must be readable by its owner only (chmod 600 {path})"
    )]
    TooOpen {
        /// The path.
        path: String,
        /// Its permission bits.
        mode: u32,
    },
    /// Not 64 hexadecimal digits.
    #[error("key file {path}: expected 64 hexadecimal digits (32 bytes), {found}")]
    Format {
        /// The path.
        path: String,
        /// What was there instead (never the key itself).
        found: String,
    },
}

/// Reads the key in `path` (see the module docs).
pub fn read_key(path: &Path) -> Result<Key, KeyFileError> {
    let p = path.display().to_string();
    let io = |error| KeyFileError::Io {
        path: p.clone(),
        error,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyFileError::TooOpen { path: p, mode });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    let hex = text.trim();
    let format = |found: String| KeyFileError::Format {
        path: p.clone(),
        found,
    };
    if hex.len() != 64 {
        return Err(format(format!("found {} characters", hex.len())));
    }
    let mut key = [0u8; 32];
    for (i, byte) in key.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
            .map_err(|_| format("found a character that is not a hexadecimal digit".into()))?;
    }
    Ok(Key::new(key))
}

/// 8 random bytes from the kernel (`/dev/urandom`), for nonces.
pub fn random_u64() -> std::io::Result<u64> {
    let mut b = [0u8; 8];
    std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom")?, &mut b)?;
    Ok(u64::from_le_bytes(b))
}

/// Writes a new random key to `path` with permissions 0600; an existing file is never
/// overwritten.
pub fn write_new_key(path: &Path) -> Result<(), KeyFileError> {
    let p = path.display().to_string();
    let io = |error| KeyFileError::Io {
        path: p.clone(),
        error,
    };
    let mut bytes = [0u8; 32];
    std::io::Read::read_exact(
        &mut std::fs::File::open("/dev/urandom").map_err(io)?,
        &mut bytes,
    )
    .map_err(io)?;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(io)?;
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    writeln!(f, "{hex}").map_err(io)?;
    f.sync_all().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_key_reads_back_and_open_permissions_are_refused() {
        let dir = std::env::temp_dir().join(format!("helictl-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rig.key");
        let _ = std::fs::remove_file(&path);
        write_new_key(&path).unwrap();
        let k = read_key(&path).unwrap();
        assert_eq!(read_key(&path).unwrap(), k);
        assert!(
            write_new_key(&path).is_err(),
            "an existing key is never overwritten"
        );
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = read_key(&path).unwrap_err().to_string();
        assert!(e.contains("too open") && e.contains("0640"), "{e}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::fs::write(&path, "not a key\n").unwrap();
        let e = read_key(&path).unwrap_err().to_string();
        assert!(e.contains("64 hexadecimal digits"), "{e}");
        assert!(
            !e.contains("not a key"),
            "the contents are never echoed: {e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
