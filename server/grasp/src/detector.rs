//! `GraspDetector`: a depth image in, ranked grasps in image pixels out (pre-processing,
//! network, post-processing, and the input → image mapping of the results). The network runs
//! through `inference::FusedNet` (batch norm folded in at construction); `unfused` keeps the
//! training model's eval forward (the bench's baseline).

use candle_core::{Device, Tensor};

use crate::GraspError;
use crate::geometry::Grasp;
use crate::inference::FusedNet;
use crate::model::GgrCnn;
use crate::postprocess::{OutputMaps, PostConfig, grasps};
use crate::preprocess::{CropTransform, DepthImage, network_input};

/// The network with its pre- and post-processing.
pub struct GraspDetector {
    model: GgrCnn,
    /// The fused inference network (`None`: the eval forward of `model`).
    fused: Option<FusedNet>,
    /// Post-processing settings (input pixels).
    pub post: PostConfig,
}

impl GraspDetector {
    /// A detector around a network, with the reference post-processing for its input size; the
    /// network's batch norms are folded into its convolutions here (the weights are frozen: a
    /// detector built before further training keeps the old weights).
    pub fn new(model: GgrCnn) -> GraspDetector {
        let post = PostConfig::for_size(model.config().input_size);
        // Folding reads the model's own tensors, whose shapes the model guarantees; should it
        // ever fail, the eval forward gives the same results, only slower.
        let fused = FusedNet::new(&model).ok();
        GraspDetector { model, fused, post }
    }

    /// A detector that runs the training model's eval forward (no folding): the reference the
    /// fused path is measured against.
    pub fn unfused(model: GgrCnn) -> GraspDetector {
        let post = PostConfig::for_size(model.config().input_size);
        GraspDetector {
            model,
            fused: None,
            post,
        }
    }

    /// Re-folds the fused network from the model's current weights (after training steps).
    pub fn refresh(&mut self) {
        if self.fused.is_some() {
            self.fused = FusedNet::new(&self.model).ok();
        }
    }

    /// Whether the network runs fused.
    pub fn is_fused(&self) -> bool {
        self.fused.is_some()
    }

    /// The network.
    pub fn model(&self) -> &GgrCnn {
        &self.model
    }

    /// Gives the network back.
    pub fn into_model(self) -> GgrCnn {
        self.model
    }

    /// The crop of an image this detector uses (centred on `center`, default the image centre).
    pub fn transform(&self, image: &DepthImage, center: Option<[f32; 2]>) -> CropTransform {
        let config = self.model.config();
        CropTransform::new(
            image.width,
            image.height,
            config.crop_px,
            config.input_size,
            center,
        )
    }

    /// The network's output maps for an image.
    pub fn maps(
        &self,
        image: &DepthImage,
        transform: &CropTransform,
    ) -> Result<OutputMaps, GraspError> {
        if image.width == 0 || image.height == 0 || image.data.len() != image.width * image.height {
            return Err(GraspError::BadInput(format!(
                "a depth image of {}×{} with {} values",
                image.width,
                image.height,
                image.data.len()
            )));
        }
        self.network_maps(network_input(image, transform), transform.size)
    }

    /// The network's output maps for a pre-processed `size × size` input.
    pub fn network_maps(&self, input: Vec<f32>, size: usize) -> Result<OutputMaps, GraspError> {
        let output = match &self.fused {
            Some(fused) => fused.forward(input, size)?.data,
            None => {
                let tensor = Tensor::from_vec(input, (1, 1, size, size), &Device::Cpu)?;
                let output = self.model.forward_t(&tensor, false)?;
                output.flatten_all()?.to_vec1::<f32>()?
            }
        };
        let plane = size * size;
        if output.len() != 4 * plane {
            return Err(GraspError::BadInput(format!(
                "the network gave {} values for a {size}² input",
                output.len()
            )));
        }
        let channel = |idx: usize| output[idx * plane..(idx + 1) * plane].to_vec();
        Ok(OutputMaps {
            size,
            quality: channel(0),
            cos: channel(1),
            sin: channel(2),
            width: channel(3),
        })
    }

    /// The fused network (`None` for an `unfused` detector).
    pub fn fused(&self) -> Option<&FusedNet> {
        self.fused.as_ref()
    }

    /// Ranked grasps (best first) in image pixels.
    pub fn detect(
        &self,
        image: &DepthImage,
        center: Option<[f32; 2]>,
    ) -> Result<Vec<Grasp>, GraspError> {
        let transform = self.transform(image, center);
        let maps = self.maps(image, &transform)?;
        Ok(grasps(&maps, &self.post)
            .into_iter()
            .map(|grasp| to_image(&grasp, &transform))
            .collect())
    }
}

/// A grasp in input pixels → image pixels.
pub fn to_image(grasp: &Grasp, transform: &CropTransform) -> Grasp {
    let [x, y] = transform.to_image([grasp.x, grasp.y]);
    Grasp {
        x,
        y,
        length_px: grasp.length_px * transform.scale,
        width_px: grasp.width_px * transform.scale,
        ..*grasp
    }
}
