//! Hosts prove they belong to the run: the run's host key, and frames sealed with it.
//!
//! Anyone who reaches a bridge's Zenoh endpoint can publish on the run's key
//! expressions. So every bridge of a run holds the run's host key (32 random bytes the
//! supervisor makes per run and writes to `<run dir>/host-key`, mode 0600; a bridge
//! started by hand on another machine is given a copy with `--key-file` or
//! [`KEY_VAR`]), and:
//! - a bridge's claim (its liveliness token) ends in a tag of the key over the run,
//!   the host and its ids: a claim without it is refused and logged;
//! - every frame carries a stamp and a tag (HMAC-SHA-256 of the key over the frame and
//!   the stamp, cut to 16 bytes). A frame whose tag is wrong is dropped, and so is one
//!   whose stamp is not newer than the last accepted from its host: a frame recorded
//!   from the wire and sent again (a kill, say) changes nothing.
//!
//! What this does not do: hide the run. Frames are not encrypted; a peer that reaches
//! the endpoint can read the ticks and states (a Zenoh TLS config, `--zenoh-config`,
//! or a private network keeps them from it).

use crate::time::Nanos;
use std::collections::HashMap;

use hmac::{Hmac, Mac};
use sha2::Sha256;

/// The environment variable that can hold the host key (hex) instead of `--key-file`.
pub const KEY_VAR: &str = "SWARMRT_HOST_KEY";

/// The bytes a seal adds to a frame: the stamp (8) and the tag (16).
pub const SEAL: usize = 8 + TAG;
const TAG: usize = 16;

/// The run's host key.
#[derive(Clone)]
pub struct HostKey([u8; 32]);

impl std::fmt::Debug for HostKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("HostKey(..)")
    }
}

/// Why a host key could not be had.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum KeyError {
    #[error("no host key: give the bridge the run's host key with --key-file FILE (the run writes it to <run dir>/host-key) or {KEY_VAR}")]
    Missing,
    #[error("{0}: a host key is 64 hex digits")]
    Malformed(String),
    #[error("{0}")]
    File(String),
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SealError {
    #[error("a frame not sealed with the run's host key")]
    Forged,
    #[error("a frame sent again (its stamp is not newer than the last one accepted)")]
    Replayed,
}

impl HostKey {
    pub fn new(bytes: [u8; 32]) -> Self {
        HostKey(bytes)
    }

    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    pub fn from_hex(text: &str, source: &str) -> Result<Self, KeyError> {
        let text = text.trim();
        let bad = || KeyError::Malformed(source.to_string());
        if text.len() != 64 || !text.is_ascii() {
            return Err(bad());
        }
        let mut key = [0u8; 32];
        for (i, b) in key.iter_mut().enumerate() {
            *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
        }
        Ok(HostKey(key))
    }

    fn mac(&self, parts: &[&[u8]]) -> Hmac<Sha256> {
        let mut mac =
            <Hmac<Sha256> as Mac>::new_from_slice(&self.0).expect("HMAC takes any key length");
        for p in parts {
            mac.update(&(p.len() as u64).to_le_bytes());
            mac.update(p);
        }
        mac
    }

    /// The tag a claim of `host` on `ids` carries in its token key (32 hex digits).
    pub fn claim_tag(&self, run: &str, host: u32, ids: &std::ops::Range<usize>) -> String {
        let what = format!("claim/{run}/{host}/{}/{}", ids.start, ids.end);
        let tag = self.mac(&[what.as_bytes()]).finalize().into_bytes();
        tag[..TAG].iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Whether `tag` is the claim tag of `host` on `ids`.
    pub fn claim_holds(
        &self,
        run: &str,
        host: u32,
        ids: &std::ops::Range<usize>,
        tag: &str,
    ) -> bool {
        // Both are hex of fixed length: compare every byte, whatever the first difference.
        let want = self.claim_tag(run, host, ids);
        want.len() == tag.len()
            && want
                .bytes()
                .zip(tag.bytes())
                .fold(0u8, |d, (a, b)| d | (a ^ b))
                == 0
    }
}

/// Seals the frames one bridge sends: stamps strictly increase.
#[derive(Debug)]
pub struct Sealer {
    key: HostKey,
    last: u64,
}

impl Sealer {
    pub fn new(key: HostKey) -> Self {
        Sealer { key, last: 0 }
    }

