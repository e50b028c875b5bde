//! Paper 003's one-joint hand tools (its Fig. 5: scissors, shears, pliers, stapler), seen from
//! above on the table; `scissors` itself is in the parent module. Each is two links on one
//! revolute joint with a vertical axis; the interaction is keyframed, as the paper's robot
//! pushing one link: sometimes the whole tool slides and turns while it opens. As in the paper,
//! the tools lie on a plain white surface ("facilitating feature tracking": a feature on a
//! tool's outline keeps its background while the tool turns).

use kinematics_core::se3::Se3;

use super::{
    child, cuboid, deg, planar_move, pushed, room, scenery, shape, top_view, Body, Joint, Pose,
    Primitive, Rgb8, Scene, Texture,
};

/// The plain white table of paper 003's experiments (the parent module's tool scenes use it too).
pub(super) fn plain_table() -> Texture {
    Texture::Flat {
        color: [236, 236, 230],
    }
}

/// Brushed-steel look of blades and jaws.
fn steel(cell_m: f64) -> Texture {
    Texture::Noise {
        a: [85, 90, 100],
        b: [215, 220, 230],
        cell_m,
        octaves: 2,
    }
}

/// A coloured grip.
fn grip(c: Rgb8, cell_m: f64) -> Texture {
    Texture::Blobs {
        a: c,
        b: [240, 240, 235],
        cell_m,
    }
}

impl Scene {
    /// `shears` (paper 003, top view): long garden shears, two 24 cm blades with 17 cm grips,
    /// crossing at the pivot. The pushed half (body 1, free joint) slides 3 cm and turns 10° while
    /// the other half (body 2, revolute about the pivot) opens 40° relative to it (1–5 s); 6 s.
    #[must_use]
    pub fn shears() -> Self {
        let half = |z: f64, c: Rgb8| {
            vec![
                cuboid([0.24, 0.04, 0.004], [0.12, 0.0, z], &steel(0.007)),
                cuboid([0.17, 0.03, 0.004], [-0.085, 0.0, z], &grip(c, 0.015)),
            ]
        };
        let still = Se3::IDENTITY;
        let push = planar_move([0.0, 0.0], 10.0, [0.03, 0.02]);
        let base = pushed(
            "half_a",
            Pose {
                translation: [-0.03, 0.0, 0.0],
                rotvec_deg: [0.0, 0.0, 8.0],
            },
            &[(0.0, still), (1.0, still), (5.0, push), (6.0, push)],
            half(0.002, [30, 120, 60]),
        );
        let opening = child(
            "half_b",
            1,
            Joint::Revolute {
                axis: [0.0, 0.0, 1.0],
                point: [0.0, 0.0, 0.0],
            },
            Pose {
                translation: [0.0, 0.0, 0.0],
                rotvec_deg: [0.0, 0.0, -14.0],
            },
            vec![[0.0, 0.0], [1.0, 0.0], [5.0, deg(-40.0)], [6.0, deg(-40.0)]],
            half(0.006, [200, 150, 30]),
        );
        top_view(
            "shears",
            6.0,
            [0.0, -0.02],
            0.65,
            vec![
                scenery(room(plain_table())),
                base,
                Body {
                    handle: Some([-0.15, 0.0, 0.008]),
                    limits: Some([-deg(90.0), deg(90.0)]),
                    ..opening
                },
            ],
        )
    }

    /// `pliers` (paper 003, top view): small pliers, 5 cm jaws and 13 cm handles, 6 mm thick,
    /// pivot on a rivet; one half (body 1) lies still, the other (body 2, revolute) opens 30°
    /// (1–4 s); 5 s. Seen from closer than the others: a smaller tool.
    #[must_use]
    pub fn pliers() -> Self {
        let half = |z: f64, c: Rgb8| {
            vec![
                cuboid([0.05, 0.026, 0.006], [0.025, 0.0, z], &steel(0.005)),
                cuboid([0.13, 0.02, 0.006], [-0.065, 0.0, z], &grip(c, 0.01)),
            ]
        };
        let fixed = child(
            "half_a",
            0,
            Joint::Fixed,
            Pose {
                translation: [0.02, 0.0, 0.0],
                rotvec_deg: [0.0, 0.0, 6.0],
            },
            vec![],
            half(0.003, [190, 30, 30]),
        );
        let mut top = half(0.009, [30, 60, 190]);
        top.push(shape(
            Primitive::Cylinder {
                radius: 0.012,
                height: 0.002,
            },
            [0.0, 0.0, 0.013],
            &steel(0.004),
        ));
        let opening = child(
            "half_b",
            1,
            Joint::Revolute {
                axis: [0.0, 0.0, -1.0],
                point: [0.0, 0.0, 0.0],
            },
            Pose {
                translation: [0.0, 0.0, 0.0],
                rotvec_deg: [0.0, 0.0, -18.0],
            },
            vec![[0.0, 0.0], [1.0, 0.0], [4.0, deg(30.0)], [5.0, deg(30.0)]],
            top,
        );
        top_view(
            "pliers",
            5.0,
            [0.0, 0.0],
            0.4,
            vec![
                scenery(room(plain_table())),
                fixed,
                Body {
                    handle: Some([-0.11, 0.0, 0.012]),
                    limits: Some([0.0, deg(90.0)]),
                    ..opening
                },
            ],
        )
    }

    /// `stapler` (paper 003, top view): a 17 × 6 cm base (body 1) with a 20 × 3.5 cm arm on top
    /// (its front end reaching past the base's) hinged 1 cm from the base's back end (body 2, revolute about a vertical pivot, as a stapler opened
    /// flat for tacking); the base slides 4 cm and turns −6° (1–5 s) while the arm swings 50° off
    /// it; 6 s.
    #[must_use]
    pub fn stapler() -> Self {
        let still = Se3::IDENTITY;
        let push = planar_move([0.1, 0.0], -6.0, [0.0, 0.04]);
        let base = pushed(
            "base",
            Pose {
                translation: [-0.09, -0.03, 0.0],
                rotvec_deg: [0.0, 0.0, 4.0],
            },
            &[(0.0, still), (1.0, still), (5.0, push), (6.0, push)],
            vec![cuboid(
                [0.17, 0.06, 0.012],
                [0.075, 0.0, 0.006],
                &Texture::Checker {
                    a: [40, 40, 45],
                    b: [150, 150, 160],
                    cell_m: 0.012,
                },
            )],
        );
        let arm = child(
            "arm",
            1,
            Joint::Revolute {
                axis: [0.0, 0.0, 1.0],
                point: [0.0, 0.0, 0.0],
            },
            Pose::default(),
            vec![[0.0, 0.0], [1.0, 0.0], [5.0, deg(50.0)], [6.0, deg(50.0)]],
            vec![cuboid(
                [0.2, 0.035, 0.01],
                [0.09, 0.0, 0.017],
                &Texture::Noise {
                    a: [170, 30, 40],
                    b: [240, 200, 200],
                    cell_m: 0.008,
                    octaves: 2,
                },
            )],
        );
        top_view(
            "stapler",
            6.0,
            [0.0, 0.03],
            0.5,
            vec![
                scenery(room(plain_table())),
                base,
                Body {
                    handle: Some([0.17, 0.0, 0.022]),
                    limits: Some([0.0, deg(120.0)]),
                    ..arm
                },
            ],
        )
    }
}
