//! The GGR-CNN's inference path: the same network as `model::GgrCnn` in eval mode, with each
//! batch norm folded into the convolution before it at load time (`w·s`, `(b − mean)·s + β`
//! with `s = γ / √(var + ε)`), the convolutions as im2col + gemm (candle's matmul) over bands of
//! output rows, and the 4×4 stride-2 transposed convolutions as one gemm (`Wᵀ·x`, every kernel
//! tap of every input pixel) and a col2im scatter-add, instead of candle's direct transposed
//! convolution loop. One image (batch 1), channel-major `[c, h, w]` buffers. Its outputs equal
//! the eval forward's within float tolerance (tests: `fused_forward_matches_eval_forward`).

use std::time::{Duration, Instant};

use candle_core::{Device, Tensor};

use crate::GraspError;
use crate::model::{GgrCnn, LayerParams};

/// Floats of one im2col band (about 2 MB): small enough for the cache, large enough for gemm.
const BAND_FLOATS: usize = 1 << 19;

/// A feature map `[channels, height, width]`.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMap {
    /// Channels.
    pub channels: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// `channels × height × width` values, channel-major.
    pub data: Vec<f32>,
}

/// A convolution with its batch norm folded in.
struct FusedConv {
    /// `[c_out, c_in·k·k]`.
    weight: Tensor,
    bias: Vec<f32>,
    c_in: usize,
    c_out: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
}

/// A 4×4 stride-2 padding-1 transposed convolution with its batch norm folded in.
struct FusedUp {
    /// `[c_out·16, c_in]` (row `co·16 + ky·4 + kx`).
    weight: Tensor,
    bias: Vec<f32>,
    c_in: usize,
    c_out: usize,
}

/// The fused network.
pub struct FusedNet {
    down: Vec<FusedConv>,
    residual: Vec<(FusedConv, FusedConv)>,
    up: Vec<FusedUp>,
    head: FusedConv,
}

/// The per-channel scale and shift of a batch norm in eval mode (identity when absent).
fn bn_affine(params: &LayerParams, c_out: usize) -> Result<(Vec<f32>, Vec<f32>), GraspError> {
    let Some(bn) = &params.bn else {
        return Ok((vec![1.0; c_out], vec![0.0; c_out]));
    };
    let (gamma, beta) = match bn.weight_and_bias() {
        Some((gamma, beta)) => (gamma.to_vec1::<f32>()?, beta.to_vec1::<f32>()?),
        None => (vec![1.0; c_out], vec![0.0; c_out]),
    };
    let mean = bn.running_mean().to_vec1::<f32>()?;
    let var = bn.running_var().to_vec1::<f32>()?;
    let eps = bn.eps();
    let scale: Vec<f32> = (0..c_out)
        .map(|co| (f64::from(gamma[co]) / (f64::from(var[co]) + eps).sqrt()) as f32)
        .collect();
    let shift = (0..c_out)
        .map(|co| beta[co] - mean[co] * scale[co])
        .collect();
    Ok((scale, shift))
}

fn bias_of(params: &LayerParams, c_out: usize) -> Result<Vec<f32>, GraspError> {
    Ok(match &params.bias {
        Some(bias) => bias.to_vec1::<f32>()?,
        None => vec![0.0; c_out],
    })
}

impl FusedConv {
    fn new(params: &LayerParams) -> Result<FusedConv, GraspError> {
        let (c_out, c_in, kernel, _) = params.weight.dims4()?;
        let (scale, shift) = bn_affine(params, c_out)?;
        let bias = bias_of(params, c_out)?;
        let k_size = c_in * kernel * kernel;
        let mut weight = params.weight.flatten_all()?.to_vec1::<f32>()?;
        for (co, row) in weight.chunks_mut(k_size).enumerate() {
            row.iter_mut().for_each(|w| *w *= scale[co]);
        }
        Ok(FusedConv {
            weight: Tensor::from_vec(weight, (c_out, k_size), &Device::Cpu)?,
            bias: (0..c_out)
                .map(|co| bias[co] * scale[co] + shift[co])
                .collect(),
            c_in,
            c_out,
            kernel,
            stride: params.stride,
            padding: params.padding,
        })
    }

