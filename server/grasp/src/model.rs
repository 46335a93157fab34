//! The GGR-CNN as the paper describes it, in candle: a 9×9 stride-1 convolution and three 4×4
//! stride-2 convolutions down to 1/8 resolution, residual blocks there, three 4×4 stride-2
//! transposed convolutions back up, and a 1×1 head giving four linear maps (quality, cos 2θ,
//! sin 2θ, width). Batch norm and ReLU after every convolution but the head (GR-ConvNet's
//! choices). Presets: `paper` (16-32-64-128 channels, 6 residual blocks) and `small` (8-16-32-64,
//! 3 blocks, which trains on two CPU cores). Weights are safetensors files whose metadata holds
//! the model config (`asha.grasp.model`, JSON), so a file describes itself.

use std::collections::HashMap;
use std::sync::Mutex;

use candle_core::{DType, Device, Module, ModuleT, Shape, Tensor, Var};
use candle_nn::init::NormalOrUniform;
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{
    BatchNorm, Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig, Init, VarBuilder,
    VarMap,
};
use serde::{Deserialize, Serialize};

use crate::GraspError;

/// The metadata key of the model config in a weights file.
pub const CONFIG_KEY: &str = "asha.grasp.model";

/// The network's shape and the input it was trained for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// Preset name (`paper`, `small` or `custom`).
    pub preset: String,
    /// Channels of the four encoder stages.
    pub channels: [usize; 4],
    /// Residual blocks at 1/8 resolution.
    pub n_residual: usize,
    /// Network input size (square; a multiple of 8).
    pub input_size: usize,
    /// Square crop of the camera image (pixels) that is resized to the input.
    pub crop_px: usize,
}

impl ModelConfig {
    /// The paper's network at its 400² input (a 400 px crop).
    pub fn paper() -> ModelConfig {
        ModelConfig {
            preset: "paper".into(),
            channels: [16, 32, 64, 128],
            n_residual: 6,
            input_size: 400,
            crop_px: 400,
        }
    }

