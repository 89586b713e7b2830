//! The replay buffer: flat `f32` arrays that grow to the configured capacity as they fill.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// A uniformly sampled minibatch, stored row-major (`batch x dim`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Observations, `batch x obs_dim`.
    pub obs: Vec<f32>,
    /// Actions (scaled to `[-1, 1]`), `batch x act_dim`.
    pub actions: Vec<f32>,
    /// Rewards, `batch`.
    pub rewards: Vec<f32>,
    /// Next observations, `batch x obs_dim` (the real last observation at a time limit, not the
    /// reset observation).
    pub next_obs: Vec<f32>,
    /// `1.0` when the transition terminated the episode, else `0.0` (truncation is `0.0`: the
    /// learner bootstraps through it).
    pub terminated: Vec<f32>,
    /// Number of transitions.
    pub len: usize,
    /// The first `demo_rows` rows are demonstrations (see [`ReplayBuffer::sample_mixed_into`]);
    /// 0 for a batch of the replay buffer alone.
    pub demo_rows: usize,
}

impl Batch {
    /// Empties the batch, keeping its allocations.
    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.next_obs.clear();
        self.terminated.clear();
        self.len = 0;
        self.demo_rows = 0;
    }
}

/// A ring buffer of transitions `(obs, action, reward, next_obs, terminated)` in flat `f32` arrays.
///
/// Memory grows with the number of stored transitions, up to `capacity`: a capacity of 1e7 does
/// not allocate 1e7 rows up front. Once full, the oldest transitions are overwritten. Only
/// `terminated` masks the bootstrap; truncated transitions are stored with `terminated = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    /// Next write position (== len until the buffer is full).
    pos: usize,
    len: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: String,
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    pos: usize,
    len: usize,
}

const MAGIC: &[u8; 8] = b"VEERRB01";

/// Growth step in rows when the arrays must grow (amortised; never beyond the capacity).
const MIN_GROW_ROWS: usize = 4096;

