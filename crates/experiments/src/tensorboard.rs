//! TensorBoard event files, written by hand: no maintained Rust crate writes them without
//! pulling in a protobuf toolchain (`tensorboard-rs`, the one that exists, is inactive since
//! 2022 and brings `protobuf` 2 and `image` 0.23). The format is small: a file of TFRecords
//! (length, masked CRC-32C of the length, data, masked CRC-32C of the data), each an `Event`
//! protobuf; the first carries `file_version = "brain.Event:2"`, the rest one scalar summary
//! each (`Summary.Value { tag, simple_value }`). [`read_scalars`] reads them back, checking
//! every checksum.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// The run's one event file, relative to the run folder (`tensorboard --logdir runs` finds
/// it: TensorBoard reads any file whose name contains `tfevents`). One fixed name, so that a
/// checkpoint can record its length and a resumed run continues it.
pub const EVENTS_PATH: &str = "tb/events.out.tfevents.0000000000.veer";

/// CRC-32C (Castagnoli), bitwise-reflected, as TFRecord uses it.
pub fn crc32c(data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0x82F6_3B78 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut c = !0u32;
    for &b in data {
        c = TABLE[((c ^ u32::from(b)) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

/// TFRecord's masked CRC: rotated right by 15 and offset, so that a CRC of data holding CRCs is
/// not degenerate.
fn masked(crc: u32) -> u32 {
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn field_bytes(field: u64, bytes: &[u8], out: &mut Vec<u8>) {
    varint((field << 3) | 2, out);
    varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

/// An `Event { wall_time, step, (file_version | summary) }`.
fn event(wall_time: f64, step: u64, what: Payload<'_>) -> Vec<u8> {
    let mut e = Vec::with_capacity(64);
    e.push(0x09); // field 1, fixed64
    e.extend_from_slice(&wall_time.to_le_bytes());
    e.push(0x10); // field 2, varint
    varint(step, &mut e);
    match what {
        Payload::Version(v) => field_bytes(3, v.as_bytes(), &mut e),
        Payload::Scalar(tag, value) => {
            let mut v = Vec::with_capacity(tag.len() + 8);
            field_bytes(1, tag.as_bytes(), &mut v);
            v.push(0x15); // field 2, fixed32
            v.extend_from_slice(&value.to_le_bytes());
            let mut summary = Vec::with_capacity(v.len() + 4);
            field_bytes(1, &v, &mut summary);
            field_bytes(5, &summary, &mut e);
        }
    }
    e
}

enum Payload<'a> {
    Version(&'a str),
    Scalar(&'a str, f32),
}

fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut r = Vec::with_capacity(data.len() + 16);
    r.extend_from_slice(&len);
    r.extend_from_slice(&masked(crc32c(&len)).to_le_bytes());
    r.extend_from_slice(data);
    r.extend_from_slice(&masked(crc32c(data)).to_le_bytes());
    r
}

fn now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Appends scalar events to a run's event file.
#[derive(Debug)]
pub struct EventWriter {
    path: PathBuf,
    w: BufWriter<File>,
}

impl EventWriter {
    /// Opens `run_dir/`[`EVENTS_PATH`] for appending, writing the version event first if the
    /// file is new.
    pub fn open(run_dir: &Path) -> Result<Self> {
        let path = run_dir.join(EVENTS_PATH);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let fresh = std::fs::metadata(&path).map_or(true, |m| m.len() == 0);
        let f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        let mut w = EventWriter {
            path,
            w: BufWriter::new(f),
        };
        if fresh {
            w.write(&record(&event(
                now_s(),
                0,
                Payload::Version("brain.Event:2"),
            )))?;
        }
        Ok(w)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.w
            .write_all(bytes)
            .map_err(|e| Error::io(&self.path, e))
    }

    /// Appends `tag = value` at `step` (TensorBoard stores scalars as `f32`).
    pub fn scalar(&mut self, tag: &str, value: f64, step: u64) -> Result<()> {
        self.write(&record(&event(
            now_s(),
            step,
            Payload::Scalar(tag, value as f32),
        )))
    }

    /// Hands what is written to the operating system, so TensorBoard sees it now.
    pub fn flush(&mut self) -> Result<()> {
        self.w.flush().map_err(|e| Error::io(&self.path, e))
    }

    /// Flushes and syncs to disk (before a checkpoint records the file's length).
    pub fn sync(&mut self) -> Result<()> {
        self.flush()?;
        self.w
            .get_ref()
            .sync_data()
            .map_err(|e| Error::io(&self.path, e))
    }
}

fn read_varint(b: &[u8], i: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*i)?;
        *i += 1;
        v |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

/// The fields of a protobuf message: `(field, wire type, bytes of the value)`; `None` if
/// malformed. Varints come back as their 8 little-endian bytes.
fn fields(b: &[u8]) -> Option<Vec<(u64, u64, Vec<u8>)>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let key = read_varint(b, &mut i)?;
        let (field, wire) = (key >> 3, key & 7);
        let value = match wire {
            0 => read_varint(b, &mut i)?.to_le_bytes().to_vec(),
            1 | 5 => {
                let n = if wire == 1 { 8 } else { 4 };
                let v = b.get(i..i + n)?.to_vec();
                i += n;
                v
            }
            2 => {
                let n = usize::try_from(read_varint(b, &mut i)?).ok()?;
                let v = b.get(i..i.checked_add(n)?)?.to_vec();
                i += n;
                v
            }
            _ => return None,
        };
        out.push((field, wire, value));
    }
    Some(out)
}

/// Every scalar of an event file as `(step, tag, value)`, in order. A torn last record (a
/// run killed mid-write) is ignored; a bad checksum or a malformed event is an error naming
/// the file and the byte offset.
pub fn read_scalars(path: &Path) -> Result<Vec<(u64, String, f32)>> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |at: usize, what: &str| Error::Malformed {
        path: path.to_path_buf(),
        reason: format!("record at byte {at}: {what}"),
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i + 12 <= b.len() {
        let len_bytes = &b[i..i + 8];
        let crc = u32::from_le_bytes([b[i + 8], b[i + 9], b[i + 10], b[i + 11]]);
        if masked(crc32c(len_bytes)) != crc {
            return Err(bad(i, "length checksum"));
        }
        let n = u64::from_le_bytes(len_bytes.try_into().unwrap_or([0; 8]));
        let start = i + 12;
        let Some(end) = usize::try_from(n).ok().and_then(|n| start.checked_add(n)) else {
            return Err(bad(i, "length"));
        };
        if end + 4 > b.len() {
            break; // torn by a crash
        }
        let data = &b[start..end];
        let crc = u32::from_le_bytes([b[end], b[end + 1], b[end + 2], b[end + 3]]);
        if masked(crc32c(data)) != crc {
            return Err(bad(i, "data checksum"));
        }
        let ev = fields(data).ok_or_else(|| bad(i, "malformed event"))?;
        let step = ev.iter().find(|f| f.0 == 2 && f.1 == 0).map_or(0, |f| {
            u64::from_le_bytes(f.2[..8].try_into().unwrap_or([0; 8]))
        });
        for (_, _, summary) in ev.iter().filter(|f| f.0 == 5 && f.1 == 2) {
            let values = fields(summary).ok_or_else(|| bad(i, "malformed summary"))?;
            for (_, _, v) in values.iter().filter(|f| f.0 == 1 && f.1 == 2) {
                let v = fields(v).ok_or_else(|| bad(i, "malformed value"))?;
                let tag = v.iter().find(|f| f.0 == 1 && f.1 == 2);
                let x = v.iter().find(|f| f.0 == 2 && f.1 == 5);
                if let (Some(t), Some(x)) = (tag, x) {
                    let tag = String::from_utf8_lossy(&t.2).into_owned();
                    let x = f32::from_le_bytes(x.2[..4].try_into().unwrap_or([0; 4]));
                    out.push((step, tag, x));
                }
            }
        }
        i = end + 4;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // RFC 3720 (iSCSI) and every CRC catalogue: CRC-32C("123456789") = 0xE3069283.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
    }

    #[test]
    fn scalars_read_back_and_damage_is_caught() {
        let dir = std::env::temp_dir().join(format!("veer-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = EventWriter::open(&dir).unwrap();
        w.scalar("charts/episodic_return", -12.5, 200).unwrap();
        w.scalar("losses/qf1_loss", 0.25, 300).unwrap();
        w.flush().unwrap();
        drop(w);
        let mut w = EventWriter::open(&dir).unwrap(); // appends, no second version event
        w.scalar("eval/success_rate", 1.0, 5000).unwrap();
        drop(w);
        let path = dir.join(EVENTS_PATH);
        let got = read_scalars(&path).unwrap();
        assert_eq!(
            got,
            vec![
                (200, "charts/episodic_return".to_string(), -12.5),
                (300, "losses/qf1_loss".to_string(), 0.25),
                (5000, "eval/success_rate".to_string(), 1.0),
            ]
        );
        let mut b = std::fs::read(&path).unwrap();
        let n = b.len();
        b[n - 6] ^= 1;
        std::fs::write(&path, &b).unwrap();
        assert!(read_scalars(&path).is_err());
        std::fs::write(&path, &b[..n - 3]).unwrap(); // torn last record
        assert_eq!(read_scalars(&path).unwrap().len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
