//! Unit tests of the crate: geometry and metric, targets and post-processing, the model's shapes
//! and weights files, depth files and the Cornell layout, and a short training run.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_6, PI};

use crate::dataset::{self, Dataset, Split, cornell, depth_file, jacquard};
use crate::geometry::{Grasp, angle_difference, wrap_half_turn};
use crate::inference::FusedNet;
use crate::metric::RectangleMetric;
use crate::model::{GgrCnn, ModelConfig};
use crate::preprocess::DepthImage;
use crate::synth::{Family, SynthConfig, generate};
use crate::train::{TrainOptions, evaluate, label_ceiling, synth_sample, train};
use crate::{COMMITTED_WEIGHTS, GraspDetector, GraspError};

fn grasp(x: f32, y: f32, angle_deg: f32, length_px: f32, width_px: f32) -> Grasp {
    Grasp {
        x,
        y,
        angle_rad: angle_deg.to_radians(),
        length_px,
        width_px,
        quality: 1.0,
    }
}

fn check_close(actual: f32, expected: f32, tolerance: f32) {
    assert!(
        (actual - expected).abs() <= tolerance,
        "{actual} is not within {tolerance} of {expected}"
    );
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-grasp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn angle_wrap_maps_into_half_open_quarter_turns() {
    check_close(wrap_half_turn(FRAC_PI_2), -FRAC_PI_2, 1e-6);
    check_close(wrap_half_turn(-FRAC_PI_2), -FRAC_PI_2, 1e-6);
    check_close(wrap_half_turn(PI), 0.0, 1e-6);
    check_close(
        wrap_half_turn(100f32.to_radians()),
        (-80f32).to_radians(),
        1e-5,
    );
    check_close(
        angle_difference(89f32.to_radians(), (-89f32).to_radians()),
        2f32.to_radians(),
        1e-5,
    );
    check_close(angle_difference(0.0, FRAC_PI_2), FRAC_PI_2, 1e-6);
}

#[test]
fn rectangle_round_trips_through_corners() {
    let original = grasp(100.0, 50.0, 30.0, 40.0, 20.0);
    let rect = original.rect();
    let back = rect.grasp();
    check_close(back.x, 100.0, 1e-3);
    check_close(back.y, 50.0, 1e-3);
    check_close(back.angle_rad, 30f32.to_radians(), 1e-5);
    check_close(back.length_px, 40.0, 1e-3);
    check_close(back.width_px, 20.0, 1e-3);
    // Screen convention: a 90° grasp closes vertically (p0→p1 points up the screen).
    let vertical = grasp(0.0, 0.0, 90.0, 10.0, 4.0).rect();
    check_close(vertical.corners[1][1] - vertical.corners[0][1], -10.0, 1e-3);
}

#[test]
fn iou_of_rotated_rectangles_is_exact() {
    let a = grasp(0.0, 0.0, 0.0, 10.0, 10.0).rect();
    check_close(a.iou(&a), 1.0, 1e-6);
    // A square turned 45° over itself: an octagon, the square less four corners of legs 10 − 5√2.
    let b = grasp(0.0, 0.0, 45.0, 10.0, 10.0).rect();
    let inter = 100.0 - 2.0 * (10.0 - 5.0 * 2f32.sqrt()).powi(2);
    check_close(a.iou(&b), inter / (200.0 - inter), 1e-4);
    // Half overlap: 50 / 150.
    let c = grasp(5.0, 0.0, 0.0, 10.0, 10.0).rect();
    check_close(a.iou(&c), 1.0 / 3.0, 1e-5);
    // Disjoint and degenerate.
    let far = grasp(100.0, 0.0, 0.0, 10.0, 10.0).rect();
    check_close(a.iou(&far), 0.0, 1e-6);
    let flat = grasp(0.0, 0.0, 0.0, 10.0, 0.0).rect();
    check_close(a.iou(&flat), 0.0, 1e-6);
    // A long thin cross: 4 / (80 + 80 − 4) at 90°.
    let bar = grasp(0.0, 0.0, 0.0, 40.0, 2.0).rect();
    let cross = grasp(0.0, 0.0, 90.0, 40.0, 2.0).rect();
    check_close(bar.iou(&cross), 4.0 / 156.0, 1e-4);
    // The rasterised IoU agrees to about a pixel's worth.
    let big_a = grasp(50.0, 50.0, 20.0, 60.0, 30.0).rect();
    let big_b = grasp(58.0, 47.0, 35.0, 60.0, 30.0).rect();
    check_close(big_a.raster_iou(&big_b), big_a.iou(&big_b), 0.03);
}

#[test]
fn metric_needs_angle_within_thirty_degrees_and_iou_above_quarter() {
    let metric = RectangleMetric::default();
    let truth = [grasp(50.0, 50.0, 85.0, 40.0, 20.0).rect()];
    // Across the ±90° wrap: −85° is 10° from 85°.
    assert!(metric.matches(&grasp(50.0, 50.0, -85.0, 40.0, 20.0).rect(), &truth));
    assert!(metric.matches(&grasp(50.0, 50.0, 85.0 - 29.0, 40.0, 20.0).rect(), &truth));
    assert!(!metric.matches(&grasp(50.0, 50.0, 85.0 - 31.0, 40.0, 20.0).rect(), &truth));
    assert!(!metric.matches(&grasp(80.0, 50.0, 85.0, 40.0, 20.0).rect(), &truth));
    check_close(FRAC_PI_6, metric.max_angle_rad, 1e-7);
    // Any ground truth will do; top-k looks at the first k predictions.
    let two = [truth[0], grasp(200.0, 200.0, 0.0, 40.0, 20.0).rect()];
    let predictions = [
        grasp(0.0, 0.0, 0.0, 5.0, 5.0).rect(),
        grasp(201.0, 199.0, 5.0, 40.0, 20.0).rect(),
    ];
    assert!(!metric.scene_correct(&predictions, &two, 1));
    assert!(metric.scene_correct(&predictions, &two, 2));
}

#[test]
fn synthetic_labels_reach_their_ceiling_through_the_pipeline() {
    let model = ModelConfig::small();
    for families in [Family::TRAINING.to_vec(), Family::HELD_OUT.to_vec()] {
        let synth = SynthConfig {
            families,
            ..SynthConfig::default()
        };
        let samples: Vec<_> = (0..20)
            .map(|idx| synth_sample(&synth, &model, 7, idx))
            .collect();
        assert!(samples.iter().all(|sample| !sample.rects.is_empty()));
        let ceiling = label_ceiling(&samples, &model, &RectangleMetric::default());
        assert!(ceiling.correct >= 19, "ceiling {ceiling}");
    }
}

#[test]
fn generator_is_deterministic_and_its_grasps_fit_the_gripper() {
    let synth = SynthConfig {
        families: Family::ALL.to_vec(),
        ..SynthConfig::default()
    };
    let a = generate(&synth, 3, 11);
    let b = generate(&synth, 3, 11);
    assert_eq!(a.grasp_rects(), b.grasp_rects());
    for idx in 0..30 {
        let scene = generate(&synth, 5, idx);
        let max_px = synth.intrinsics.fx * synth.gripper.max_opening_m / 0.55;
        for rect in scene.grasp_rects() {
            assert!(
                rect.length_px() <= max_px && rect.length_px() > 5.0,
                "opening {} px",
                rect.length_px()
            );
            check_close(rect.width_px(), rect.length_px() / 2.0, 1e-2);
        }
        let depth = scene.depth(
            crate::synth::scene::Window {
                x0: 200,
                y0: 150,
                width: 40,
                height: 40,
            },
            &synth.noise,
        );
        assert!(depth.iter().all(|v| *v == 0.0 || (0.4..0.8).contains(v)));
    }
}

#[test]
fn jaw_collision_check_drops_grasps_blocked_by_a_neighbour() {
    use crate::synth::grasps::{Gripper, object_grasps};
    use crate::synth::scene::{Intrinsics, PlacedObject, Scene, Table};
    use crate::synth::shape::Shape;
    let table = Table {
        distance: 0.65,
        tilt_x: 0.0,
        tilt_y: 0.0,
    };
    let cylinder = PlacedObject {
        shape: Shape::Cylinder {
            radius: 0.02,
            height: 0.05,
        },
        origin: [0.0, 0.0, 0.65],
        yaw_rad: 0.0,
    };
    let alone = Scene {
        intrinsics: Intrinsics::cornell(),
        table,
        objects: vec![cylinder],
    };
    assert_eq!(
        object_grasps(&alone, &cylinder, &Gripper::default()).len(),
        6
    );
    // A tall box right beside it along x blocks the grasps closing along (and near) x.
    let wall = PlacedObject {
        shape: Shape::Box {
            length: 0.02,
            width: 0.2,
            height: 0.1,
        },
        origin: [0.04, 0.0, 0.65],
        yaw_rad: 0.0,
    };
    let blocked = Scene {
        objects: vec![cylinder, wall],
        ..alone.clone()
    };
    let rects = object_grasps(&blocked, &cylinder, &Gripper::default());
    assert!(rects.len() < 6, "{} grasps", rects.len());
    assert!(
        rects.iter().all(|rect| rect.angle_rad().abs() > 0.4),
        "a grasp closes into the wall"
    );
}

#[test]
fn forward_gives_four_maps_at_224_and_400() {
    let small = GgrCnn::new(ModelConfig::small()).unwrap();
    let input = candle_core::Tensor::zeros(
        (1, 1, 224, 224),
        candle_core::DType::F32,
        &candle_core::Device::Cpu,
    )
    .unwrap();
    assert_eq!(
        small.forward_t(&input, false).unwrap().dims(),
        &[1, 4, 224, 224]
    );
    let paper = GgrCnn::new(ModelConfig::paper()).unwrap();
    assert_eq!(paper.n_parameters(), 2_120_564);
    let input = candle_core::Tensor::zeros(
        (1, 1, 400, 400),
        candle_core::DType::F32,
        &candle_core::Device::Cpu,
    )
    .unwrap();
    assert_eq!(
        paper.forward_t(&input, false).unwrap().dims(),
        &[1, 4, 400, 400]
    );
    let odd = candle_core::Tensor::zeros(
        (1, 1, 100, 100),
        candle_core::DType::F32,
        &candle_core::Device::Cpu,
    )
    .unwrap();
    assert!(matches!(
        small.forward_t(&odd, false),
        Err(GraspError::BadInput(_))
    ));
}

#[test]
fn weights_round_trip_and_malformed_weights_are_rejected() {
    let model = GgrCnn::new(ModelConfig::small()).unwrap();
    let bytes = model.to_bytes().unwrap();
    let loaded = GgrCnn::from_bytes(&bytes).unwrap();
    assert_eq!(loaded.config(), model.config());
    let input =
        candle_core::Tensor::rand(0f32, 1f32, (1, 1, 64, 64), &candle_core::Device::Cpu).unwrap();
    let a = model
        .forward_t(&input, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let b = loaded
        .forward_t(&input, false)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(a, b);
    let message = |bytes: &[u8]| match GgrCnn::from_bytes(bytes) {
        Err(error) => error.to_string(),
        Ok(_) => panic!("accepted malformed weights"),
    };
    assert!(message(b"not weights at all").contains("not a safetensors file"));
    assert!(message(&bytes[..bytes.len() / 2]).starts_with("bad weights"));
    // A valid safetensors file of another network.
    let plain = safetensors::serialize(
        [(
            "x",
            candle_core::Tensor::zeros(2, candle_core::DType::F32, &candle_core::Device::Cpu)
                .unwrap(),
        )],
        None,
    )
    .unwrap();
    assert!(message(&plain).contains("no `asha.grasp.model` metadata"));
    assert!(matches!(
        ModelConfig::preset("huge"),
        Err(GraspError::UnknownPreset(_))
    ));
}

#[test]
fn depth_files_round_trip_and_malformed_files_are_rejected() {
    let image = DepthImage {
        width: 5,
        height: 3,
        data: vec![
            0.0, 0.5, 0.6, 0.7, 0.8, 0.55, 0.65, 0.75, 0.85, 0.0, 1.0, 1.5, 2.0, 2.5, 0.612,
        ],
    };
    let tiff = depth_file::encode_tiff(&image).unwrap();
    assert_eq!(depth_file::decode(&tiff, "a.tiff").unwrap(), image);
    let png = depth_file::encode_png_mm(&image).unwrap();
    let back = depth_file::decode(&png, "a.png").unwrap();
    for (a, b) in back.data.iter().zip(&image.data) {
        check_close(*a, *b, 5e-4);
    }
    let error = depth_file::decode(b"hello", "x.bin")
        .unwrap_err()
        .to_string();
    assert!(error.starts_with("x.bin: not a depth image"), "{error}");
    let error = depth_file::decode(&tiff[..tiff.len() - 20], "cut.tiff")
        .unwrap_err()
        .to_string();
    assert!(error.contains("cut.tiff"), "{error}");
    let mut rgb = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut rgb, 2, 2);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder
            .write_header()
            .unwrap()
            .write_image_data(&[0; 12])
            .unwrap();
    }
    let error = depth_file::decode(&rgb, "rgb.png").unwrap_err().to_string();
    assert!(error.contains("16-bit greyscale"), "{error}");
}

