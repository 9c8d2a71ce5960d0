//! A direct TCN forward pass for the shapes this crate ships (kernel 2, 16 to 64 channels),
//! where tract spends as long on im2col and per-op overhead as on arithmetic.
//!
//! Each convolution is computed in place of an im2col + GEMM: for a register tile of a few time
//! steps by one or two [`LANES`]-wide groups of output channels, the accumulators stay in
//! registers while the inputs of both taps (`t` and `t - dilation`) are broadcast against packed
//! weight rows. Activations are `[time][channel]` with [`LANES`]-padded rows and zero rows in
//! front, so the causal history before the first step needs no branch. The same code is
//! compiled three times (AVX-512, AVX2 + FMA, portable), with a tile shape for each register
//! file, and the widest the CPU supports is picked once at construction. All three compute every
//! output by the same chain of fused multiply-adds, so they give bit-identical results: a job
//! taken over by a replica on another CPU, or a sweep whose chunks ran on several machines,
//! gives the numbers one machine would. Checked against [`super::TcnWeights::forward`] and
//! across kernels in tests, and against tract on every load.

use super::TcnWeights;
use crate::energy::{EnergyError, FeatureRow, FeatureSequence, PowerStream, StreamPart};
use std::ops::Range;

/// Output channels per register tile (one AVX-512 register of f32).
pub const LANES: usize = 16;
/// Most time steps in one register tile; activations are padded to a multiple of it.
pub const MAX_TILE_STEPS: usize = 8;

/// Time steps [`NativeTcn::forward`] takes through every layer at once (25.6 s of flight): the
/// b-TCN's activations of a block, some 1 MB, stay in cache however long the flight.
pub const BLOCK_STEPS: usize = 256;

/// The instruction set a [`NativeTcn`] runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Avx512,
    Avx2Fma,
    Portable,
}

impl Isa {
    /// The widest instruction set this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                return Isa::Avx2Fma;
            }
        }
        Isa::Portable
    }

    /// Whether this CPU can run `self`.
    pub fn is_supported(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2Fma => "avx2-fma",
            Isa::Portable => "portable",
        }
    }
}

/// A convolution's weights packed as `[tap][input][output padded to LANES]`, tap 0 the oldest.
#[derive(Debug, Clone)]
struct PackedConv {
    inputs: usize,
    taps: usize,
    dilation: usize,
    w: Vec<f32>,
    /// Bias, padded to the row width.
    b: Vec<f32>,
    relu: bool,
}

impl PackedConv {
    fn new(c: &super::ConvWeights, dilation: usize, relu: bool) -> Self {
        let stride = row_width(c.outputs);
        let mut w = vec![0.0; c.taps * c.inputs * stride];
        for o in 0..c.outputs {
            for i in 0..c.inputs {
                for k in 0..c.taps {
                    w[(k * c.inputs + i) * stride + o] = c.w[(o * c.inputs + i) * c.taps + k];
                }
            }
        }
        let mut b = c.b.clone();
        b.resize(stride, 0.0);
        Self {
            inputs: c.inputs,
            taps: c.taps,
            dilation,
            w,
            b,
            relu,
        }
    }

    /// Steps back the oldest tap reads.
    fn reach(&self) -> usize {
        (self.taps - 1) * self.dilation
    }
}

/// Row width of an activation with `channels` channels.
fn row_width(channels: usize) -> usize {
    channels.next_multiple_of(LANES)
}

/// `[time][channel]` activations with `history` zero rows in front.
struct Activations {
    data: Vec<f32>,
    width: usize,
}

impl Activations {
    fn row(&self, r: usize) -> &[f32] {
        &self.data[r * self.width..(r + 1) * self.width]
    }
}

#[derive(Debug, Clone)]
struct Block {
    conv1: PackedConv,
    conv2: PackedConv,
    shortcut: Option<PackedConv>,
}

/// The network packed for [`NativeTcn::forward`].
#[derive(Debug, Clone)]
pub struct NativeTcn {
    blocks: Vec<Block>,
    /// Embedding to hidden layer, as a one-tap convolution whose bias is set per sequence.
    dense: PackedConv,
    dense_static: Vec<f32>,
    out_w: Vec<f32>,
    weights: TcnWeights,
    /// Zero rows in front of every activation: the longest reach of any convolution.
    history: usize,
    isa: Isa,
}

