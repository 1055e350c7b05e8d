//! The one palette every frame is drawn in. EvoGym's viewer uses a handful of flat colours and two
//! 100-step ramps (orange for horizontal actuators, blue for vertical ones), so a frame never needs
//! more than 256 colours: images are palette indices, which GIF stores as they are and PNG as an
//! indexed image, with no colour quantisation anywhere.

use softmanip_sim::Voxel;

/// A palette index.
pub type Colour = u8;

/// EvoGym's background (244, 245, 247).
pub const BACKGROUND: Colour = 0;
/// Grid lines, one per voxel cell (EvoGym: 0.8 grey).
pub const GRID: Colour = 1;
/// Rigid and fixed voxels (EvoGym: 0.15 grey).
pub const RIGID: Colour = 2;
/// Soft voxels (EvoGym: 0.75 grey).
pub const SOFT: Colour = 3;
/// Surface edges of bodies (EvoGym: (0, 63, 92)).
pub const OUTLINE: Colour = 4;
/// Overlay text.
pub const TEXT: Colour = 5;
/// Overlay panel behind the text.
pub const PANEL: Colour = 6;
/// Never drawn: GIF frames mark pixels that did not change with it.
pub const TRANSPARENT: Colour = 7;
/// First entry of the horizontal-actuator ramp; the ramp has [`RAMP_STEPS`] entries.
pub const ORANGE_RAMP: Colour = 8;
/// First entry of the vertical-actuator ramp.
pub const BLUE_RAMP: Colour = ORANGE_RAMP + RAMP_STEPS as u8;
/// Steps of each actuator ramp, as in EvoGym's viewer.
pub const RAMP_STEPS: usize = 100;
/// Entries in use.
pub const USED: usize = BLUE_RAMP as usize + RAMP_STEPS;
const _: () = assert!(USED <= 256, "the palette must fit a GIF colour table");

/// Anchor points of the ramps (position in the ramp, RGB in [0, 1]), sampled from EvoGym's
/// sequential orange and blue colour maps: light when stretched, dark when contracted.
const ORANGE_ANCHORS: [(f64, [f64; 3]); 5] = [
    (0.0, [1.0, 0.961, 0.922]),
    (25.0, [0.992, 0.813, 0.631]),
    (50.0, [0.990, 0.547, 0.229]),
    (75.0, [0.839, 0.278, 0.004]),
    (99.0, [0.498, 0.153, 0.016]),
];
const BLUE_ANCHORS: [(f64, [f64; 3]); 5] = [
    (0.0, [0.969, 0.984, 1.0]),
    (25.0, [0.773, 0.857, 0.936]),
    (50.0, [0.413, 0.678, 0.837]),
    (75.0, [0.123, 0.436, 0.704]),
    (99.0, [0.031, 0.188, 0.420]),
];

fn ramp(anchors: &[(f64, [f64; 3]); 5], i: usize) -> [u8; 3] {
    let t = i as f64;
    let k = anchors
        .windows(2)
        .position(|w| t <= w[1].0)
        .unwrap_or(anchors.len() - 2);
    let ((t0, c0), (t1, c1)) = (anchors[k], anchors[k + 1]);
    let f = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    let mut out = [0u8; 3];
    for (o, (a, b)) in out.iter_mut().zip(c0.iter().zip(&c1)) {
        *o = ((a + (b - a) * f) * 255.0).round() as u8;
    }
    out
}

/// The full 256-entry palette (unused entries black).
pub fn palette() -> [[u8; 3]; 256] {
    let mut p = [[0u8; 3]; 256];
    p[BACKGROUND as usize] = [244, 245, 247];
    p[GRID as usize] = [204, 204, 204];
    p[RIGID as usize] = [38, 38, 38];
    p[SOFT as usize] = [191, 191, 191];
    p[OUTLINE as usize] = [0, 63, 92];
    p[TEXT as usize] = [24, 24, 24];
    p[PANEL as usize] = [255, 255, 255];
    p[TRANSPARENT as usize] = [255, 0, 255];
    for i in 0..RAMP_STEPS {
        p[ORANGE_RAMP as usize + i] = ramp(&ORANGE_ANCHORS, i);
        p[BLUE_RAMP as usize + i] = ramp(&BLUE_ANCHORS, i);
    }
    p
}

/// RGB of a palette index.
pub fn rgb(colour: Colour) -> [u8; 3] {
    palette()[colour as usize]
}

/// The colour of a voxel. `stretch` is an actuator's driven side length over its rest length (one
/// cell); EvoGym maps it to ramp step ⌊100 − 50·stretch⌋, so 1.0 sits in the middle of the ramp.
pub fn voxel_colour(kind: Voxel, stretch: f64) -> Colour {
    let step = || {
        // The small bias keeps a side at its rest length (up to rounding) mid-ramp.
        let s = (100.0 - 50.0 * stretch + 1e-9).floor();
        if s.is_nan() {
            RAMP_STEPS as u8 / 2
        } else {
            s.clamp(0.0, (RAMP_STEPS - 1) as f64) as u8
        }
    };
    match kind {
        Voxel::Empty => BACKGROUND,
        Voxel::Rigid | Voxel::Fixed => RIGID,
        Voxel::Soft => SOFT,
        Voxel::HAct => ORANGE_RAMP + step(),
        Voxel::VAct => BLUE_RAMP + step(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_fit_and_darken_with_contraction() {
        let light = rgb(voxel_colour(Voxel::HAct, 1.5));
        let dark = rgb(voxel_colour(Voxel::HAct, 0.6));
        let sum = |c: [u8; 3]| c.iter().map(|&v| v as u32).sum::<u32>();
        assert!(sum(light) > sum(dark));
        assert_eq!(voxel_colour(Voxel::VAct, 1.0), BLUE_RAMP + 50);
        assert_eq!(voxel_colour(Voxel::VAct, -3.0), BLUE_RAMP + 99);
        assert_eq!(voxel_colour(Voxel::HAct, 9.0), ORANGE_RAMP);
        assert_eq!(rgb(ORANGE_RAMP + 50), [252, 139, 58]);
    }
}