    /// The small network, trained at 96² on a 300 px crop (what one shared CPU core trains in
    /// 85 minutes; the committed weights). Before session 11 it was trained at 64².
    pub fn small() -> ModelConfig {
        ModelConfig {
            preset: "small".into(),
            channels: [8, 16, 32, 64],
            n_residual: 3,
            input_size: 96,
            crop_px: 300,
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<ModelConfig, GraspError> {
        match name {
            "paper" => Ok(ModelConfig::paper()),
            "small" => Ok(ModelConfig::small()),
            other => Err(GraspError::UnknownPreset(other.to_owned())),
        }
    }

    fn check(&self) -> Result<(), GraspError> {
        if self.channels.iter().any(|&c| c == 0 || c > 1024) || self.n_residual > 64 {
            return Err(GraspError::BadConfig(format!(
                "channels {:?}, {} residual blocks",
                self.channels, self.n_residual
            )));
        }
        if self.input_size == 0
            || !self.input_size.is_multiple_of(8)
            || self.input_size > 2048
            || self.crop_px == 0
        {
            return Err(GraspError::BadConfig(format!(
                "input size {} (must be a positive multiple of 8, at most 2048), crop {}",
                self.input_size, self.crop_px
            )));
        }
        Ok(())
    }
}

/// A variable store whose new variables are drawn from a seeded generator, in the order the
/// layers ask for them.
struct SeededInit {
    varmap: VarMap,
    rng: Mutex<fastrand::Rng>,
}

impl SeededInit {
    fn draw(&self, shape: &Shape, init: Init) -> candle_core::Result<Tensor> {
        let n = shape.elem_count();
        let mut rng = self
            .rng
            .lock()
            .map_err(|_| candle_core::Error::Msg("initialiser lock poisoned".into()))?;
        let mut uniform = |lo: f64, up: f64| -> Vec<f32> {
            (0..n)
                .map(|_| (lo + (up - lo) * rng.f64()) as f32)
                .collect()
        };
        let values = match init {
            Init::Const(value) => vec![value as f32; n],
            Init::Uniform { lo, up } => uniform(lo, up),
            Init::Randn { mean, stdev } => normal(&mut rng, n, mean, stdev),
            Init::Kaiming {
                dist,
                fan,
                non_linearity,
            } => {
                let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
                match dist {
                    NormalOrUniform::Uniform => {
                        let bound = 3f64.sqrt() * std;
                        uniform(-bound, bound)
                    }
                    NormalOrUniform::Normal => normal(&mut rng, n, 0.0, std),
                }
            }
        };
        Tensor::from_vec(values, shape.clone(), &Device::Cpu)
    }
}

/// `n` normal draws (Box–Muller).
fn normal(rng: &mut fastrand::Rng, n: usize, mean: f64, stdev: f64) -> Vec<f32> {
    (0..n)
        .map(|_| {
            let radius = (-2.0 * (1.0 - rng.f64()).ln()).sqrt();
            let turn = std::f64::consts::TAU * rng.f64();
            (mean + stdev * radius * turn.cos()) as f32
        })
        .collect()
}

impl SimpleBackend for SeededInit {
    fn get(
        &self,
        shape: Shape,
        name: &str,
        init: Init,
        dtype: DType,
        device: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("varmap lock poisoned".into()))?;
        if let Some(var) = data.get(name) {
            if var.shape() != &shape {
                candle_core::bail!("shape mismatch on {name}: {shape:?} <> {:?}", var.shape());
            }
            return Ok(var.as_tensor().clone());
        }
        let var = Var::from_tensor(
            &self
                .draw(&shape, init)?
                .to_dtype(dtype)?
                .to_device(device)?,
        )?;
        let tensor = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(tensor)
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("`{name}` needs a shape to be created")
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap
            .data()
            .lock()
            .is_ok_and(|data| data.contains_key(name))
    }
}

/// The network's layers: encoder, residual blocks, decoder, head.
type Layers = (Vec<ConvBn>, Vec<Residual>, Vec<UpBn>, Conv2d);

struct ConvBn {
    conv: Conv2d,
    bn: BatchNorm,
}

impl ConvBn {
    fn new(
        c_in: usize,
        c_out: usize,
        kernel: usize,
        stride: usize,
        padding: usize,
        vb: VarBuilder,
    ) -> candle_core::Result<ConvBn> {
        let config = Conv2dConfig {
            padding,
            stride,
            ..Default::default()
        };
        Ok(ConvBn {
            conv: candle_nn::conv2d(c_in, c_out, kernel, config, vb.pp("conv"))?,
            bn: candle_nn::batch_norm(c_out, 1e-5, vb.pp("bn"))?,
        })
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        self.bn.forward_t(&self.conv.forward(x)?, train)?.relu()
    }
}

struct UpBn {
    conv: ConvTranspose2d,
    bn: BatchNorm,
}

impl UpBn {
    fn new(c_in: usize, c_out: usize, vb: VarBuilder) -> candle_core::Result<UpBn> {
        let config = ConvTranspose2dConfig {
            padding: 1,
            output_padding: 0,
            stride: 2,
            dilation: 1,
        };
        Ok(UpBn {
            conv: candle_nn::conv_transpose2d(c_in, c_out, 4, config, vb.pp("conv"))?,
            bn: candle_nn::batch_norm(c_out, 1e-5, vb.pp("bn"))?,
        })
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        self.bn.forward_t(&self.conv.forward(x)?, train)?.relu()
    }
}

struct Residual {
    conv1: Conv2d,
    bn1: BatchNorm,
    conv2: Conv2d,
    bn2: BatchNorm,
}

impl Residual {
    fn new(channels: usize, vb: VarBuilder) -> candle_core::Result<Residual> {
        let config = Conv2dConfig {
            padding: 1,
            ..Default::default()
        };
        Ok(Residual {
            conv1: candle_nn::conv2d(channels, channels, 3, config, vb.pp("conv1"))?,
            bn1: candle_nn::batch_norm(channels, 1e-5, vb.pp("bn1"))?,
            conv2: candle_nn::conv2d(channels, channels, 3, config, vb.pp("conv2"))?,
            bn2: candle_nn::batch_norm(channels, 1e-5, vb.pp("bn2"))?,
        })
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> candle_core::Result<Tensor> {
        let y = self.bn1.forward_t(&self.conv1.forward(x)?, train)?.relu()?;
        let y = self.bn2.forward_t(&self.conv2.forward(&y)?, train)?;
        y + x
    }
}

/// One convolution's parameters and the batch norm after it, for the fused inference path.
pub(crate) struct LayerParams {
    /// `[c_out, c_in, k, k]` (convolution) or `[c_in, c_out, k, k]` (transposed).
    pub(crate) weight: Tensor,
    pub(crate) bias: Option<Tensor>,
    pub(crate) stride: usize,
    pub(crate) padding: usize,
    pub(crate) bn: Option<BatchNorm>,
}

/// Every layer's parameters in forward order.
pub(crate) struct NetParams {
    pub(crate) down: Vec<LayerParams>,
    pub(crate) residual: Vec<(LayerParams, LayerParams)>,
    pub(crate) up: Vec<LayerParams>,
    pub(crate) head: LayerParams,
}

fn conv_params(conv: &Conv2d, bn: Option<&BatchNorm>) -> LayerParams {
    LayerParams {
        weight: conv.weight().clone(),
        bias: conv.bias().cloned(),
        stride: conv.config().stride,
        padding: conv.config().padding,
        bn: bn.cloned(),
    }
}

/// The network with its variables.
pub struct GgrCnn {
    config: ModelConfig,
    varmap: VarMap,
    down: Vec<ConvBn>,
    residual: Vec<Residual>,
    up: Vec<UpBn>,
    head: Conv2d,
}

impl GgrCnn {
    /// A freshly initialised network, seed 0 (see [`GgrCnn::seeded`]).
    pub fn new(config: ModelConfig) -> Result<GgrCnn, GraspError> {
        GgrCnn::seeded(config, 0)
    }