    /// `frame` with its stamp (at least `now`, and newer than the last) and tag.
    pub fn seal(&mut self, mut frame: Vec<u8>, now: Nanos) -> Vec<u8> {
        let stamp = now.as_ns().max(self.last + 1);
        self.last = stamp;
        frame.extend_from_slice(&stamp.to_le_bytes());
        let tag = self.key.mac(&[&frame]).finalize().into_bytes();
        frame.extend_from_slice(&tag[..TAG]);
        frame
    }
}

/// Checks the frames that come in, per sending host.
#[derive(Debug)]
pub struct Opener {
    key: HostKey,
    last: HashMap<u32, u64>,
}

impl Opener {
    pub fn new(key: HostKey) -> Self {
        Opener {
            key,
            last: HashMap::new(),
        }
    }

    /// The frame inside `bytes` from `host`, if its tag holds and its stamp is new.
    pub fn open<'a>(&mut self, host: u32, bytes: &'a [u8]) -> Result<&'a [u8], SealError> {
        if bytes.len() < SEAL {
            return Err(SealError::Forged);
        }
        let (signed, tag) = bytes.split_at(bytes.len() - TAG);
        self.key
            .mac(&[signed])
            .verify_truncated_left(tag)
            .map_err(|_| SealError::Forged)?;
        let (frame, stamp) = signed.split_at(signed.len() - 8);
        let stamp = u64::from_le_bytes(stamp.try_into().unwrap_or_default());
        let last = self.last.entry(host).or_insert(0);
        if stamp <= *last {
            return Err(SealError::Replayed);
        }
        *last = stamp;
        Ok(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    fn key(b: u8) -> HostKey {
        HostKey::new([b; 32])
    }

    #[test]
    fn a_sealed_frame_opens_once_and_only_with_its_key() {
        let mut s = Sealer::new(key(1));
        let mut o = Opener::new(key(1));
        let a = s.seal(b"tick 1".to_vec(), at(100));
        let b = s.seal(b"tick 2".to_vec(), at(100));
        assert_eq!(o.open(0, &a), Ok(&b"tick 1"[..]));
        assert_eq!(
            o.open(0, &b),
            Ok(&b"tick 2"[..]),
            "stamps increase even at one time"
        );
        assert_eq!(o.open(0, &a), Err(SealError::Replayed));
        // Another host has stamps of its own.
        assert_eq!(o.open(1, &a), Ok(&b"tick 1"[..]));
        // Another key, a changed byte, a short frame: forged.
        let mut other = Sealer::new(key(2));
        assert_eq!(
            o.open(0, &other.seal(b"kill".to_vec(), at(500))),
            Err(SealError::Forged)
        );
        let mut c = s.seal(b"kill 3".to_vec(), at(600));
        c[5] ^= 1;
        assert_eq!(o.open(0, &c), Err(SealError::Forged));
        assert_eq!(o.open(0, b"short"), Err(SealError::Forged));
    }

    #[test]
    fn a_claim_tag_binds_the_run_the_host_and_the_ids() {
        let k = key(7);
        let tag = k.claim_tag("r", 1, &(2..4));
        assert_eq!(tag.len(), 32);
        assert!(k.claim_holds("r", 1, &(2..4), &tag));
        assert!(!k.claim_holds("r", 1, &(2..5), &tag));
        assert!(!k.claim_holds("r", 2, &(2..4), &tag));
        assert!(!k.claim_holds("s", 1, &(2..4), &tag));
        assert!(!key(8).claim_holds("r", 1, &(2..4), &tag));
    }

    #[test]
    fn keys_round_trip_through_hex_and_bad_ones_are_named() {
        let k = key(0xab);
        assert_eq!(HostKey::from_hex(&k.to_hex(), "f").unwrap().0, k.0);
        assert_eq!(
            HostKey::from_hex("abc", "f").unwrap_err(),
            KeyError::Malformed("f".into())
        );
        assert!(HostKey::from_hex(&"zz".repeat(32), "f").is_err());
    }
}