#[test]
fn cornell_layout_round_trips_generated_scenes() {
    let dir = temp_dir("cornell");
    let synth = SynthConfig::default();
    let mut z = String::new();
    for idx in 0..3 {
        let scene = generate(&synth, 9, idx as u64);
        let options = cornell::WriteOptions {
            point_clouds: idx == 2,
            tiff: idx != 2,
        };
        z.push_str(&cornell::write_scene(&dir, idx, &scene, &synth.noise, options).unwrap());
    }
    std::fs::write(dir.join("z.txt"), z).unwrap();
    let entries = cornell::list(&dir).unwrap();
    assert_eq!(
        entries.iter().map(|e| e.number).collect::<Vec<_>>(),
        [100, 101, 102]
    );
    assert!(entries[2].depth.to_string_lossy().ends_with("pcd0102.txt"));
    for (idx, entry) in entries.iter().enumerate() {
        let sample = cornell::load(entry).unwrap();
        let scene = generate(&synth, 9, idx as u64);
        assert_eq!((sample.depth.width, sample.depth.height), (640, 480));
        assert_eq!(sample.rects.len(), scene.rects.len());
        for (a, b) in sample.rects.iter().zip(scene.grasp_rects()) {
            for (p, q) in a.corners.iter().zip(b.corners) {
                check_close(p[0], q[0], 0.01);
                check_close(p[1], q[1], 0.01);
            }
        }
        let expected = scene.depth_image(&synth.noise).data;
        let tolerance = if idx == 2 { 2e-5 } else { 0.0 };
        for (a, b) in sample.depth.data.iter().zip(&expected).step_by(97) {
            check_close(*a, *b, tolerance);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn jacquard_layout_round_trips_generated_scenes_and_opens_beside_cornell() {
    let dir = temp_dir("jacquard");
    let synth = SynthConfig::default();
    // Two objects with two scenes each, in a distribution part directory as downloaded.
    let part = dir.join("Jacquard_Dataset_0");
    let mut written = Vec::new();
    for idx in 0..4u64 {
        let scene = generate(&synth, 9, idx);
        let object = if idx < 2 { "b0ffee" } else { "a1cafe" };
        let depth = scene.depth_image(&synth.noise);
        jacquard::write_image(
            &part,
            idx as usize % 2,
            object,
            &depth,
            &scene.grasp_rects(),
        )
        .unwrap();
        written.push((object, idx as usize % 2, depth, scene.grasp_rects()));
    }
    let data = Dataset::open(&dir).unwrap();
    assert_eq!(data.layout(), "Jacquard");
    assert_eq!(data.len(), 4);
    // Objects are numbered by name: a1cafe is 0, b0ffee is 1; images sort by object, scene.
    assert_eq!(data.object_ids(), [0, 0, 1, 1]);
    let Dataset::Jacquard(entries) = &data else {
        unreachable!()
    };
    assert_eq!(entries[0].name, "0_a1cafe");
    assert!(
        entries[0]
            .depth
            .to_string_lossy()
            .ends_with("0_a1cafe_perfect_depth.tiff")
    );
    for (idx, entry) in entries.iter().enumerate() {
        let (_, _, depth, rects) = written
            .iter()
            .find(|(object, scene, ..)| entry.name == format!("{scene}_{object}"))
            .unwrap();
        let sample = data.load(idx).unwrap();
        assert_eq!(sample.object_id, data.object_ids()[idx]);
        assert_eq!(sample.depth.data, depth.data);
        assert_eq!(sample.rects.len(), rects.len());
        for (a, b) in sample.rects.iter().zip(rects) {
            let (a, b) = (a.grasp(), b.grasp());
            check_close(a.x, b.x, 0.01);
            check_close(a.y, b.y, 0.01);
            check_close(angle_difference(a.angle_rad, b.angle_rad), 0.0, 1e-3);
            check_close(a.length_px, b.length_px, 0.01);
            check_close(a.width_px, b.width_px, 0.01);
        }
    }
    // A Cornell copy beside it is opened as Cornell.
    let cornell_dir = temp_dir("jacquard-cornell");
    let scene = generate(&synth, 9, 0);
    let options = cornell::WriteOptions {
        point_clouds: false,
        tiff: true,
    };
    cornell::write_scene(&cornell_dir, 0, &scene, &synth.noise, options).unwrap();
    assert_eq!(Dataset::open(&cornell_dir).unwrap().layout(), "Cornell");
    std::fs::remove_dir_all(&cornell_dir).unwrap();
    // A grasps file without its depth is an error naming the image.
    std::fs::remove_file(entries[3].depth.clone()).unwrap();
    let error = Dataset::open(&dir).unwrap_err().to_string();
    assert!(error.contains("no depth for image 1_b0ffee"), "{error}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn jacquard_angles_are_clockwise_on_screen_and_bad_lines_are_refused() {
    let path = std::path::Path::new("0_x_grasps.txt");
    // 30° clockwise on screen (y down): the closing edge goes right and down.
    let rects = jacquard::parse_grasps("100;200;30;40;10\n\n", path).unwrap();
    assert_eq!(rects.len(), 1);
    let grasp = rects[0].grasp();
    check_close(grasp.angle_rad, -FRAC_PI_6, 1e-5);
    check_close(grasp.length_px, 40.0, 1e-3);
    check_close(grasp.width_px, 10.0, 1e-3);
    let [p0, p1, ..] = rects[0].corners;
    assert!(p1[0] > p0[0] && p1[1] > p0[1], "{:?}", rects[0]);
    check_close(p1[1] - p0[1], 40.0 * 0.5, 1e-3);
    // Jacquard's ±90° are the same grasp.
    let a = jacquard::parse_grasps("0;0;90;40;10", path).unwrap()[0].grasp();
    let b = jacquard::parse_grasps("0;0;-90;40;10", path).unwrap()[0].grasp();
    check_close(angle_difference(a.angle_rad, b.angle_rad), 0.0, 1e-5);
    for (text, expected) in [
        ("1;2;3;4", "line 1: 4 fields"),
        (
            "1;2;3;4;5\n1;2;x;4;5",
            "line 2: `1;2;x;4;5` is not five numbers",
        ),
        ("1;2;3;0;5", "positive opening and jaw"),
        ("1;2;NaN;4;5", "must be finite"),
    ] {
        let error = jacquard::parse_grasps(text, path).unwrap_err().to_string();
        assert!(error.contains(expected), "{text:?}: {error}");
        assert!(error.contains("0_x_grasps.txt"), "{error}");
    }
    let dir = temp_dir("neither");
    let error = Dataset::open(&dir).unwrap_err().to_string();
    assert!(
        error.contains("no Cornell images") && error.contains("no Jacquard images"),
        "{error}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn cornell_reader_rejects_malformed_files() {
    let path = std::path::Path::new("pcd0100cpos.txt");
    let error = cornell::parse_rects("1 2\n3 4\n5 6\n", path)
        .unwrap_err()
        .to_string();
    assert!(error.contains("3 points"), "{error}");
    let error = cornell::parse_rects("1 2\n3 x\n5 6\n7 8\n", path)
        .unwrap_err()
        .to_string();
    assert!(error.contains("line 2: `x` is not a number"), "{error}");
    // Rectangles with NaN are skipped, as in the reference.
    let rects = cornell::parse_rects("1 2\n3 4\n5 6\n7 8\nNaN NaN\n1 1\n2 2\n3 3\n", path).unwrap();
    assert_eq!(rects.len(), 1);
    let cloud = std::path::Path::new("pcd0100.txt");
    assert!(
        cornell::parse_point_cloud("hello", cloud)
            .unwrap_err()
            .to_string()
            .contains("DATA ascii")
    );
    let header = "FIELDS x y z rgb index\nDATA ascii\n";
    let error = cornell::parse_point_cloud(&format!("{header}1 2 3 0 999999999\n"), cloud)
        .unwrap_err()
        .to_string();
    assert!(error.contains("outside 640×480"), "{error}");
    let image = cornell::parse_point_cloud(&format!("{header}0 0 600 0 641\n"), cloud).unwrap();
    check_close(image.data[641], 0.6, 1e-6);
    let dir = temp_dir("empty");
    assert!(
        cornell::list(&dir)
            .unwrap_err()
            .to_string()
            .contains("no Cornell images")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn splits_partition_images_and_objects() {
    let objects = [0, 0, 1, 1, 1, 2, 3, 3, 4, 5];
    let mut seen = Vec::new();
    for fold in 0..5 {
        let part = dataset::held_out(&objects, Split::ObjectWise, 5, fold);
        // Object-wise: no object is on both sides.
        for idx in 0..objects.len() {
            if !part.contains(&idx) {
                assert!(part.iter().all(|&held| objects[held] != objects[idx]));
            }
        }
        seen.extend(part);
    }
    seen.sort_unstable();
    assert_eq!(seen, (0..10).collect::<Vec<_>>());
    let image_wise: Vec<usize> = (0..5)
        .flat_map(|fold| dataset::held_out(&objects, Split::ImageWise { seed: 123 }, 5, fold))
        .collect();
    assert_eq!(image_wise.len(), 10);
    assert_ne!(
        dataset::held_out(&objects, Split::ImageWise { seed: 123 }, 5, 0),
        vec![0, 1]
    );
}

#[test]
fn short_training_lowers_the_loss_and_puts_the_best_grasp_on_a_valid_rectangle() {
    // The small preset at 64² of a 200 px crop, on boxes and standing cylinders (up to three per
    // scene), 400 steps of batch 4: about 80 s on one core. Seeds 1-6 of this recipe end at 24-26
    // of the 32 held-out scenes (release, session 12); the initial weights are seeded, so the
    // run is the same every time. Tiny networks never got there (at most 3 of 32 after 180 s):
    // the width and quality maps need the small preset's capacity.
    let mut model = ModelConfig::small();
    model.input_size = 64;
    model.crop_px = 200;
    let synth = SynthConfig {
        families: vec![Family::Box, Family::Cylinder],
        max_objects: 3,
        ..SynthConfig::default()
    };
    let mut options = TrainOptions::new(model.clone());
    options.synth = synth.clone();
    options.seed = 2;
    options.steps = 400;
    options.batch = 4;
    options.learning_rate = 5e-3;
    options.eval_every = 50;
    options.validation_scenes = 0;
    let held_out: Vec<_> = (0..32)
        .map(|idx| synth_sample(&synth, &model, 77, idx))
        .collect();
    let metric = RectangleMetric::default();
    let untrained = GraspDetector::new(GgrCnn::seeded(model.clone(), options.seed).unwrap());
    let floor = evaluate(&untrained, &held_out, &metric).unwrap();
    let mut losses = Vec::new();
    let trained = train(
        &options,
        |progress| losses.push(progress.loss),
        |_, _| Ok(()),
    )
    .unwrap();
    assert!(
        losses.last().unwrap() * 3.0 < losses[0],
        "losses {losses:?}"
    );
    let detector = GraspDetector::new(trained);
    let report = evaluate(&detector, &held_out, &metric).unwrap();
    assert_eq!(report.total, 32);
    assert!(
        report.correct * 2 > report.total && floor.correct * 4 < floor.total,
        "trained {report}, untrained {floor}"
    );
    let best = detector.detect(&held_out[0].depth, None).unwrap()[0];
    assert!(best.rect().is_finite() && best.quality.is_finite());
}

#[test]
fn seeded_networks_repeat_and_differ_by_seed() {
    let weights = |seed| {
        GgrCnn::seeded(ModelConfig::small(), seed)
            .unwrap()
            .to_bytes()
            .unwrap()
    };
    assert_eq!(weights(3), weights(3));
    assert_ne!(weights(3), weights(4));
}

#[test]
fn fused_forward_matches_eval_forward() {
    // Random weights with non-trivial batch-norm statistics and affine parameters, at two sizes.
    let config = ModelConfig {
        preset: "custom".into(),
        channels: [8, 16, 24, 32],
        n_residual: 2,
        input_size: 64,
        crop_px: 64,
    };
    let model = GgrCnn::new(config).unwrap();
    {
        let mut rng = fastrand::Rng::with_seed(5);
        let data = model.varmap().data().lock().unwrap();
        for (name, var) in data.iter() {
            let n = var.elem_count();
            let values: Vec<f32> = if name.ends_with("running_var") {
                (0..n).map(|_| 0.2 + 2.0 * rng.f32()).collect()
            } else if name.contains("bn") {
                (0..n).map(|_| 2.0 * rng.f32() - 1.0).collect()
            } else {
                continue;
            };
            let tensor =
                crate::candle::Tensor::from_vec(values, var.dims(), &crate::candle::Device::Cpu)
                    .unwrap();
            var.set(&tensor).unwrap();
        }
    }
    let fused = FusedNet::new(&model).unwrap();
    for size in [64, 72] {
        let mut rng = fastrand::Rng::with_seed(size as u64);
        let input: Vec<f32> = (0..size * size).map(|_| 2.0 * rng.f32() - 1.0).collect();
        let tensor = crate::candle::Tensor::from_vec(
            input.clone(),
            (1, 1, size, size),
            &crate::candle::Device::Cpu,
        )
        .unwrap();
        let expected = model
            .forward_t(&tensor, false)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let actual = fused.forward(input, size).unwrap();
        assert_eq!(
            (actual.channels, actual.height, actual.width),
            (4, size, size)
        );
        let scale = expected.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let max_diff = expected
            .iter()
            .zip(&actual.data)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(scale > 0.1, "outputs of magnitude {scale}");
        assert!(
            max_diff <= 1e-4 * scale.max(1.0),
            "max abs diff {max_diff} at {size}² (outputs up to {scale})"
        );
    }
    assert!(matches!(
        fused.forward(vec![0.0; 60 * 60], 60),
        Err(GraspError::BadInput(_))
    ));
    assert!(matches!(
        fused.forward(vec![0.0; 10], 64),
        Err(GraspError::BadInput(_))
    ));
}

#[test]
fn peaks_match_a_brute_force_window_search() {
    let size = 40;
    let mut rng = fastrand::Rng::with_seed(11);
    let mut values: Vec<f32> = (0..size * size).map(|_| rng.f32()).collect();
    let values_blurred = crate::postprocess::gaussian_blur(&values, size, 1.5);
    values.copy_from_slice(&values_blurred);
    values[3] = f32::NAN;
    values[5 * size + 7] = 2.0;
    values[5 * size + 9] = 2.0;
    for d in [1, 3, 6] {
        let brute: Vec<usize> = {
            let mut candidates: Vec<usize> = (0..size * size)
                .filter(|&idx| {
                    let value = values[idx];
                    let (row, col) = ((idx / size) as i64, (idx % size) as i64);
                    !value.is_nan()
                        && value > 0.3
                        && (0..size * size).all(|other| {
                            let (r, c) = ((other / size) as i64, (other % size) as i64);
                            (r - row).abs().max((c - col).abs()) > d as i64
                                || values[other].partial_cmp(&value)
                                    != Some(std::cmp::Ordering::Greater)
                        })
                })
                .collect();
            candidates.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
            let mut chosen: Vec<usize> = Vec::new();
            for idx in candidates {
                let (row, col) = ((idx / size) as i64, (idx % size) as i64);
                if chosen.iter().all(|&other| {
                    let (r, c) = ((other / size) as i64, (other % size) as i64);
                    (r - row).abs().max((c - col).abs()) > d as i64
                }) && chosen.len() < 8
                {
                    chosen.push(idx);
                }
            }
            chosen
        };
        let found = crate::postprocess::peaks(&values, size, d, 0.3, 8);
        assert!(!found.is_empty());
        assert_eq!(found, brute, "min distance {d}");
    }
}

#[test]
fn committed_weights_give_their_golden_output() {
    let model = GgrCnn::from_bytes(COMMITTED_WEIGHTS).unwrap();
    assert_eq!(model.config(), &ModelConfig::small());
    let detector = GraspDetector::new(model);
    let mut lines = String::new();
    for idx in 0..3 {
        let sample = synth_sample(&SynthConfig::default(), &ModelConfig::small(), 2, idx);
        let best = detector.detect(&sample.depth, None).unwrap()[0];
        let correct = RectangleMetric::default().matches(&best.rect(), &sample.rects);
        lines.push_str(&format!(
            "scene {idx}: x {:.1} y {:.1} angle {:.1} deg opening {:.1} px quality {:.2} correct {correct}\n",
            best.x,
            best.y,
            best.angle_rad.to_degrees(),
            best.length_px,
            best.quality
        ));
    }
    expect_test::expect![[r#"
        scene 0: x 154.2 y 116.7 angle -72.9 deg opening 81.4 px quality 1.14 correct false
        scene 1: x 126.1 y 101.1 angle 71.1 deg opening 39.3 px quality 0.34 correct true
        scene 2: x 72.9 y 157.3 angle -3.1 deg opening 78.3 px quality 1.02 correct true
    "#]]
    .assert_eq(&lines);
}
