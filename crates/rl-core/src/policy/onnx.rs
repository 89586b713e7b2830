//! The deterministic actor as an ONNX model, written and read without an ONNX library: a chain
//! of `Gemm` (`transB = 1`), `Relu` and a final `Tanh`, opset 13. Input `observation`
//! `[batch, obs_dim]` (f32), output `action` `[batch, act_dim]` in `[-1, 1]` (for SAC the mean
//! head only). The model's metadata holds the observation and action spaces (JSON under
//! `veer.observation_space` and `veer.action_space`) and whatever the caller adds (the
//! environment's layout, scaling and control period: see `veer export`).

use crate::{BoxSpace, Error, Result};

use super::{ActorHead, ActorPolicy, Layer};

/// The graph's input name.
pub const INPUT: &str = "observation";
/// The graph's output name.
pub const OUTPUT: &str = "action";
/// The opset the graph is written for.
pub const OPSET: i64 = 13;
const IR_VERSION: i64 = 8;
const FLOAT: i64 = 1;

/// Writes `policy` as an ONNX model with `metadata` (key, value) added to its own.
pub fn export(policy: &ActorPolicy, metadata: &[(String, String)]) -> Vec<u8> {
    let act_dim = policy.act_dim();
    let n = policy.layers().len();
    let mut graph = Vec::new();
    let mut x = INPUT.to_string();
    for (i, l) in policy.layers().iter().enumerate() {
        let last = i + 1 == n;
        // The last layer's action rows only (SAC's log-std head is left out).
        let rows = if last { act_dim } else { l.out_dim };
        let (w, b) = (format!("layer{i}.weight"), format!("layer{i}.bias"));
        message(
            &mut graph,
            5,
            &tensor(&w, &[rows, l.in_dim], &l.weight[..rows * l.in_dim]),
        );
        message(&mut graph, 5, &tensor(&b, &[rows], &l.bias[..rows]));
        let y = format!("layer{i}.out");
        let mut attr = Vec::new();
        string(&mut attr, 1, "transB");
        varint_field(&mut attr, 3, 1);
        varint_field(&mut attr, 20, 2);
        message(&mut graph, 1, &node("Gemm", &[&x, &w, &b], &y, &[attr]));
        let (op, z) = if last {
            ("Tanh", OUTPUT.to_string())
        } else {
            ("Relu", format!("layer{i}.relu"))
        };
        message(&mut graph, 1, &node(op, &[&y], &z, &[]));
        x = z;
    }
    string(&mut graph, 2, "veer_actor");
    message(&mut graph, 11, &value_info(INPUT, policy.obs_dim()));
    message(&mut graph, 12, &value_info(OUTPUT, act_dim));

    let mut model = Vec::new();
    varint_field(&mut model, 1, IR_VERSION as u64);
    string(&mut model, 2, "veer");
    string(&mut model, 3, env!("CARGO_PKG_VERSION"));
    message(&mut model, 7, &graph);
    let mut opset = Vec::new();
    string(&mut opset, 1, "");
    varint_field(&mut opset, 2, OPSET as u64);
    message(&mut model, 8, &opset);
    let json = |s: &BoxSpace| serde_json::to_string(s).unwrap_or_default();
    let own = [
        ("veer.algo".to_string(), policy.algo().to_string()),
        (
            "veer.observation_space".into(),
            json(policy.observation_space()),
        ),
        ("veer.action_space".into(), json(policy.action_space())),
    ];
    for (k, v) in own.iter().chain(metadata) {
        let mut entry = Vec::new();
        string(&mut entry, 1, k);
        string(&mut entry, 2, v);
        message(&mut model, 14, &entry);
    }
    model
}

/// An exported model read back: the policy and the model's metadata, in file order.
#[derive(Debug, Clone)]
pub struct Exported {
    /// The actor (its head is the action: the export keeps SAC's mean rows only).
    pub policy: ActorPolicy,
    /// Every metadata entry, `veer.*` included.
    pub metadata: Vec<(String, String)>,
}