    fn forward(&self, x: &FeatureMap, relu: bool) -> Result<FeatureMap, GraspError> {
        let (k, s, p) = (self.kernel, self.stride, self.padding);
        let height = (x.height + 2 * p - k) / s + 1;
        let width = (x.width + 2 * p - k) / s + 1;
        let k_size = self.c_in * k * k;
        let hw = height * width;
        let mut out = vec![0.0f32; self.c_out * hw];
        let band_rows = (BAND_FLOATS / (k_size * width).max(1)).clamp(1, height);
        let mut row0 = 0;
        while row0 < height {
            let rows = band_rows.min(height - row0);
            let n = rows * width;
            let cols = im2col(x, k, s, p, row0, rows, width);
            let cols = Tensor::from_vec(cols, (k_size, n), &Device::Cpu)?;
            let band = self.weight.matmul(&cols)?.flatten_all()?.to_vec1::<f32>()?;
            for co in 0..self.c_out {
                let bias = self.bias[co];
                let dst = &mut out[co * hw + row0 * width..co * hw + row0 * width + n];
                for (d, v) in dst.iter_mut().zip(&band[co * n..(co + 1) * n]) {
                    let value = v + bias;
                    *d = if relu { value.max(0.0) } else { value };
                }
            }
            row0 += rows;
        }
        Ok(FeatureMap {
            channels: self.c_out,
            height,
            width,
            data: out,
        })
    }
}

/// The im2col matrix `[c_in·k·k, rows·out_width]` of output rows `row0..row0 + rows`.
fn im2col(
    x: &FeatureMap,
    k: usize,
    s: usize,
    p: usize,
    row0: usize,
    rows: usize,
    out_width: usize,
) -> Vec<f32> {
    let n = rows * out_width;
    let mut cols = vec![0.0f32; x.channels * k * k * n];
    let (in_h, in_w) = (x.height as i64, x.width as i64);
    for ci in 0..x.channels {
        let plane = &x.data[ci * x.height * x.width..(ci + 1) * x.height * x.width];
        for ky in 0..k {
            for kx in 0..k {
                let dst_row = &mut cols[((ci * k + ky) * k + kx) * n..][..n];
                // Output columns whose input column `c·s − p + kx` is inside the image.
                let offset = kx as i64 - p as i64;
                let c_lo = if offset < 0 {
                    ((-offset) as usize).div_ceil(s)
                } else {
                    0
                };
                let c_hi = if in_w - 1 - offset < 0 {
                    0
                } else {
                    (((in_w - 1 - offset) as usize) / s + 1).min(out_width)
                };
                for r in 0..rows {
                    let iy = ((row0 + r) * s) as i64 - p as i64 + ky as i64;
                    if iy < 0 || iy >= in_h || c_lo >= c_hi {
                        continue;
                    }
                    let src = &plane[iy as usize * x.width..(iy as usize + 1) * x.width];
                    let dst = &mut dst_row[r * out_width..(r + 1) * out_width];
                    if s == 1 {
                        let start = (c_lo as i64 + offset) as usize;
                        dst[c_lo..c_hi].copy_from_slice(&src[start..start + (c_hi - c_lo)]);
                    } else {
                        for (c, d) in dst.iter_mut().enumerate().take(c_hi).skip(c_lo) {
                            *d = src[(c as i64 * s as i64 + offset) as usize];
                        }
                    }
                }
            }
        }
    }
    cols
}

impl FusedUp {
    fn new(params: &LayerParams) -> Result<FusedUp, GraspError> {
        let (c_in, c_out, kernel, _) = params.weight.dims4()?;
        if kernel != 4 || params.stride != 2 || params.padding != 1 {
            return Err(GraspError::BadConfig(format!(
                "fused transposed convolution needs 4×4 stride 2 padding 1, not {kernel}×{kernel} \
                 stride {} padding {}",
                params.stride, params.padding
            )));
        }
        let (scale, shift) = bn_affine(params, c_out)?;
        let bias = bias_of(params, c_out)?;
        // [c_in, c_out, 4, 4] → [c_out·16, c_in], scaled per output channel.
        let weight = params.weight.flatten_all()?.to_vec1::<f32>()?;
        let mut transposed = vec![0.0f32; c_out * 16 * c_in];
        for ci in 0..c_in {
            for co in 0..c_out {
                for tap in 0..16 {
                    transposed[(co * 16 + tap) * c_in + ci] =
                        weight[(ci * c_out + co) * 16 + tap] * scale[co];
                }
            }
        }
        Ok(FusedUp {
            weight: Tensor::from_vec(transposed, (c_out * 16, c_in), &Device::Cpu)?,
            bias: (0..c_out)
                .map(|co| bias[co] * scale[co] + shift[co])
                .collect(),
            c_in,
            c_out,
        })
    }