impl ReplayBuffer {
    /// An empty buffer for `capacity` transitions of the given dimensions.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(Error::InvalidConfig {
                field: "buffer_size",
                reason: "must be at least 1".into(),
            });
        }
        if obs_dim == 0 || act_dim == 0 {
            return Err(Error::InvalidConfig {
                field: "buffer dimensions",
                reason: format!("obs_dim {obs_dim} and act_dim {act_dim} must be positive"),
            });
        }
        Ok(Self {
            obs_dim,
            act_dim,
            capacity,
            pos: 0,
            len: 0,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
        })
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number of transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Rows currently allocated (at most `capacity`; grows as the buffer fills).
    pub fn allocated_rows(&self) -> usize {
        self.rewards.capacity()
    }

    fn check(what: &'static str, v: &[f32], expected: usize) -> Result<()> {
        if v.len() != expected {
            return Err(Error::DimensionMismatch {
                what,
                expected,
                got: v.len(),
            });
        }
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { what, index });
        }
        Ok(())
    }

    fn grow(&mut self) {
        let rows = self.rewards.len();
        if rows < self.rewards.capacity() {
            return;
        }
        let add = rows.max(MIN_GROW_ROWS).min(self.capacity - rows);
        self.obs.reserve_exact(add * self.obs_dim);
        self.next_obs.reserve_exact(add * self.obs_dim);
        self.actions.reserve_exact(add * self.act_dim);
        self.rewards.reserve_exact(add);
        self.terminated.reserve_exact(add);
    }

    /// Adds one transition. `action` is the policy's action scaled to `[-1, 1]`. Errors on a
    /// wrong length or a non-finite value (nothing is stored then).
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<()> {
        Self::check("obs", obs, self.obs_dim)?;
        Self::check("action", action, self.act_dim)?;
        Self::check("next_obs", next_obs, self.obs_dim)?;
        if !reward.is_finite() {
            return Err(Error::NonFinite {
                what: "reward",
                index: 0,
            });
        }
        let t = if terminated { 1.0 } else { 0.0 };
        if self.len < self.capacity {
            self.grow();
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.terminated.push(t);
            self.len += 1;
        } else {
            let (o, a, i) = (self.obs_dim, self.act_dim, self.pos);
            self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
            self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
            self.actions[i * a..(i + 1) * a].copy_from_slice(action);
            self.rewards[i] = reward;
            self.terminated[i] = t;
        }
        self.pos = (self.pos + 1) % self.capacity;
        Ok(())
    }

    /// Samples `batch_size` transitions uniformly with replacement into `out` (reusing its
    /// allocations).
    pub fn sample_into(
        &self,
        batch_size: usize,
        rng: &mut impl Rng,
        out: &mut Batch,
    ) -> Result<()> {
        if self.len == 0 || batch_size == 0 {
            return Err(Error::BufferTooSmall {
                len: self.len,
                needed: batch_size.max(1),
            });
        }
        out.clear();
        for _ in 0..batch_size {
            self.push_row_into(rng.random_range(0..self.len), out);
        }
        Ok(())
    }

    /// Appends row `i` to `out`.
    fn push_row_into(&self, i: usize, out: &mut Batch) {
        let (o, a) = (self.obs_dim, self.act_dim);
        out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
        out.next_obs
            .extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
        out.actions
            .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
        out.rewards.push(self.rewards[i]);
        out.terminated.push(self.terminated[i]);
        out.len += 1;
    }

    /// Samples `batch_size` transitions with replacement from this buffer and the
    /// demonstrations `demos` (same dimensions) into `out`, demonstration rows first
    /// (`out.demo_rows` of them). With `demo_share = Some(s)`, `round(s * batch_size)` rows come
    /// from `demos` (DDPGfD's fixed share); with `None`, every row is drawn uniformly from both
    /// buffers together, as if the demonstrations were in this one. Either buffer may be empty
    /// as long as the rows asked of it can be drawn.
    pub fn sample_mixed_into(
        &self,
        demos: &ReplayBuffer,
        demo_share: Option<f64>,
        batch_size: usize,
        rng: &mut impl Rng,
        out: &mut Batch,
    ) -> Result<()> {
        if demos.obs_dim != self.obs_dim || demos.act_dim != self.act_dim {
            return Err(Error::DimensionMismatch {
                what: "demonstrations vs replay buffer",
                expected: self.obs_dim + self.act_dim,
                got: demos.obs_dim + demos.act_dim,
            });
        }
        let total = self.len + demos.len;
        if total == 0 || batch_size == 0 {
            return Err(Error::BufferTooSmall {
                len: total,
                needed: batch_size.max(1),
            });
        }
        out.clear();
        match demo_share {
            Some(share) => {
                let k =
                    ((share.clamp(0.0, 1.0) * batch_size as f64).round() as usize).min(batch_size);
                let k = if self.len == 0 { batch_size } else { k };
                let k = if demos.len == 0 { 0 } else { k };
                for _ in 0..k {
                    demos.push_row_into(rng.random_range(0..demos.len), out);
                }
                for _ in k..batch_size {
                    self.push_row_into(rng.random_range(0..self.len), out);
                }
                out.demo_rows = k;
            }
            None => {
                let picks: Vec<usize> = (0..batch_size)
                    .map(|_| rng.random_range(0..total))
                    .collect();
                for &i in picks.iter().filter(|&&i| i < demos.len) {
                    demos.push_row_into(i, out);
                }
                out.demo_rows = out.len;
                for &i in picks.iter().filter(|&&i| i >= demos.len) {
                    self.push_row_into(i - demos.len, out);
                }
            }
        }
        Ok(())
    }

    /// Samples `batch_size` transitions uniformly with replacement.
    pub fn sample(&self, batch_size: usize, rng: &mut impl Rng) -> Result<Batch> {
        let mut b = Batch::default();
        self.sample_into(batch_size, rng, &mut b)?;
        Ok(b)
    }

    /// Writes the buffer to `path` atomically (a temporary file, then a rename). Format: 8 magic
    /// bytes, a little-endian u64 header length, a JSON header, then the arrays as little-endian
    /// f32 (obs, actions, rewards, next_obs, terminated).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        crate::checkpoint::write_atomic(path, |w| self.write_to(w))
    }

    fn write_to(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let header = Header {
            format: "veer replay buffer v1".into(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            capacity: self.capacity,
            pos: self.pos,
            len: self.len,
        };
        let h = serde_json::to_vec(&header).map_err(std::io::Error::other)?;
        let mut w = BufWriter::with_capacity(1 << 20, w);
        w.write_all(MAGIC)?;
        w.write_all(&(h.len() as u64).to_le_bytes())?;
        w.write_all(&h)?;
        for arr in [
            &self.obs,
            &self.actions,
            &self.rewards,
            &self.next_obs,
            &self.terminated,
        ] {
            for chunk in arr.chunks(1 << 16) {
                let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
                w.write_all(&bytes)?;
            }
        }
        w.flush()
    }

    /// Reads a buffer written by [`ReplayBuffer::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bad = |reason: String| Error::BadCheckpoint {
            path: path.to_path_buf(),
            reason,
        };
        let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut r = BufReader::with_capacity(1 << 20, f);
        let mut magic = [0u8; 8];
        r.read_exact(&mut magic).map_err(|e| Error::io(path, e))?;
        if &magic != MAGIC {
            return Err(bad("not a veer replay buffer (bad magic)".into()));
        }
        let mut n = [0u8; 8];
        r.read_exact(&mut n).map_err(|e| Error::io(path, e))?;
        let n = u64::from_le_bytes(n) as usize;
        if n > 1 << 20 {
            return Err(bad(format!("header of {n} bytes")));
        }
        let mut h = vec![0u8; n];
        r.read_exact(&mut h).map_err(|e| Error::io(path, e))?;
        let h: Header = serde_json::from_slice(&h).map_err(|e| bad(format!("header: {e}")))?;
        if h.len > h.capacity
            || h.pos >= h.capacity.max(1)
            || (h.len < h.capacity && h.pos != h.len)
        {
            return Err(bad(format!(
                "inconsistent header: len {} pos {} capacity {}",
                h.len, h.pos, h.capacity
            )));
        }
        // The header's sizes must account for the file exactly before anything is allocated.
        let row = h
            .obs_dim
            .checked_mul(2)
            .and_then(|x| x.checked_add(h.act_dim)?.checked_add(2));
        let expected = row
            .and_then(|r| r.checked_mul(h.len)?.checked_mul(4))
            .and_then(|b| b.checked_add(16 + n));
        let actual = std::fs::metadata(path)
            .map_err(|e| Error::io(path, e))?
            .len();
        if expected.map(|e| e as u64) != Some(actual) {
            return Err(bad(format!(
                "{actual} bytes, but the header (len {}, obs_dim {}, act_dim {}) needs {}",
                h.len,
                h.obs_dim,
                h.act_dim,
                expected.map_or("more than memory holds".to_string(), |e| e.to_string())
            )));
        }
        let mut buf = Self::new(h.obs_dim, h.act_dim, h.capacity)?;
        let mut read = |count: usize| -> Result<Vec<f32>> {
            let mut out = Vec::with_capacity(count);
            let mut bytes = vec![0u8; 4 << 16];
            let mut left = count;
            while left > 0 {
                let k = left.min(1 << 16);
                r.read_exact(&mut bytes[..4 * k])
                    .map_err(|e| Error::io(path, e))?;
                out.extend(
                    bytes[..4 * k]
                        .chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
                );
                left -= k;
            }
            Ok(out)
        };
        buf.obs = read(h.len * h.obs_dim)?;
        buf.actions = read(h.len * h.act_dim)?;
        buf.rewards = read(h.len)?;
        buf.next_obs = read(h.len * h.obs_dim)?;
        buf.terminated = read(h.len)?;
        for (what, v) in [
            ("observation", &buf.obs),
            ("action", &buf.actions),
            ("reward", &buf.rewards),
            ("next observation", &buf.next_obs),
            ("terminated flag", &buf.terminated),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(bad(format!("{what} value {i} is not finite")));
            }
        }
        buf.len = h.len;
        buf.pos = h.pos;
        Ok(buf)
    }
}
