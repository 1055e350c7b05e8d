//! Rendering a known state and reading pixels back.

use softmanip_sim::{make, Environment, Voxel};

use crate::draw::{fixed_view, follow_view};
use crate::palette::{self, voxel_colour};
use crate::*;

fn pusher() -> softmanip_sim::Env {
    make("Pusher-v0", "pusher_bot").unwrap()
}

/// The pixel at a world point.
fn pixel_at(view: &View, p: [f64; 2]) -> (usize, usize) {
    let q = view.to_pixel(p);
    (q[0].floor() as usize, q[1].floor() as usize)
}

#[test]
fn voxel_centres_have_their_material_colour() {
    let env = pusher();
    let scene = Scene::from_env(&env);
    let frame = Frame::from_env(&env, None, 0.0);
    let view = follow_view(&frame, 480, 270);
    let img = draw_frame(&scene, &frame, &view, false);
    let (robot, _) = env.robot_and_package();
    let mut kinds_seen = std::collections::HashSet::new();
    for v in env.sim().object_voxels(robot) {
        let corners = v.corners.map(|i| frame.robot[i]);
        let centre = [
            corners.iter().map(|p| p[0]).sum::<f64>() / 4.0,
            corners.iter().map(|p| p[1]).sum::<f64>() / 4.0,
        ];
        let (x, y) = pixel_at(&view, centre);
        // At the reset state every side is one cell long: actuators sit mid-ramp.
        assert_eq!(img.at(x, y), voxel_colour(v.kind, 1.0), "{v:?}");
        kinds_seen.insert(v.kind);
    }
    assert!(kinds_seen.len() >= 2, "pusher_bot mixes materials");
    assert_eq!(
        img.rgb_at(0, img.height - 1),
        palette::rgb(palette::BACKGROUND)
    );
}

#[test]
fn package_pixels_are_where_its_points_are() {
    let env = pusher();
    let scene = Scene::from_env(&env);
    let frame = Frame::from_env(&env, None, 0.0);
    let view = fixed_view(&scene, std::slice::from_ref(&frame), 640, 360);
    let img = draw_frame(&scene, &frame, &view, false);
    let centre = {
        let n = frame.package.len() as f64;
        [
            frame.package.iter().map(|p| p[0]).sum::<f64>() / n,
            frame.package.iter().map(|p| p[1]).sum::<f64>() / n,
        ]
    };
    let (x, y) = pixel_at(&view, centre);
    assert_eq!(img.at(x, y), palette::SOFT, "Pusher's package is soft");
    // Move the package one unit to the right: its pixels follow, the old place is background.
    let mut moved = frame.clone();
    for p in &mut moved.package {
        p[0] += 1.0;
    }
    let moved_img = draw_frame(&scene, &moved, &view, false);
    let (mx, my) = pixel_at(&view, [centre[0] + 1.0, centre[1]]);
    assert_eq!(moved_img.at(mx, my), palette::SOFT);
    assert_ne!(moved_img.at(x, y), palette::SOFT);
    // The ground is a fixed object drawn from the world.
    let (gx, gy) = pixel_at(&view, [5.0, 0.05]);
    assert_eq!(img.at(gx, gy), voxel_colour(Voxel::Fixed, 1.0));
}

#[test]
fn actuators_are_shaded_by_stretch() {
    let mut env = pusher();
    let scene = Scene::from_env(&env);
    let high = vec![1.6; env.action_dim()];
    for _ in 0..30 {
        env.step(&high).unwrap();
    }
    let frame = Frame::from_env(&env, Some(0.0), 0.0);
    let colours: std::collections::HashSet<u8> = scene
        .robot_triangles(&frame.robot)
        .into_iter()
        .map(|(_, c)| c)
        .filter(|&c| c >= palette::ORANGE_RAMP)
        .collect();
    assert!(!colours.is_empty());
    // Stretched actuators are lighter than resting ones: lower ramp steps.
    assert!(colours
        .iter()
        .all(|&c| (c - palette::ORANGE_RAMP) % 100 < 50));
}