    /// Output pixel `(2i − 1 + ky, 2j − 1 + kx)` gathers tap `(ky, kx)` of input pixel `(i, j)`.
    fn forward(&self, x: FeatureMap) -> Result<FeatureMap, GraspError> {
        let (in_h, in_w) = (x.height, x.width);
        let hw = in_h * in_w;
        let input = Tensor::from_vec(x.data, (self.c_in, hw), &Device::Cpu)?;
        let taps = self
            .weight
            .matmul(&input)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let (out_h, out_w) = (2 * in_h, 2 * in_w);
        let mut out = vec![0.0f32; self.c_out * out_h * out_w];
        for co in 0..self.c_out {
            let plane = &mut out[co * out_h * out_w..(co + 1) * out_h * out_w];
            for ky in 0..4 {
                for kx in 0..4 {
                    let tap = &taps[(co * 16 + ky * 4 + kx) * hw..][..hw];
                    // Input columns j with 0 ≤ 2j − 1 + kx < out_w.
                    let j_lo = usize::from(kx == 0);
                    let j_hi = if kx == 3 { in_w - 1 } else { in_w };
                    for i in 0..in_h {
                        let oy = 2 * i + ky;
                        if oy == 0 || oy > out_h {
                            continue;
                        }
                        let dst = &mut plane[(oy - 1) * out_w..oy * out_w];
                        let src = &tap[i * in_w..(i + 1) * in_w];
                        for j in j_lo..j_hi {
                            dst[2 * j + kx - 1] += src[j];
                        }
                    }
                }
            }
            let bias = self.bias[co];
            plane.iter_mut().for_each(|v| *v = (*v + bias).max(0.0));
        }
        Ok(FeatureMap {
            channels: self.c_out,
            height: out_h,
            width: out_w,
            data: out,
        })
    }
}

impl FusedNet {
    /// Folds a network's batch norms (eval statistics) into its convolutions.
    pub fn new(model: &GgrCnn) -> Result<FusedNet, GraspError> {
        let layers = model.layer_params();
        Ok(FusedNet {
            down: layers
                .down
                .iter()
                .map(FusedConv::new)
                .collect::<Result<_, _>>()?,
            residual: layers
                .residual
                .iter()
                .map(|(a, b)| Ok((FusedConv::new(a)?, FusedConv::new(b)?)))
                .collect::<Result<_, GraspError>>()?,
            up: layers
                .up
                .iter()
                .map(FusedUp::new)
                .collect::<Result<_, _>>()?,
            head: FusedConv::new(&layers.head)?,
        })
    }

    /// `[size × size]` input → `[4, size, size]` (quality, cos, sin, width).
    pub fn forward(&self, input: Vec<f32>, size: usize) -> Result<FeatureMap, GraspError> {
        self.forward_timed(input, size, &mut |_, _| {})
    }

    /// `forward`, reporting each layer's name and time.
    pub fn forward_timed(
        &self,
        input: Vec<f32>,
        size: usize,
        on_layer: &mut dyn FnMut(&str, Duration),
    ) -> Result<FeatureMap, GraspError> {
        if size == 0 || !size.is_multiple_of(8) || input.len() != size * size {
            return Err(GraspError::BadInput(format!(
                "{} values for a {size}² input (the size must be a positive multiple of 8)",
                input.len()
            )));
        }
        let mut x = FeatureMap {
            channels: 1,
            height: size,
            width: size,
            data: input,
        };
        for (idx, layer) in self.down.iter().enumerate() {
            let start = Instant::now();
            x = layer.forward(&x, true)?;
            on_layer(&format!("down{idx} conv{}", layer.kernel), start.elapsed());
        }
        for (idx, (conv1, conv2)) in self.residual.iter().enumerate() {
            let start = Instant::now();
            let y = conv1.forward(&x, true)?;
            let mut y = conv2.forward(&y, false)?;
            y.data.iter_mut().zip(&x.data).for_each(|(a, b)| *a += b);
            x = y;
            on_layer(&format!("res{idx}"), start.elapsed());
        }
        for (idx, layer) in self.up.iter().enumerate() {
            let start = Instant::now();
            x = layer.forward(x)?;
            on_layer(&format!("up{idx} convT4"), start.elapsed());
        }
        let start = Instant::now();
        let out = self.head.forward(&x, false)?;
        on_layer("head conv1", start.elapsed());
        Ok(out)
    }
}