impl Exported {
    /// The value of a metadata key.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// Reads a model that [`export`] wrote. Another graph (other operators, another order) is
/// refused with what differs.
pub fn read(bytes: &[u8]) -> Result<Exported> {
    let bad = |reason: String| Error::InvalidConfig {
        field: "onnx",
        reason,
    };
    let model = fields(bytes).map_err(&bad)?;
    let graph = model
        .iter()
        .find_map(|f| f.bytes(7))
        .ok_or_else(|| bad("no graph".into()))?;
    let graph = fields(graph).map_err(&bad)?;
    let mut metadata = Vec::new();
    for entry in model.iter().filter_map(|f| f.bytes(14)) {
        let e = fields(entry).map_err(&bad)?;
        let text = |n| e.iter().find_map(|f| f.text(n)).unwrap_or_default();
        metadata.push((text(1), text(2)));
    }
    let mut tensors = std::collections::HashMap::new();
    for t in graph.iter().filter_map(|f| f.bytes(5)) {
        let t = fields(t).map_err(&bad)?;
        let name = t.iter().find_map(|f| f.text(8)).unwrap_or_default();
        let dims: Vec<usize> = t
            .iter()
            .filter_map(|f| f.varint(1))
            .map(|d| d as usize)
            .collect();
        if t.iter().find_map(|f| f.varint(2)) != Some(FLOAT as u64) {
            return Err(bad(format!("initializer {name} is not f32")));
        }
        let raw = t
            .iter()
            .find_map(|f| f.bytes(9))
            .ok_or_else(|| bad(format!("initializer {name} has no raw data")))?;
        let bytes_needed = dims
            .iter()
            .try_fold(1usize, |n, &d| n.checked_mul(d))
            .and_then(|n| n.checked_mul(4));
        if bytes_needed != Some(raw.len()) {
            return Err(bad(format!(
                "initializer {name}: {} bytes for {dims:?}",
                raw.len()
            )));
        }
        let values: Vec<f32> = raw
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        tensors.insert(name, (dims, values));
    }
    let nodes: Vec<_> = graph.iter().filter_map(|f| f.bytes(1)).collect();
    let mut layers = Vec::new();
    let mut x = INPUT.to_string();
    for (j, pair) in nodes.chunks(2).enumerate() {
        let gemm = fields(pair[0]).map_err(&bad)?;
        let op = |n: &[Field<'_>]| n.iter().find_map(|f| f.text(4)).unwrap_or_default();
        let inputs: Vec<String> = gemm.iter().filter_map(|f| f.text(1)).collect();
        if op(&gemm) != "Gemm" || inputs.len() != 3 || inputs[0] != x {
            return Err(bad(format!(
                "node {} is {} on {inputs:?}, not a Gemm on {x}: not a veer actor",
                2 * j,
                op(&gemm)
            )));
        }
        let out = |n: &[Field<'_>]| n.iter().find_map(|f| f.text(2)).unwrap_or_default();
        let (Some((wd, w)), Some((bd, b))) =
            (tensors.remove(&inputs[1]), tensors.remove(&inputs[2]))
        else {
            return Err(bad(format!(
                "Gemm {j} reads a weight or bias that is not an initializer"
            )));
        };
        let [out_dim, in_dim] = wd[..] else {
            return Err(bad(format!("weight {} has shape {wd:?}", inputs[1])));
        };
        if bd != [out_dim] {
            return Err(bad(format!("bias {} has shape {bd:?}", inputs[2])));
        }
        layers.push(Layer {
            weight: w,
            bias: b,
            in_dim,
            out_dim,
        });
        let Some(act) = pair.get(1) else {
            return Err(bad("the graph ends on a Gemm, not on Tanh".into()));
        };
        let act = fields(act).map_err(&bad)?;
        let act_inputs: Vec<String> = act.iter().filter_map(|f| f.text(1)).collect();
        let last = 2 * j + 2 == nodes.len();
        let want = if last { "Tanh" } else { "Relu" };
        if op(&act) != want || act_inputs != [out(&gemm)] {
            return Err(bad(format!(
                "node {} is {}, not {want}",
                2 * j + 1,
                op(&act)
            )));
        }
        x = out(&act);
    }
    if x != OUTPUT {
        return Err(bad(format!(
            "the graph's last value is {x:?}, not {OUTPUT}"
        )));
    }
    let space = |key: &str| -> Result<BoxSpace> {
        let v = metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
            .ok_or_else(|| bad(format!("no metadata {key}")))?;
        Ok(serde_json::from_str(v)?)
    };
    let algo = metadata
        .iter()
        .find(|(k, _)| k == "veer.algo")
        .map_or("unknown".to_string(), |(_, v)| v.clone());
    let policy = ActorPolicy::new(
        algo,
        ActorHead::Action,
        layers,
        space("veer.observation_space")?,
        space("veer.action_space")?,
    )?;
    Ok(Exported { policy, metadata })
}

// --- protobuf, the little of it ONNX needs ---

fn varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

fn varint_field(buf: &mut Vec<u8>, field: u32, v: u64) {
    varint(buf, u64::from(field) << 3);
    varint(buf, v);
}

fn message(buf: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    varint(buf, (u64::from(field) << 3) | 2);
    varint(buf, bytes.len() as u64);
    buf.extend_from_slice(bytes);
}

fn string(buf: &mut Vec<u8>, field: u32, s: &str) {
    message(buf, field, s.as_bytes());
}

fn tensor(name: &str, dims: &[usize], values: &[f32]) -> Vec<u8> {
    let mut t = Vec::new();
    for &d in dims {
        varint_field(&mut t, 1, d as u64);
    }
    varint_field(&mut t, 2, FLOAT as u64);
    string(&mut t, 8, name);
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    message(&mut t, 9, &raw);
    t
}

fn node(op: &str, inputs: &[&str], output: &str, attributes: &[Vec<u8>]) -> Vec<u8> {
    let mut n = Vec::new();
    for i in inputs {
        string(&mut n, 1, i);
    }
    string(&mut n, 2, output);
    string(&mut n, 3, output);
    string(&mut n, 4, op);
    for a in attributes {
        message(&mut n, 5, a);
    }
    n
}

/// A `[batch, width]` f32 value.
fn value_info(name: &str, width: usize) -> Vec<u8> {
    let mut shape = Vec::new();
    let mut batch = Vec::new();
    string(&mut batch, 2, "batch");
    message(&mut shape, 1, &batch);
    let mut dim = Vec::new();
    varint_field(&mut dim, 1, width as u64);
    message(&mut shape, 1, &dim);
    let mut tensor_type = Vec::new();
    varint_field(&mut tensor_type, 1, FLOAT as u64);
    message(&mut tensor_type, 2, &shape);
    let mut ty = Vec::new();
    message(&mut ty, 1, &tensor_type);
    let mut v = Vec::new();
    string(&mut v, 1, name);
    message(&mut v, 2, &ty);
    v
}

/// One field of a protobuf message.
enum Field<'a> {
    Varint(u32, u64),
    Bytes(u32, &'a [u8]),
    Fixed,
}

impl<'a> Field<'a> {
    fn bytes(&self, n: u32) -> Option<&'a [u8]> {
        match *self {
            Field::Bytes(f, b) if f == n => Some(b),
            _ => None,
        }
    }

    fn text(&self, n: u32) -> Option<String> {
        self.bytes(n)
            .map(|b| String::from_utf8_lossy(b).into_owned())
    }

    fn varint(&self, n: u32) -> Option<u64> {
        match *self {
            Field::Varint(f, v) if f == n => Some(v),
            _ => None,
        }
    }
}

fn read_varint(buf: &[u8], at: &mut usize) -> std::result::Result<u64, String> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *buf.get(*at).ok_or("truncated varint")?;
        *at += 1;
        v |= u64::from(b & 0x7f) << shift;
        if b < 0x80 {
            return Ok(v);
        }
    }
    Err("varint longer than 10 bytes".into())
}