impl NativeTcn {
    /// Packs `w` for the widest instruction set of this CPU.
    pub fn new(w: &TcnWeights) -> Self {
        Self::with_isa(w, Isa::detect())
    }

    /// Packs `w` for `isa`; falls back to portable code where the CPU lacks it.
    pub fn with_isa(w: &TcnWeights, isa: Isa) -> Self {
        let isa = if isa.is_supported() {
            isa
        } else {
            Isa::Portable
        };
        let blocks: Vec<Block> = w
            .blocks
            .iter()
            .map(|b| Block {
                conv1: PackedConv::new(&b.conv1, b.dilation, true),
                conv2: PackedConv::new(&b.conv2, b.dilation, true),
                shortcut: b.shortcut.as_ref().map(|c| PackedConv::new(c, 1, false)),
            })
            .collect();
        let hidden = w.hidden();
        let dense = PackedConv::new(
            &super::ConvWeights {
                outputs: hidden,
                inputs: w.channels(),
                taps: 1,
                // ConvWeights order is [output][input][tap]; the dense matrix is [input][output].
                w: (0..hidden * w.channels())
                    .map(|k| w.dense_embedding[(k % w.channels()) * hidden + k / w.channels()])
                    .collect(),
                b: vec![0.0; hidden],
            },
            1,
            true,
        );
        let history = blocks
            .iter()
            .flat_map(|b| [b.conv1.reach(), b.conv2.reach()])
            .max()
            .unwrap_or(0);
        Self {
            blocks,
            dense,
            dense_static: w.dense_static.clone(),
            out_w: w.out_w.clone(),
            weights: w.clone(),
            history,
            isa,
        }
    }

    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Power, W, at every step of `seq`: in time blocks of [`BLOCK_STEPS`].
    pub fn forward(&self, seq: &FeatureSequence) -> Vec<f32> {
        self.forward_in_blocks(seq, BLOCK_STEPS)
    }

    /// [`Self::forward`] in time blocks of `block_steps` (a multiple of [`MAX_TILE_STEPS`]):
    /// each block goes through every layer before the next starts, every layer's input keeping
    /// the last `history` rows of the block before (the causal convolutions reach no further
    /// back). Each output is the same chain of operations on the same inputs whatever the
    /// block size, so the bits are the same; the activations held are the block's, so they stay
    /// in cache on a long flight instead of growing with it.
    pub fn forward_in_blocks(&self, seq: &FeatureSequence, block_steps: usize) -> Vec<f32> {
        let rows = seq.rows.len();
        let mut stream = self.stream_in_blocks(
            block_steps
                .min(rows.next_multiple_of(MAX_TILE_STEPS))
                .max(MAX_TILE_STEPS),
        );
        stream.start(seq.density_kgpm3);
        let part = StreamPart {
            rows: 0..rows,
            payload_kg: seq.payload_kg,
        };
        stream
            .take(&seq.rows, std::slice::from_ref(&part))
            .swap_remove(0)
    }

    /// A stream in time blocks of [`BLOCK_STEPS`].
    pub fn stream(&self) -> NativeStream<'_> {
        self.stream_in_blocks(BLOCK_STEPS)
    }

    /// A stream in time blocks of `block_steps` (a multiple of [`MAX_TILE_STEPS`]).
    fn stream_in_blocks(&self, block_steps: usize) -> NativeStream<'_> {
        assert!(block_steps > 0 && block_steps.is_multiple_of(MAX_TILE_STEPS));
        let rows = self.history + block_steps;
        let new = |channels: usize| Activations {
            data: vec![0.0; rows * row_width(channels)],
            width: row_width(channels),
        };
        let c = self.weights.channels();
        NativeStream {
            net: self,
            block_steps,
            density_kgpm3: 0.0,
            inputs: std::iter::once(new(5))
                .chain(self.blocks.iter().skip(1).map(|_| new(c)))
                .collect(),
            mids: self.blocks.iter().map(|_| new(c)).collect(),
            h2: new(c),
            short: new(c),
            skip: new(c),
            hid: new(self.weights.hidden()),
            blocks_done: 0,
            ended: false,
        }
    }

    /// The hidden layer's bias: the static features' share, constant over a sequence.
    fn hidden_bias(&self, density_kgpm3: f32, payload_kg: f32) -> Vec<f32> {
        let st = self.weights.norm.static_features(density_kgpm3, payload_kg);
        let hidden = self.weights.hidden();
        let mut bias = self.dense.b.clone();
        for (j, b) in bias.iter_mut().enumerate().take(hidden) {
            *b = self.weights.dense_bias[j]
                + st[0] * self.dense_static[j]
                + st[1] * self.dense_static[hidden + j];
        }
        bias
    }

    /// `out = c(x)` over the first `t_len` steps, with `bias` in place of the packed one.
    fn conv(
        &self,
        c: &PackedConv,
        bias: &[f32],
        x: &Activations,
        out: &mut Activations,
        t_len: usize,
    ) {
        assert!(c.reach() <= self.history && x.width >= c.inputs && bias.len() == out.width);
        let h = self.history;
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `with_isa` keeps Avx512 only where the CPU reports avx512f.
            Isa::Avx512 => unsafe { conv_avx512(c, bias, x, out, h, t_len) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `with_isa` keeps Avx2Fma only where the CPU reports avx2 and fma.
            Isa::Avx2Fma => unsafe { conv_avx2(c, bias, x, out, h, t_len) },
            _ => conv_tiles(c, bias, x, out, h, t_len),
        }
    }
}