#[test]
fn sizes_frame_counts_and_bytes_are_as_asked_and_repeatable() {
    let mut env = pusher();
    let scene = Scene::from_env(&env);
    let mut frames = vec![Frame::from_env(&env, None, 0.0)];
    let mut total = 0.0;
    for k in 0..6 {
        let a = if k % 2 == 0 { 1.6 } else { 0.6 };
        let out = env.step(&vec![a; env.action_dim()]).unwrap();
        total += out.reward;
        frames.push(Frame::from_env(&env, Some(out.reward), total));
    }
    for camera in [Camera::Follow, Camera::Fixed] {
        let options = RenderOptions {
            width: 200,
            height: 120,
            camera,
            overlay: true,
        };
        let images = render_frames(&scene, &frames, &options);
        assert_eq!(images.len(), frames.len());
        assert!(images
            .iter()
            .all(|i| (i.width, i.height) == (200, 120) && i.pixels.len() == 200 * 120));
        let gif = gif_bytes(&images, 25).unwrap();
        assert_eq!(
            gif,
            gif_bytes(&render_frames(&scene, &frames, &options), 25).unwrap()
        );
        let mut decoder = gif::DecodeOptions::new();
        decoder.set_color_output(gif::ColorOutput::RGBA);
        let mut reader = decoder.read_info(gif.as_slice()).unwrap();
        assert_eq!((reader.width(), reader.height()), (200, 120));
        let mut count = 0;
        let mut canvas = vec![0u8; 200 * 120 * 4];
        while let Some(f) = reader.read_next_frame().unwrap() {
            // Compose the frame on the canvas as a viewer does, then compare with the image.
            for y in 0..f.height as usize {
                for x in 0..f.width as usize {
                    let src = &f.buffer[(y * f.width as usize + x) * 4..][..4];
                    if src[3] != 0 {
                        let (cx, cy) = (x + f.left as usize, y + f.top as usize);
                        canvas[(cy * 200 + cx) * 4..][..4].copy_from_slice(src);
                    }
                }
            }
            let expected = images[count].to_rgb();
            let shown: Vec<u8> = canvas.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
            assert_eq!(shown, expected, "frame {count} as a viewer shows it");
            count += 1;
        }
        assert_eq!(count, frames.len());
    }
    let png = png_bytes(&draw_frame(
        &scene,
        &frames[3],
        &follow_view(&frames[3], 64, 48),
        true,
    ))
    .unwrap();
    let decoder = png::Decoder::new(png.as_slice());
    let reader = decoder.read_info().unwrap();
    assert_eq!((reader.info().width, reader.info().height), (64, 48));
}

#[test]
fn overlay_reports_step_reward_and_return() {
    let env = pusher();
    let scene = Scene::from_env(&env);
    let mut frame = Frame::from_env(&env, Some(0.0125), 1.5);
    frame.step = 42;
    assert_eq!(
        draw::overlay_text(&scene, &frame),
        "Pusher-v0  STEP 42  REWARD +0.013  RETURN 1.500"
    );
    let plain = draw_frame(&scene, &frame, &follow_view(&frame, 480, 270), false);
    let with = draw_frame(&scene, &frame, &follow_view(&frame, 480, 270), true);
    assert!(with.pixels.contains(&palette::TEXT));
    assert!(plain.pixels.iter().all(|&p| p != palette::TEXT));
}

#[test]
fn catcher_layouts_move_pegs_and_are_recovered_from_the_package() {
    let mut env = make("Catcher-v0", "pusher_bot").unwrap();
    env.reset(Some(7));
    let scene = Scene::from_env(&env);
    let offset = env.layout_offset();
    assert_eq!(
        scene.infer_layout_offset(&env.object_state().positions),
        offset
    );
    let moved = scene.static_cells(offset);
    let base = scene.static_cells([0, 0]);
    assert_eq!(moved.len(), base.len());
    // Ground stays, pegs move.
    assert!(moved.iter().zip(&base).any(|(a, b)| a != b) || offset == [0, 0]);
    let rects = scene.static_rects(offset);
    let area: f64 = rects
        .iter()
        .map(|r| (r.max[0] - r.min[0]) * (r.max[1] - r.min[1]))
        .sum();
    assert!((area - moved.len() as f64 * CELL * CELL).abs() < 1e-9);
    assert!(rects.len() < moved.len());
}

#[test]
fn frames_that_do_not_fit_the_scene_are_rejected() {
    let env = pusher();
    let scene = Scene::from_env(&env);
    let mut frame = Frame::from_env(&env, None, 0.0);
    assert!(scene.check(&frame).is_ok());
    frame.robot.pop();
    let err = scene.check(&frame).unwrap_err();
    assert!(err.contains("robot has"), "{err}");
    let mut frame = Frame::from_env(&env, None, 0.0);
    frame.package[0][1] = f64::NAN;
    assert!(scene.check(&frame).is_err());
    assert!(GifWriter::new(Vec::new(), 10, 10, 0).is_err());
    assert!(GifWriter::new(Vec::new(), 0, 10, 10).is_err());
}
