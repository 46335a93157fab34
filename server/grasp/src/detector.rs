//! `GraspDetector`: a depth image in, ranked grasps in image pixels out (pre-processing,
//! network, post-processing, and the input → image mapping of the results).

use candle_core::{Device, Tensor};

use crate::GraspError;
use crate::geometry::Grasp;
use crate::model::GgrCnn;
use crate::postprocess::{OutputMaps, PostConfig, grasps};
use crate::preprocess::{CropTransform, DepthImage, network_input};

/// The network with its pre- and post-processing.
pub struct GraspDetector {
    model: GgrCnn,
    /// Post-processing settings (input pixels).
    pub post: PostConfig,
}

impl GraspDetector {
    /// A detector around a network, with the reference post-processing for its input size.
    pub fn new(model: GgrCnn) -> GraspDetector {
        let post = PostConfig::for_size(model.config().input_size);
        GraspDetector { model, post }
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
        let size = transform.size;
        let input = network_input(image, transform);
        let tensor = Tensor::from_vec(input, (1, 1, size, size), &Device::Cpu)?;
        let output = self.model.forward_t(&tensor, false)?;
        let channel = |idx: usize| -> Result<Vec<f32>, GraspError> {
            Ok(output.narrow(1, idx, 1)?.flatten_all()?.to_vec1::<f32>()?)
        };
        Ok(OutputMaps {
            size,
            quality: channel(0)?,
            cos: channel(1)?,
            sin: channel(2)?,
            width: channel(3)?,
        })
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