/// A [`NativeTcn`] taking sequences a block at a time: each TCN block's input (the features
/// for the first) and its first convolution's output keep the last `history` rows of the block
/// before, the most any dilated convolution reads back, so memory is one block's whatever the
/// sequence's length. Buffers are reused from one sequence to the next.
pub struct NativeStream<'a> {
    net: &'a NativeTcn,
    block_steps: usize,
    density_kgpm3: f32,
    inputs: Vec<Activations>,
    mids: Vec<Activations>,
    h2: Activations,
    short: Activations,
    skip: Activations,
    hid: Activations,
    /// Blocks of this sequence taken so far.
    blocks_done: usize,
    /// Whether the last block was short (the sequence's end: nothing may follow).
    ended: bool,
}

impl NativeStream<'_> {
    /// [`PowerStream::advance`], infallible.
    fn take(&mut self, rows: &[FeatureRow], parts: &[StreamPart]) -> Vec<Vec<f32>> {
        let mut out: Vec<Vec<f32>> = parts
            .iter()
            .map(|p| Vec::with_capacity(p.rows.len()))
            .collect();
        for (k, block) in rows.chunks(self.block_steps).enumerate() {
            self.convolve(block);
            let at = k * self.block_steps;
            for (part, o) in parts.iter().zip(&mut out) {
                let (lo, hi) = (part.rows.start.max(at), part.rows.end.min(at + block.len()));
                if lo < hi {
                    self.head(part.payload_kg, lo - at..hi - at, o);
                }
            }
        }
        out
    }

    /// Takes `block` (at most a block of rows) through the convolutions; the skip sum of its
    /// rows is left in `skip`.
    fn convolve(&mut self, block: &[FeatureRow]) {
        assert!(!self.ended, "a short block ends the sequence");
        let net = self.net;
        let (history, len) = (net.history, block.len());
        if self.blocks_done > 0 {
            for a in self.inputs.iter_mut().chain(self.mids.iter_mut()) {
                let w = a.width;
                a.data
                    .copy_within(self.block_steps * w..(self.block_steps + history) * w, 0);
            }
        }
        self.blocks_done += 1;
        self.ended = len < self.block_steps;
        let norm = &net.weights.norm;
        let x = &mut self.inputs[0];
        for (t, r) in block.iter().enumerate() {
            let at = (history + t) * x.width;
            x.data[at..at + 5].copy_from_slice(&norm.time_varying(r));
        }
        let live = |w: usize| history * w..(history + len) * w;
        self.skip.data[live(self.skip.width)].fill(0.0);
        for (i, b) in net.blocks.iter().enumerate() {
            let (done, later) = self.inputs.split_at_mut(i + 1);
            let input = &done[i];
            net.conv(&b.conv1, &b.conv1.b, input, &mut self.mids[i], len);
            net.conv(&b.conv2, &b.conv2.b, &self.mids[i], &mut self.h2, len);
            let short = match &b.shortcut {
                Some(sc) => {
                    net.conv(sc, &sc.b, input, &mut self.short, len);
                    &self.short
                }
                None => input,
            };
            let live = live(self.h2.width);
            for (s, &h) in self.skip.data[live.clone()]
                .iter_mut()
                .zip(&self.h2.data[live.clone()])
            {
                *s += h;
            }
            // The block's output, relu(h2 + shortcut), is the next block's input; the last
            // block's goes nowhere (the head reads the skip sum).
            if let Some(next) = later.first_mut() {
                for ((n, &h), &r) in next.data[live.clone()]
                    .iter_mut()
                    .zip(&self.h2.data[live.clone()])
                    .zip(&short.data[live])
                {
                    *n = (h + r).max(0.0);
                }
            }
        }
    }

    /// Power at `rows` of the block last convolved for `payload_kg`, appended to `out`, W.
    fn head(&mut self, payload_kg: f32, rows: Range<usize>, out: &mut Vec<f32>) {
        let net = self.net;
        let bias = net.hidden_bias(self.density_kgpm3, payload_kg);
        net.conv(&net.dense, &bias, &self.skip, &mut self.hid, rows.end);
        let norm = &net.weights.norm;
        out.extend(rows.map(|t| {
            let h = &self.hid.row(net.history + t)[..net.out_w.len()];
            let y = h.iter().zip(&net.out_w).map(|(a, b)| a * b).sum::<f32>() + net.weights.out_b;
            y * norm.power_std_w + norm.power_mean_w
        }));
    }
}