    /// A freshly initialised network: each layer's own initialisation rule (candle's: Kaiming
    /// for convolutions, uniform biases, unit batch norm), drawn from a generator seeded with
    /// `seed`, so the same seed gives the same weights (candle's CPU generator cannot be seeded).
    pub fn seeded(config: ModelConfig, seed: u64) -> Result<GgrCnn, GraspError> {
        config.check()?;
        let varmap = VarMap::new();
        let backend = SeededInit {
            varmap: varmap.clone(),
            rng: Mutex::new(fastrand::Rng::with_seed(seed)),
        };
        let vb = VarBuilder::from_backend(Box::new(backend), DType::F32, Device::Cpu);
        let [c1, c2, c3, c4] = config.channels;
        let build = || -> candle_core::Result<Layers> {
            let down = vec![
                ConvBn::new(1, c1, 9, 1, 4, vb.pp("down0"))?,
                ConvBn::new(c1, c2, 4, 2, 1, vb.pp("down1"))?,
                ConvBn::new(c2, c3, 4, 2, 1, vb.pp("down2"))?,
                ConvBn::new(c3, c4, 4, 2, 1, vb.pp("down3"))?,
            ];
            let residual = (0..config.n_residual)
                .map(|idx| Residual::new(c4, vb.pp(format!("res{idx}"))))
                .collect::<candle_core::Result<_>>()?;
            let up = vec![
                UpBn::new(c4, c3, vb.pp("up0"))?,
                UpBn::new(c3, c2, vb.pp("up1"))?,
                UpBn::new(c2, c1, vb.pp("up2"))?,
            ];
            let head = candle_nn::conv2d(c1, 4, 1, Conv2dConfig::default(), vb.pp("head"))?;
            Ok((down, residual, up, head))
        };
        let (down, residual, up, head) = build()?;
        Ok(GgrCnn {
            config,
            varmap,
            down,
            residual,
            up,
            head,
        })
    }

    /// The config.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The variables (for the optimiser).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// Number of trainable parameters (batch-norm running statistics excluded).
    pub fn n_parameters(&self) -> usize {
        let data = self.varmap.data().lock().expect("varmap lock");
        data.iter()
            .filter(|(name, _)| !name.contains("running"))
            .map(|(_, var)| var.elem_count())
            .sum()
    }