fn fields(buf: &[u8]) -> std::result::Result<Vec<Field<'_>>, String> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < buf.len() {
        let key = read_varint(buf, &mut at)?;
        let field = u32::try_from(key >> 3).map_err(|_| "field number too large")?;
        let skip = |at: &mut usize, n: usize| -> std::result::Result<(), String> {
            *at = at
                .checked_add(n)
                .filter(|&e| e <= buf.len())
                .ok_or("truncated field")?;
            Ok(())
        };
        match key & 7 {
            0 => out.push(Field::Varint(field, read_varint(buf, &mut at)?)),
            1 => {
                skip(&mut at, 8)?;
                out.push(Field::Fixed);
            }
            2 => {
                let len = usize::try_from(read_varint(buf, &mut at)?).map_err(|_| "length")?;
                let start = at;
                skip(&mut at, len)?;
                out.push(Field::Bytes(field, &buf[start..at]));
            }
            5 => {
                skip(&mut at, 4)?;
                out.push(Field::Fixed);
            }
            w => return Err(format!("wire type {w} is not protobuf's")),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An initializer whose stated shape overflows, or does not match its bytes, is an error,
    /// not a panic or a misread.
    #[test]
    fn a_tensor_shape_that_does_not_fit_its_bytes_is_refused() {
        for dims in [vec![usize::MAX / 2, 4], vec![3, 3]] {
            let mut t = Vec::new();
            for &d in &dims {
                varint_field(&mut t, 1, d as u64);
            }
            varint_field(&mut t, 2, FLOAT as u64);
            string(&mut t, 8, "w");
            message(&mut t, 9, &[0u8; 16]);
            let mut graph = Vec::new();
            message(&mut graph, 5, &t);
            let mut model = Vec::new();
            message(&mut model, 7, &graph);
            let err = read(&model).unwrap_err().to_string();
            assert!(err.contains("initializer w"), "{err}");
        }
    }
}
