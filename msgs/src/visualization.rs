//! `visualization_msgs/msg/MarkerArray` and the standard types it uses, in the ROS 2 Humble (and
//! later) layout, so RViz and Foxglove draw the simulator's `robot/markers` live and from bags.
//!
//! These are ROS 2's own interfaces, not ours: they are written out here only because this crate
//! speaks CDR without a ROS install. Field order is the wire order, as in [`crate`].

use serde::{Deserialize, Serialize};

use crate::{Header, Interface, RosMessage, HEADER_INTERFACE, TIME_INTERFACE};

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity rotation (ROS's default has w = 1 too).
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `std_msgs/ColorRGBA`, each channel in [0, 1].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `builtin_interfaces/Duration`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

/// `sensor_msgs/CompressedImage` (a marker's texture; unused by our markers).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    /// [`Marker::TRIANGLE_LIST`] and friends.
    pub r#type: i32,
    /// [`Marker::ADD`], [`Marker::DELETE`] or [`Marker::DELETEALL`].
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    /// Zero: the marker stays until replaced or deleted.
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    /// One per point when given; RViz then ignores `color`.
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const CUBE_LIST: i32 = 6;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ADD: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

const MARKER_DEFINITION: &str = "\
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
visualization_msgs/UVCoordinate[] uv_coordinates
string text
string mesh_resource
visualization_msgs/MeshFile mesh_file
bool mesh_use_embedded_materials
";

const fn interface(short_name: &'static str, definition: &'static str) -> Interface {
    Interface {
        short_name,
        definition,
    }
}

const MARKER: Interface = interface("visualization_msgs/Marker", MARKER_DEFINITION);
const POSE: Interface = interface(
    "geometry_msgs/Pose",
    "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
);
const POINT: Interface = interface("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: Interface = interface(
    "geometry_msgs/Quaternion",
    "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
);
const VECTOR3: Interface = interface("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const COLOR_RGBA: Interface = interface(
    "std_msgs/ColorRGBA",
    "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
);
const DURATION: Interface = interface("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n");
const COMPRESSED_IMAGE: Interface = interface(
    "sensor_msgs/CompressedImage",
    "std_msgs/Header header\nstring format\nuint8[] data\n",
);
const UV_COORDINATE: Interface =
    interface("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v\n");
const MESH_FILE: Interface = interface(
    "visualization_msgs/MeshFile",
    "string filename\nuint8[] data\n",
);

impl RosMessage for MarkerArray {
    const PACKAGE: &'static str = "visualization_msgs";
    const NAME: &'static str = "MarkerArray";
    const DEFINITION: &'static str = "visualization_msgs/Marker[] markers\n";
    const DEPENDENCIES: &'static [&'static Interface] = &[
        &MARKER,
        &HEADER_INTERFACE,
        &TIME_INTERFACE,
        &POSE,
        &POINT,
        &QUATERNION,
        &VECTOR3,
        &COLOR_RGBA,
        &DURATION,
        &COMPRESSED_IMAGE,
        &UV_COORDINATE,
        &MESH_FILE,
    ];

    fn validate(&self) -> Result<(), crate::MsgError> {
        for marker in &self.markers {
            let bad = |problem: String| crate::MsgError::Invalid {
                type_name: Self::NAME,
                field: "markers",
                problem,
            };
            if !marker.colors.is_empty() && marker.colors.len() != marker.points.len() {
                return Err(bad(format!(
                    "marker {}/{} has {} colours for {} points",
                    marker.ns,
                    marker.id,
                    marker.colors.len(),
                    marker.points.len()
                )));
            }
            if marker
                .points
                .iter()
                .any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
            {
                return Err(bad(format!(
                    "marker {}/{} has a non-finite point",
                    marker.ns, marker.id
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Time;

    #[test]
    fn round_trips_and_names_follow_ros2() {
        let array = MarkerArray {
            markers: vec![Marker {
                header: Header::new(Time { sec: 1, nanosec: 5 }, "world"),
                ns: "robot".into(),
                id: 3,
                r#type: Marker::TRIANGLE_LIST,
                points: vec![Point {
                    x: 0.5,
                    y: 0.25,
                    z: 0.0,
                }],
                colors: vec![ColorRGBA {
                    r: 1.0,
                    g: 0.5,
                    b: 0.25,
                    a: 1.0,
                }],
                pose: Pose::default(),
                scale: Vector3 {
                    x: 1.0,
                    y: 1.0,
                    z: 1.0,
                },
                ..Marker::default()
            }],
        };
        let bytes = array.to_cdr().unwrap();
        assert_eq!(MarkerArray::from_cdr(&bytes).unwrap(), array);
        assert!(array.validate().is_ok());
        assert_eq!(
            MarkerArray::type_name(),
            "visualization_msgs/msg/MarkerArray"
        );
        assert_eq!(
            MarkerArray::dds_type_name(),
            "visualization_msgs::msg::dds_::MarkerArray_"
        );
        let schema = MarkerArray::schema_text();
        assert!(schema.starts_with("visualization_msgs/Marker[] markers\n"));
        for name in [
            "visualization_msgs/Marker",
            "geometry_msgs/Point",
            "std_msgs/ColorRGBA",
            "visualization_msgs/MeshFile",
        ] {
            assert!(schema.contains(&format!("\nMSG: {name}\n")), "{name}");
        }
        let mut broken = array.clone();
        broken.markers[0].colors.clear();
        broken.markers[0].colors.resize(2, ColorRGBA::default());
        assert!(broken.validate().is_err());
    }
}
