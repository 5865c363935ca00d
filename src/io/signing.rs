//! Optional ed25519 signatures of calibrations, against a deliberate edit
//! (the id only catches accidental damage: anyone can recompute it). A
//! signature signs the canonical encoding that the id hashes; keys are
//! PKCS#8 PEM files (`tiltcal keygen`). When trusted keys are given, a
//! calibration must carry a valid signature by one of them.

use crate::core::record::{CalibrationRecord, SignatureRecord};
use ed25519_dalek::pkcs8::spki::der::pem::LineEnding;
use ed25519_dalek::pkcs8::{DecodePrivateKey, DecodePublicKey, EncodePrivateKey, EncodePublicKey};
use ed25519_dalek::{Signature, Signer, SigningKey, Verifier, VerifyingKey};
use std::io::Read;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SigningError {
    #[error("{}: {reason}", path.display())]
    Key { path: PathBuf, reason: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the calibration is not signed, and trusted keys are required ({})", trusted.join(", "))]
    Unsigned { trusted: Vec<String> },
    #[error("the calibration is signed by key {key}, which is not one of the trusted keys ({})", trusted.join(", "))]
    Untrusted { key: String, trusted: Vec<String> },
    #[error(
        "the signature by key {key} does not match the content: the file was changed after it was signed"
    )]
    Invalid { key: String },
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}

fn key_error(path: &Path, reason: impl std::fmt::Display) -> SigningError {
    SigningError::Key {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// A new key pair: `dir/tiltcal_signing.pem` (private, mode 0600) and
/// `dir/tiltcal_signing.pub.pem`. Refuses to overwrite either.
pub fn keygen(dir: &Path) -> Result<(PathBuf, PathBuf), SigningError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SigningError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut seed = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut seed))
        .map_err(io(Path::new("/dev/urandom")))?;
    let key = SigningKey::from_bytes(&seed);
    let private = dir.join("tiltcal_signing.pem");
    let public = dir.join("tiltcal_signing.pub.pem");
    let private_pem = key
        .to_pkcs8_pem(LineEnding::LF)
        .map_err(|e| key_error(&private, e))?;
    let public_pem = key
        .verifying_key()
        .to_public_key_pem(LineEnding::LF)
        .map_err(|e| key_error(&public, e))?;
    use std::os::unix::fs::OpenOptionsExt;
    for (path, text, mode) in [
        (&private, private_pem.as_str(), 0o600),
        (&public, public_pem.as_str(), 0o644),
    ] {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode)
            .open(path)
            .map_err(io(path))?;
        std::io::Write::write_all(&mut f, text.as_bytes())
            .and_then(|_| f.sync_all())
            .map_err(io(path))?;
    }
    Ok((private, public))
}

/// A PEM key file is a few hundred bytes; anything beyond this is not one.
pub const MAX_KEY_BYTES: u64 = 64 * 1024;

fn read_key(path: &Path) -> Result<String, SigningError> {
    crate::io::limits::read_bounded(path, MAX_KEY_BYTES).map_err(|e| match e {
        crate::io::limits::LimitError::Io(source) => SigningError::Io {
            path: path.to_path_buf(),
            source,
        },
        other => key_error(path, format!("not a key file: {other}")),
    })
}

pub fn load_signing_key(path: &Path) -> Result<SigningKey, SigningError> {
    let text = read_key(path)?;
    SigningKey::from_pkcs8_pem(&text)
        .map_err(|e| key_error(path, format!("not a PKCS#8 ed25519 private key: {e}")))
}

pub fn load_public_key(path: &Path) -> Result<VerifyingKey, SigningError> {
    let text = read_key(path)?;
    VerifyingKey::from_public_key_pem(&text)
        .map_err(|e| key_error(path, format!("not an ed25519 public key (SPKI PEM): {e}")))
}

/// The public keys in `paths` (PEM files), the first bad one named.
pub fn load_public_keys(paths: &[String]) -> Result<Vec<VerifyingKey>, SigningError> {
    paths
        .iter()
        .map(|p| load_public_key(Path::new(p)))
        .collect()
}

/// The record signed by `key` (any earlier signature replaced).
pub fn sign(mut record: CalibrationRecord, key: &SigningKey) -> CalibrationRecord {
    let signature = key.sign(&record.canonical_content());
    record.signature = Some(SignatureRecord {
        public_key: hex(key.verifying_key().as_bytes()),
        value: hex(&signature.to_bytes()),
    });
    record
}

/// Trusted public keys, as their hex, for messages and matching.
pub fn key_names(keys: &[VerifyingKey]) -> Vec<String> {
    keys.iter().map(|k| hex(k.as_bytes())).collect()
}

/// With no trusted keys, anything passes; with some, the record must be
/// signed by one of them, over its present content.
pub fn verify(record: &CalibrationRecord, trusted: &[VerifyingKey]) -> Result<(), SigningError> {
    if trusted.is_empty() {
        return Ok(());
    }
    let names = key_names(trusted);
    let Some(sig) = &record.signature else {
        return Err(SigningError::Unsigned { trusted: names });
    };
    let Some(key) = trusted.iter().find(|k| hex(k.as_bytes()) == sig.public_key) else {
        return Err(SigningError::Untrusted {
            key: sig.public_key.clone(),
            trusted: names,
        });
    };
    let invalid = || SigningError::Invalid {
        key: sig.public_key.clone(),
    };
    let bytes: [u8; 64] = unhex(&sig.value)
        .and_then(|b| b.try_into().ok())
        .ok_or_else(invalid)?;
    key.verify(&record.canonical_content(), &Signature::from_bytes(&bytes))
        .map_err(|_| invalid())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_records_verify_and_any_change_or_other_key_is_refused() {
        let dir = std::env::temp_dir().join(format!("tiltcal-keys-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (private, public) = keygen(&dir).unwrap();
        assert!(keygen(&dir).is_err(), "no overwrite");
        let key = load_signing_key(&private).unwrap();
        let trusted = [load_public_key(&public).unwrap()];
        let record = CalibrationRecord::identity("2026-01-01T00:00:00Z", 1e-5);
        assert!(matches!(
            verify(&record, &trusted),
            Err(SigningError::Unsigned { .. })
        ));
        assert!(verify(&record, &[]).is_ok());
        let signed = sign(record, &key);
        verify(&signed, &trusted).unwrap();
        // The signature does not enter the id.
        assert_eq!(signed.content_id(), signed.id);
        let mut changed = signed.clone();
        changed.noise_sigma_g = 2e-5;
        let changed = changed.with_id();
        assert!(matches!(
            verify(&changed, &trusted),
            Err(SigningError::Invalid { .. })
        ));
        let other = SigningKey::from_bytes(&[7u8; 32]);
        let e = verify(&sign(signed.clone(), &other), &trusted)
            .unwrap_err()
            .to_string();
        assert!(e.contains(&hex(other.verifying_key().as_bytes())), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