impl PowerStream for NativeStream<'_> {
    fn start(&mut self, density_kgpm3: f32) {
        self.density_kgpm3 = density_kgpm3;
        self.blocks_done = 0;
        self.ended = false;
        // The rows before the sequence read as zeros (causal padding).
        let history = self.net.history;
        for a in self.inputs.iter_mut().chain(self.mids.iter_mut()) {
            a.data[..history * a.width].fill(0.0);
        }
    }

    fn advance(
        &mut self,
        rows: &[FeatureRow],
        parts: &[StreamPart],
    ) -> Result<Vec<Vec<f32>>, EnergyError> {
        Ok(self.take(rows, parts))
    }

    fn block_rows(&self) -> usize {
        self.block_steps
    }
}

/// AVX-512 in explicit intrinsics: the tiles below hold 8 zmm accumulators, which LLVM's
/// vectoriser does not keep in registers when written as arrays.
///
/// SAFETY: the CPU must have avx512f.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn conv_avx512(
    c: &PackedConv,
    b: &[f32],
    x: &Activations,
    out: &mut Activations,
    h: usize,
    t: usize,
) {
    // Rows of two or more registers: 4 steps by 2 registers; else 8 steps by 1. Either way
    // every broadcast input and every weight load feeds several independent FMAs.
    // SAFETY: avx512f, as this function requires.
    unsafe {
        if out.width.is_multiple_of(2 * LANES) {
            avx512::conv_tiles::<4, 2>(c, b, x, out, h, t)
        } else {
            avx512::conv_tiles::<8, 1>(c, b, x, out, h, t)
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn conv_avx2(
    c: &PackedConv,
    b: &[f32],
    x: &Activations,
    out: &mut Activations,
    h: usize,
    t: usize,
) {
    conv_tiles(c, b, x, out, h, t)
}

/// `relu(v)` as `v > 0 ? v : +0`, the same bits as `_mm512_max_ps(v, 0)` for every input
/// (NaN and -0 included), which `f32::max` does not promise.
#[inline(always)]
fn relu(v: f32) -> f32 {
    if v > 0.0 { v } else { 0.0 }
}

/// `out[t] = act(b + sum_k W_k x[t - (taps - 1 - k) d])` for `t < t_len`, in register tiles of
/// [`PORTABLE_TILE_STEPS`] time steps by [`LANES`] output channels.
///
/// Every output is the same chain of fused multiply-adds in every kernel, whatever its tile
/// shape: bias first, then tap by tap (oldest first) and input by input, each
/// `acc = fma(x, w, acc)` rounded once. That is why all kernels give bit-identical results;
/// without hardware FMA (only x86-64 CPUs older than AVX2) `f32::mul_add` is the C library's
/// exact software `fmaf`: slower, the same numbers.
#[inline(always)]
fn conv_tiles(
    c: &PackedConv,
    bias: &[f32],
    x: &Activations,
    out: &mut Activations,
    history: usize,
    t_len: usize,
) {
    const STEPS: usize = PORTABLE_TILE_STEPS;
    let width = out.width;
    for t0 in (0..t_len).step_by(STEPS) {
        for lane0 in (0..width).step_by(LANES) {
            let bias: &[f32; LANES] = bias[lane0..lane0 + LANES].try_into().expect("tile");
            let mut acc = [*bias; STEPS];
            for k in 0..c.taps {
                let back = (c.taps - 1 - k) * c.dilation;
                let xs: [&[f32]; STEPS] =
                    std::array::from_fn(|r| &x.row(history + t0 + r - back)[..c.inputs]);
                let wk = &c.w[k * c.inputs * width..(k + 1) * c.inputs * width];
                for (i, wrow) in wk.chunks_exact(width).enumerate() {
                    let w: &[f32; LANES] = wrow[lane0..lane0 + LANES].try_into().expect("tile");
                    for (a, xr) in acc.iter_mut().zip(&xs) {
                        let v = xr[i];
                        for (al, &wl) in a.iter_mut().zip(w) {
                            *al = v.mul_add(wl, *al);
                        }
                    }
                }
            }
            for (r, a) in acc.iter().enumerate() {
                let at = (history + t0 + r) * width + lane0;
                let dst = &mut out.data[at..at + LANES];
                if c.relu {
                    for (d, &v) in dst.iter_mut().zip(a) {
                        *d = relu(v);
                    }
                } else {
                    dst.copy_from_slice(a);
                }
            }
        }
    }
    clear_spill_over(out, history, t_len);
}

/// Time steps per register tile of the portable and AVX2 kernels.
const PORTABLE_TILE_STEPS: usize = 4;

/// Zeroes the rows past the sequence end that the last tile wrote: they cannot reach valid
/// outputs (causality), and zeroing keeps the buffers' contents defined.
fn clear_spill_over(out: &mut Activations, history: usize, t_len: usize) {
    let end = (history + t_len) * out.width;
    out.data[end..].fill(0.0);
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{Activations, LANES, MAX_TILE_STEPS, PackedConv, clear_spill_over};
    use std::arch::x86_64::*;

    /// [`super::conv_tiles`] in tiles of `STEPS` time steps by `GROUPS` zmm registers of
    /// output channels, with the same chain of fused multiply-adds per output.
    ///
    /// SAFETY: the CPU must have avx512f. Every pointer below stays inside its buffer by the
    /// asserts at the top: rows are padded to [`MAX_TILE_STEPS`], a multiple of `STEPS`, and a
    /// tile's channels `lane0 .. lane0 + GROUPS x LANES` lie inside the row width.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn conv_tiles<const STEPS: usize, const GROUPS: usize>(
        c: &PackedConv,
        bias: &[f32],
        x: &Activations,
        out: &mut Activations,
        history: usize,
        t_len: usize,
    ) {
        let width = out.width;
        let span = GROUPS * LANES;
        let rows = history + t_len.next_multiple_of(MAX_TILE_STEPS);
        assert!(MAX_TILE_STEPS.is_multiple_of(STEPS) && width.is_multiple_of(span));
        assert!(bias.len() == width);
        assert!(out.data.len() >= rows * width && x.data.len() >= rows * x.width);
        assert!(c.inputs <= x.width && c.w.len() == c.taps * c.inputs * width);
        assert!(c.reach() <= history);
        let zero = _mm512_setzero_ps();
        for t0 in (0..t_len).step_by(STEPS) {
            for lane0 in (0..width).step_by(span) {
                // SAFETY: all offsets are in bounds by the asserts above.
                unsafe {
                    let mut acc = [[zero; GROUPS]; STEPS];
                    for g in 0..GROUPS {
                        let b = _mm512_loadu_ps(bias.as_ptr().add(lane0 + g * LANES));
                        for a in acc.iter_mut() {
                            a[g] = b;
                        }
                    }
                    for k in 0..c.taps {
                        let back = (c.taps - 1 - k) * c.dilation;
                        let xs: [*const f32; STEPS] = std::array::from_fn(|r| {
                            x.data.as_ptr().add((history + t0 + r - back) * x.width)
                        });
                        let wk = c.w.as_ptr().add(k * c.inputs * width + lane0);
                        for i in 0..c.inputs {
                            let w: [__m512; GROUPS] = std::array::from_fn(|g| {
                                _mm512_loadu_ps(wk.add(i * width + g * LANES))
                            });
                            for (a, xr) in acc.iter_mut().zip(&xs) {
                                let v = _mm512_set1_ps(*xr.add(i));
                                for (ag, wg) in a.iter_mut().zip(&w) {
                                    *ag = _mm512_fmadd_ps(v, *wg, *ag);
                                }
                            }
                        }
                    }
                    for (r, a) in acc.iter().enumerate() {
                        for (g, &ag) in a.iter().enumerate() {
                            let at = (history + t0 + r) * width + lane0 + g * LANES;
                            // max(v, +0) is v > 0 ? v : +0, NaN and -0 included, as relu().
                            let v = if c.relu { _mm512_max_ps(ag, zero) } else { ag };
                            _mm512_storeu_ps(out.data.as_mut_ptr().add(at), v);
                        }
                    }
                }
            }
        }
        clear_spill_over(out, history, t_len);
    }
}

#[cfg(test)]
mod tests {
    use super::super::weights::tests::{random_sequence, random_tcn};
    use super::*;

    /// Every instruction set this CPU has matches the reference forward pass, for lengths that
    /// do and do not fill the last tile.
    #[test]
    fn native_matches_reference_forward() {
        for filters in [16, 64] {
            let w = random_tcn(filters, 5);
            for isa in [Isa::Portable, Isa::Avx2Fma, Isa::Avx512] {
                let net = NativeTcn::with_isa(&w, isa);
                for len in [1, 3, 4, 97, 300] {
                    let seq = random_sequence(len, len as u64);
                    let (got, want) = (net.forward(&seq), w.forward(&seq));
                    assert_eq!(got.len(), len);
                    for (t, (a, b)) in got.iter().zip(&want).enumerate() {
                        assert!(
                            (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                            "{filters} filters, {:?}, len {len}, step {t}: {a} vs {b}",
                            net.isa()
                        );
                    }
                }
            }
        }
    }

    /// Every kernel this CPU runs gives the same bits as the portable one, on the shipped s-TCN
    /// and on random networks of one, two and four register groups of channels, for lengths
    /// that do and do not fill the last tile.
    #[test]
    fn every_kernel_gives_the_same_bits() {
        let shipped = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/models/s-tcn.onnx"))
            .expect("the shipped s-TCN");
        let shipped = crate::energy::tcn::weights_from_onnx(&shipped).expect("our layout");
        let nets = [
            shipped,
            random_tcn(16, 1),
            random_tcn(32, 2),
            random_tcn(64, 3),
        ];
        for w in &nets {
            let reference = NativeTcn::with_isa(w, Isa::Portable);
            for isa in [Isa::Avx2Fma, Isa::Avx512]
                .into_iter()
                .filter(|i| i.is_supported())
            {
                let net = NativeTcn::with_isa(w, isa);
                assert_eq!(net.isa(), isa);
                for len in [1, 5, 8, 13, 600] {
                    let seq = random_sequence(len, 7 + len as u64);
                    let (got, want) = (net.forward(&seq), reference.forward(&seq));
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(&got),
                        bits(&want),
                        "{} channels, {isa:?}, {len} steps",
                        w.channels()
                    );
                }
            }
        }
    }

    /// Time blocks change no bit: blocks of 8 and 256 steps against one block holding the
    /// whole sequence, on every kernel this CPU runs, for lengths on and off the blocks' edges.
    #[test]
    fn time_blocks_give_the_same_bits() {
        for w in [random_tcn(16, 4), random_tcn(64, 6)] {
            for isa in [Isa::Portable, Isa::Avx2Fma, Isa::Avx512]
                .into_iter()
                .filter(|i| i.is_supported())
            {
                let net = NativeTcn::with_isa(&w, isa);
                for len in [1, 8, 255, 256, 257, 700] {
                    let seq = random_sequence(len, 11 + len as u64);
                    let whole = net.forward_in_blocks(&seq, len.next_multiple_of(MAX_TILE_STEPS));
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    for block in [8, BLOCK_STEPS] {
                        assert_eq!(
                            bits(&net.forward_in_blocks(&seq, block)),
                            bits(&whole),
                            "{} channels, {isa:?}, {len} steps in blocks of {block}",
                            w.channels()
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn detected_isa_is_supported() {
        assert!(Isa::detect().is_supported());
    }
}
