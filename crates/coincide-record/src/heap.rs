//! A version-1 recording's variable-length texts live in HDF5's global heap, which has
//! no checksum, and libhdf5 1.10 trusts it: a collection whose free-space object has
//! size 0 loops for ever, an object size past the collection's end reads out of
//! bounds, and a text whose stored length disagrees with its heap object makes the
//! library allocate up to 4 GiB or copy past its buffer. So before libhdf5 sees such a
//! file, every global heap collection in its bytes is walked here, and every reference
//! to one of its objects (length, collection address, index) found in the file is
//! checked against the object it names.

use std::collections::HashMap;

/// "GCOL", version 1, three reserved bytes.
const SIGNATURE: &[u8; 8] = b"GCOL\x01\x00\x00\x00";
/// An object's header: index (2), reference count (2), reserved (4), size (8).
const OBJECT_HEADER: usize = 16;

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// Checks the global heap collections of a file (8-byte lengths and addresses, as
/// every recording has) and the references to their objects; `Err` says what is
/// damaged.
pub(crate) fn check(bytes: &[u8]) -> Result<(), String> {
    // Each collection's address, and its objects' sizes by index.
    let mut collections: Vec<(u64, HashMap<u32, u64>, u64)> = Vec::new();
    let mut at = 0;
    while let Some(found) = find(&bytes[at..], SIGNATURE) {
        let start = at + found;
        at = start + 1;
        let size = u64_at(bytes, start + 8).ok_or("a global heap collection is cut short")?;
        let end = usize::try_from(size)
            .ok()
            .and_then(|s| start.checked_add(s))
            .filter(|&e| e <= bytes.len() && size >= 16)
            .ok_or_else(|| {
                format!("a global heap collection at byte {start} claims {size} bytes, past the file's end")
            })?;
        let mut objects = HashMap::new();
        let mut p = start + 16;
        while p < end {
            if p + OBJECT_HEADER > end {
                break; // the last few bytes: free space
            }
            let index = u16_at(bytes, p).ok_or("cut short")?;
            let object = u64_at(bytes, p + 8).ok_or("cut short")?;
            let need = if index == 0 {
                object
            } else {
                object
                    .checked_add(7)
                    .map(|s| s / 8 * 8 + OBJECT_HEADER as u64)
                    .unwrap_or(u64::MAX)
            };
            if need < OBJECT_HEADER as u64 || need > (end - p) as u64 {
                return Err(format!(
                    "global heap object {index} at byte {p} has size {object}, which does not fit its collection (bytes {start} to {end})"
                ));
            }
            if index != 0 && objects.insert(u32::from(index), object).is_some() {
                return Err(format!(
                    "global heap collection at byte {start} holds object {index} twice"
                ));
            }
            p += need as usize;
        }
        collections.push((start as u64, objects, size));
    }
    // Every reference to a collection: the 4-byte length before the address, the
    // index after it.
    for (address, objects, size) in &collections {
        let needle = address.to_le_bytes();
        let mut at = 0;
        while let Some(found) = find(&bytes[at..], &needle) {
            let hit = at + found;
            at = hit + 1;
            let (Some(length), Some(index)) = (
                hit.checked_sub(4).and_then(|p| u32_at(bytes, p)),
                u32_at(bytes, hit + 8),
            ) else {
                continue;
            };
            match objects.get(&index) {
                Some(&object) if object == u64::from(length) => {}
                Some(&object) => {
                    return Err(format!(
                        "a variable-length text at byte {} claims {length} bytes, but its global heap object {index} holds {object}",
                        hit - 4
                    ))
                }
                // An index the collection does not hold, with the length of one of its
                // objects: a genuine reference whose index was damaged. Other bytes that
                // happen to hold the address (a dimension, a key, table data) are left
                // alone: their neighbours are not an object's length.
                None if length > 0
                    && u64::from(length) <= *size
                    && objects.values().any(|&o| o == u64::from(length)) =>
                {
                    return Err(format!(
                        "a variable-length text at byte {} names global heap object {index}, which its collection does not hold",
                        hit - 4
                    ))
                }
                None => {}
            }
        }
    }
    Ok(())
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

/// The HDF5 signature, at byte 0 of every recording (no user block).
const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

/// Checks, in a file of the old format (superblock version 0 or 1, object headers
/// without checksums), that every attribute message's name, datatype and dataspace fit
/// inside the message: libhdf5 1.10 reads past them otherwise (a flipped size byte
/// crashed it). A damaged message whose own header no longer looks like one is left to
/// libhdf5, which refuses it.
pub(crate) fn check_attribute_messages(bytes: &[u8]) -> Result<(), String> {
    if bytes.get(..8) != Some(HDF5_SIGNATURE.as_slice()) || bytes.get(8).is_none_or(|&v| v >= 2) {
        return Ok(());
    }
    let pad8 = |n: usize| n.div_ceil(8) * 8;
    let mut p = 0;
    while p + 16 <= bytes.len() {
        let at = p;
        p += 1;
        // A version-1 object header message: type 0x000C (attribute), size, flags,
        // three reserved zero bytes; then the attribute's version.
        if bytes[at] != 0x0c || bytes[at + 1] != 0 || bytes[at + 5..at + 8] != [0, 0, 0] {
            continue;
        }
        let size = usize::from(u16_at(bytes, at + 2).unwrap_or(0));
        if size < 16 || at + 8 + size > bytes.len() {
            continue; // not an attribute message after all
        }
        let version = bytes[at + 8];
        if !(1..=3).contains(&version) {
            // Looks like one but is not of a version libhdf5 knows: it crashes
            // rather than refuse some of these.
            if bytes[at + 9..at + 16].iter().filter(|&&b| b == 0).count() >= 3
                && bytes[at + 4] < 0x20
            {
                return Err(format!(
                    "the attribute message at byte {at} is damaged: version {version}"
                ));
            }
            continue;
        }
        if version == 1 && bytes[at + 9] != 0 {
            continue;
        }
        let field = |k: usize| usize::from(u16_at(bytes, at + 10 + 2 * k).unwrap_or(u16::MAX));
        let (name, datatype, dataspace) = (field(0), field(1), field(2));
        if name == 0 {
            continue;
        }
        let (header, pad): (usize, fn(usize) -> usize) = match version {
            1 => (8, pad8),
            2 => (8, |n| n),
            _ => (9, |n| n),
        };
        let need = header + pad(name) + pad(datatype) + pad(dataspace);
        let damaged = |why: String| format!("the attribute message at byte {at} is damaged: {why}");
        if need > size {
            return Err(damaged(format!(
                "its parts ({name} + {datatype} + {dataspace} bytes) do not fit its {size} bytes"
            )));
        }
        let body = at + 8 + header;
        let name_bytes = &bytes[body..body + name];
        if name_bytes.last() != Some(&0) || name_bytes[..name - 1].contains(&0) {
            return Err(damaged("its name is not a NUL-terminated string".into()));
        }
        let dt = body + pad(name);
        check_datatype(&bytes[dt..dt + datatype]).map_err(damaged)?;
    }
    Ok(())
}

/// A number's datatype (fixed-point or floating-point) whose bit fields lie inside its
/// size; other classes are left to libhdf5.
fn check_datatype(dt: &[u8]) -> Result<(), String> {
    let Some(&head) = dt.first() else {
        return Err("an empty datatype".into());
    };
    let class = head & 0x0f;
    if !matches!(class, 0 | 1) || dt.len() < 12 {
        return Ok(());
    }
    let size = u32_at(dt, 4).unwrap_or(0) as usize;
    let offset = usize::from(u16_at(dt, 8).unwrap_or(u16::MAX));
    let precision = usize::from(u16_at(dt, 10).unwrap_or(u16::MAX));
    if !(1..=16).contains(&size) || precision == 0 || offset + precision > 8 * size {
        return Err(format!(
            "a number of {size} bytes with {precision} bits at bit {offset}"
        ));
    }
    if class == 1 {
        let (Some(&el), Some(&es), Some(&ml), Some(&ms)) =
            (dt.get(12), dt.get(13), dt.get(14), dt.get(15))
        else {
            return Err("a floating-point type cut short".into());
        };
        let (el, es, ml, ms) = (
            usize::from(el),
            usize::from(es),
            usize::from(ml),
            usize::from(ms),
        );
        if es == 0 || ms == 0 || el + es > precision || ml + ms > precision {
            return Err(format!(
                "a floating-point type whose exponent ({es} bits at {el}) or mantissa ({ms} bits at {ml}) lies outside its {precision} bits"
            ));
        }
    }
    Ok(())
}