    /// Every layer's parameters (shared tensors, not copies), for `inference::FusedNet`.
    pub(crate) fn layer_params(&self) -> NetParams {
        NetParams {
            down: self
                .down
                .iter()
                .map(|layer| conv_params(&layer.conv, Some(&layer.bn)))
                .collect(),
            residual: self
                .residual
                .iter()
                .map(|block| {
                    (
                        conv_params(&block.conv1, Some(&block.bn1)),
                        conv_params(&block.conv2, Some(&block.bn2)),
                    )
                })
                .collect(),
            up: self
                .up
                .iter()
                .map(|layer| LayerParams {
                    weight: layer.conv.weight().clone(),
                    bias: layer.conv.bias().cloned(),
                    stride: layer.conv.config().stride,
                    padding: layer.conv.config().padding,
                    bn: Some(layer.bn.clone()),
                })
                .collect(),
            head: conv_params(&self.head, None),
        }
    }

    /// Forward pass: `[batch, 1, size, size]` → `[batch, 4, size, size]` (quality, cos, sin, width).
    pub fn forward_t(&self, input: &Tensor, train: bool) -> Result<Tensor, GraspError> {
        let (_, _, height, width) = input.dims4()?;
        if height % 8 != 0 || width % 8 != 0 || height == 0 || width == 0 {
            return Err(GraspError::BadInput(format!(
                "input of {width}×{height} (must be a positive multiple of 8)"
            )));
        }
        let mut x = input.clone();
        for layer in &self.down {
            x = layer.forward_t(&x, train)?;
        }
        for block in &self.residual {
            x = block.forward_t(&x, train)?;
        }
        for layer in &self.up {
            x = layer.forward_t(&x, train)?;
        }
        Ok(self.head.forward(&x)?)
    }

    /// The weights file's bytes (safetensors with the config in its metadata).
    pub fn to_bytes(&self) -> Result<Vec<u8>, GraspError> {
        let data = self.varmap.data().lock().expect("varmap lock");
        let tensors: Vec<(String, Tensor)> = data
            .iter()
            .map(|(name, var)| (name.clone(), var.as_tensor().clone()))
            .collect();
        drop(data);
        let metadata = HashMap::from([(
            CONFIG_KEY.to_owned(),
            serde_json::to_string(&self.config).expect("config serialises"),
        )]);
        safetensors::serialize(
            tensors.iter().map(|(name, tensor)| (name.as_str(), tensor)),
            Some(metadata),
        )
        .map_err(|error| GraspError::BadWeights(error.to_string()))
    }

    /// A network from a weights file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<GgrCnn, GraspError> {
        let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|error| GraspError::BadWeights(format!("not a safetensors file: {error}")))?;
        let config_json = metadata
            .metadata()
            .as_ref()
            .and_then(|map| map.get(CONFIG_KEY))
            .ok_or_else(|| {
                GraspError::BadWeights(format!(
                    "no `{CONFIG_KEY}` metadata (not an asha-grasp weights file)"
                ))
            })?;
        let config: ModelConfig = serde_json::from_str(config_json).map_err(|error| {
            GraspError::BadWeights(format!("bad `{CONFIG_KEY}` metadata: {error}"))
        })?;
        let model = GgrCnn::new(config)?;
        let tensors = candle_core::safetensors::load_buffer(bytes, &Device::Cpu)
            .map_err(|error| GraspError::BadWeights(error.to_string()))?;
        {
            let data = model.varmap.data().lock().expect("varmap lock");
            for (name, var) in data.iter() {
                let tensor = tensors
                    .get(name)
                    .ok_or_else(|| GraspError::BadWeights(format!("tensor `{name}` is missing")))?;
                if tensor.dims() != var.dims() {
                    return Err(GraspError::BadWeights(format!(
                        "tensor `{name}` has shape {:?}, the config needs {:?}",
                        tensor.dims(),
                        var.dims()
                    )));
                }
                let tensor = tensor.to_dtype(DType::F32)?;
                let values = tensor.flatten_all()?.to_vec1::<f32>()?;
                if values.iter().any(|v| !v.is_finite()) {
                    return Err(GraspError::BadWeights(format!(
                        "tensor `{name}` holds non-finite values"
                    )));
                }
                var.set(&tensor)?;
            }
            if tensors.len() != data.len() {
                return Err(GraspError::BadWeights(format!(
                    "{} tensors in the file, the config has {}",
                    tensors.len(),
                    data.len()
                )));
            }
        }
        Ok(model)
    }
}
