//! Byte encodings of derived records.
//!
//! Feature matrix, version 1: `b"RFM1"`, fps (f64 LE), feature mask (u64
//! LE), frame count (u32 LE), then one u64 LE per frame (bit i − 1 = Fi).
//! Version 2 (`b"RFM2"`, a matrix with unknown cells, issue 19): the same,
//! then one known word (u64 LE) per frame. A matrix without unknown cells
//! is written as version 1, so stores without C3D gaps keep their bytes.

use super::StoreError;

/// A feature matrix as stored: native rate, rows and the defined-feature mask.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredFeatures {
    /// Frames per second.
    pub fps: f64,
    /// Bits of the defined features.
    pub mask: u64,
    /// One row per frame.
    pub rows: Vec<u64>,
    /// One known word per frame, `None` when every cell is known
    /// ([`crate::features::FeatureMatrix::known`]).
    pub known: Option<Vec<u64>>,
}

impl StoredFeatures {
    /// A computed feature matrix as stored.
    pub fn of(f: &crate::features::FeatureMatrix) -> StoredFeatures {
        StoredFeatures {
            fps: f.fps(),
            mask: f.feature_mask(),
            rows: f.rows().to_vec(),
            known: f.known().map(<[u64]>::to_vec),
        }
    }

    /// The feature matrix again (the standard set's mirror permutation).
    pub fn into_matrix(self) -> crate::features::FeatureMatrix {
        let m = crate::features::FeatureMatrix::from_rows(
            self.fps,
            self.rows,
            self.mask,
            crate::features::FeatureSet::standard().mirror_permutation(),
        );
        match self.known {
            Some(k) => m.with_known(k),
            None => m,
        }
    }
}

const MAGIC: &[u8; 4] = b"RFM1";
const MAGIC_KNOWN: &[u8; 4] = b"RFM2";

/// Encodes a feature matrix.
///
/// # Panics
/// When `known` has not one word per row (a programming error).
pub fn encode_features(f: &StoredFeatures) -> Vec<u8> {
    let words = f.known.as_ref().map_or(0, Vec::len);
    let mut out = Vec::with_capacity(24 + 8 * (f.rows.len() + words));
    out.extend_from_slice(if f.known.is_some() {
        MAGIC_KNOWN
    } else {
        MAGIC
    });
    out.extend_from_slice(&f.fps.to_le_bytes());
    out.extend_from_slice(&f.mask.to_le_bytes());
    out.extend_from_slice(&(f.rows.len() as u32).to_le_bytes());
    for r in &f.rows {
        out.extend_from_slice(&r.to_le_bytes());
    }
    if let Some(k) = &f.known {
        assert_eq!(k.len(), f.rows.len(), "one known word per row");
        for w in k {
            out.extend_from_slice(&w.to_le_bytes());
        }
    }
    out
}

/// Decodes a feature matrix; corrupt bytes give an error, never a panic.
pub fn decode_features(b: &[u8]) -> Result<StoredFeatures, StoreError> {
    let bad = |why: &str| StoreError::Corrupt(format!("feature matrix: {why}"));
    if b.len() < 24 || (&b[..4] != MAGIC && &b[..4] != MAGIC_KNOWN) {
        return Err(bad("bad header"));
    }
    let with_known = &b[..4] == MAGIC_KNOWN;
    let fps = f64::from_le_bytes(b[4..12].try_into().expect("8 bytes"));
    let mask = u64::from_le_bytes(b[12..20].try_into().expect("8 bytes"));
    let n = u32::from_le_bytes(b[20..24].try_into().expect("4 bytes")) as usize;
    let words = if with_known { 2 * n } else { n };
    if b.len() as u64 != 24 + 8 * words as u64 {
        return Err(bad("length does not match the frame count"));
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(bad("frame rate"));
    }
    let word = |c: &[u8]| u64::from_le_bytes(c.try_into().expect("8 bytes"));
    let rows = b[24..24 + 8 * n].chunks_exact(8).map(word).collect();
    let known = with_known.then(|| b[24 + 8 * n..].chunks_exact(8).map(word).collect());
    Ok(StoredFeatures {
        fps,
        mask,
        rows,
        known,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_corruption() {
        let f = StoredFeatures {
            fps: 120.0,
            mask: (1 << 39) - 1,
            rows: vec![0, 5, (1 << 39) - 1],
            known: None,
        };
        let b = encode_features(&f);
        assert_eq!(&b[..4], b"RFM1");
        assert_eq!(decode_features(&b).unwrap(), f);
        let k = StoredFeatures {
            known: Some(vec![(1 << 39) - 1, 4, 0]),
            ..f.clone()
        };
        let kb = encode_features(&k);
        assert_eq!(&kb[..4], b"RFM2");
        assert_eq!(kb.len(), b.len() + 24);
        assert_eq!(decode_features(&kb).unwrap(), k);
        assert!(decode_features(&kb[..kb.len() - 8]).is_err());
        assert!(decode_features(&b[..b.len() - 1]).is_err());
        assert!(decode_features(b"RFM2").is_err());
        let mut bad = b.clone();
        bad[4..12].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(decode_features(&bad).is_err());
    }
}
