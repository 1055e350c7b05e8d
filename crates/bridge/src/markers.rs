//! The simulator's `robot/markers`: the robot's and the package's voxels as triangle lists coloured
//! as `softmanip render` colours them (material, actuator stretch), and the world's fixed geometry,
//! so RViz and Foxglove draw a run live and from its bag. Geometry comes from softmanip-render.

use softmanip_msgs::visualization::{ColorRGBA, Marker, Point, Pose, Vector3};
use softmanip_msgs::{Header, MarkerArray};
use softmanip_recorder::{Durability, OfferedQos, Reliability};
use softmanip_render::{palette, Scene, Triangle};
use softmanip_ros::ros2_client::qos::Durability as DdsDurability;
use softmanip_ros::ros2_client::ros2::QosProfile;

/// Marker namespaces: one marker each.
pub const ROBOT_NS: &str = "robot";
pub const PACKAGE_NS: &str = "package";
pub const WORLD_NS: &str = "world";

/// `robot/markers` QoS: rclcpp's default but transient-local, so a viewer or recorder that joins
/// late still gets the newest arrays (and with them the world geometry, which is not repeated
/// every step).
pub fn qos() -> QosProfile {
    softmanip_ros::qos::rclcpp_default().durability(DdsDurability::TransientLocal)
}

/// The same profile as the bag metadata records it.
pub const OFFERED_QOS: OfferedQos = OfferedQos {
    reliability: Reliability::Reliable,
    durability: Durability::TransientLocal,
    depth: 10,
};

fn colour(c: palette::Colour) -> ColorRGBA {
    let [r, g, b] = palette::rgb(c);
    ColorRGBA {
        r: f32::from(r) / 255.0,
        g: f32::from(g) / 255.0,
        b: f32::from(b) / 255.0,
        a: 1.0,
    }
}

fn triangle_list(header: &Header, ns: &str, triangles: &[Triangle]) -> Marker {
    let mut points = Vec::with_capacity(triangles.len() * 3);
    let mut colors = Vec::with_capacity(triangles.len() * 3);
    for (corners, c) in triangles {
        for p in corners {
            points.push(Point {
                x: p[0],
                y: p[1],
                z: 0.0,
            });
            colors.push(colour(*c));
        }
    }
    Marker {
        header: header.clone(),
        ns: ns.to_string(),
        id: 0,
        r#type: Marker::TRIANGLE_LIST,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: Vector3 {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        color: colour(palette::SOFT),
        points,
        colors,
        ..Marker::default()
    }
}

fn pairs(interleaved: &[f64]) -> Vec<[f64; 2]> {
    interleaved.chunks_exact(2).map(|p| [p[0], p[1]]).collect()
}

/// The markers of one state: robot and package from the points the state messages carry, plus
/// the world's fixed geometry for this layout when `with_world`.
pub fn markers(
    scene: &Scene,
    header: &Header,
    robot_points: &[f64],
    package_points: &[f64],
    layout_offset: Option<[i64; 2]>,
) -> MarkerArray {
    let robot = pairs(robot_points);
    let package = pairs(package_points);
    let mut markers = vec![
        triangle_list(header, ROBOT_NS, &scene.robot_triangles(&robot)),
        triangle_list(header, PACKAGE_NS, &scene.package_triangles(&package)),
    ];
    if let Some(offset) = layout_offset {
        let triangles: Vec<Triangle> = scene
            .static_rects(offset)
            .into_iter()
            .flat_map(|r| {
                let (tl, tr) = ([r.min[0], r.max[1]], r.max);
                let (bl, br) = (r.min, [r.max[0], r.min[1]]);
                [([tl, tr, br], r.colour), ([tl, br, bl], r.colour)]
            })
            .collect();
        markers.push(triangle_list(header, WORLD_NS, &triangles));
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;
    use softmanip_msgs::RosMessage;

    #[test]
    fn vertices_are_the_state_points() {
        let env = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
        let scene = Scene::from_env(&env);
        let robot: Vec<f64> = env
            .robot_state()
            .positions
            .iter()
            .flat_map(|p| [p[0], p[1]])
            .collect();
        let package: Vec<f64> = env
            .object_state()
            .positions
            .iter()
            .flat_map(|p| [p[0], p[1]])
            .collect();
        let header = Header::default();
        let array = markers(&scene, &header, &robot, &package, Some([0, 0]));
        assert!(array.validate().is_ok());
        assert_eq!(array.markers.len(), 3);
        let robot_marker = &array.markers[0];
        assert_eq!(robot_marker.points.len() % 3, 0);
        // Every vertex is a robot point and every robot point is a vertex.
        let mut used = vec![false; robot.len() / 2];
        for v in &robot_marker.points {
            let i = robot
                .chunks_exact(2)
                .position(|p| p[0] == v.x && p[1] == v.y)
                .expect("vertex is a robot point");
            used[i] = true;
        }
        assert!(used.iter().all(|&u| u));
        // Pusher's ground is one 100-cell run: two triangles.
        assert_eq!(array.markers[2].points.len(), 6);
        assert!((array.markers[2].points[1].x - 10.0).abs() < 1e-9);
        let no_world = markers(&scene, &header, &robot, &package, None);
        assert_eq!(no_world.markers.len(), 2);
    }
}
