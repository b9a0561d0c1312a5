//! The GLB 2.0 container: a 12-byte header, a JSON chunk and a BIN chunk.
//!
//! Per the spec every chunk is padded to a multiple of 4 bytes — the JSON chunk with
//! spaces (0x20), the BIN chunk with zeros — and every length is a little-endian u32, so
//! the whole file must stay under 4 GiB.

use crate::GltfError;

const MAGIC: &[u8; 4] = b"glTF";
const VERSION: u32 = 2;
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

/// Packs `json` and `bin` into a GLB file (no BIN chunk when `bin` is empty).
pub(crate) fn encode(json: &[u8], bin: &[u8]) -> Result<Vec<u8>, GltfError> {
    let json_len = padded(json.len());
    let bin_len = padded(bin.len());
    let total = 12 + 8 + json_len + if bin.is_empty() { 0 } else { 8 + bin_len };
    let total32 = u32::try_from(total).map_err(|_| GltfError::TooLarge {
        what: "the GLB file",
        size: total as u64,
        limit: u32::MAX as u64,
    })?;
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&total32.to_le_bytes());
    push_chunk(&mut out, CHUNK_JSON, json, json_len, b' ');
    if !bin.is_empty() {
        push_chunk(&mut out, CHUNK_BIN, bin, bin_len, 0);
    }
    Ok(out)
}

fn padded(len: usize) -> usize {
    len.div_ceil(4) * 4
}

fn push_chunk(out: &mut Vec<u8>, kind: u32, data: &[u8], padded_len: usize, pad: u8) {
    // `padded_len` fits u32: the total was checked.
    out.extend_from_slice(&(padded_len as u32).to_le_bytes());
    out.extend_from_slice(&kind.to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len() + padded_len - data.len(), pad);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_lengths_and_padding() {
        let glb = encode(b"{\"a\":1}", &[1, 2, 3, 4, 5]).unwrap();
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(u32::from_le_bytes(glb[4..8].try_into().unwrap()), 2);
        assert_eq!(
            u32::from_le_bytes(glb[8..12].try_into().unwrap()) as usize,
            glb.len()
        );
        assert_eq!(u32::from_le_bytes(glb[12..16].try_into().unwrap()), 8);
        assert_eq!(&glb[20..28], b"{\"a\":1} ");
        let bin_at = 28;
        assert_eq!(
            u32::from_le_bytes(glb[bin_at..bin_at + 4].try_into().unwrap()),
            8
        );
        assert_eq!(&glb[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(&glb[bin_at + 8..], &[1, 2, 3, 4, 5, 0, 0, 0]);
        assert_eq!(glb.len() % 4, 0);
    }

    #[test]
    fn no_bin_chunk_without_data() {
        let glb = encode(b"{}", &[]).unwrap();
        assert_eq!(glb.len(), 12 + 8 + 4);
    }
}
