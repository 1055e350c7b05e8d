//! Task scenes: which fixed and free objects surround the robot, and where the robot starts.
//!
//! A world file is our own JSON form of what EvoGym's `sim_files/*.json` hold for a task:
//! ```json
//! { "task": "Pusher-v0", "robot_position": [1, 1],
//!   "objects": [ { "name": "ground", "position": [0, 0], "rows": ["5555"] } ],
//!   "random_offset": { "x": [-6, 4], "y": [0, 5], "objects": ["package"] } }
//! ```
//! `position` is the voxel of an object's bottom-left cell (y up); `rows` are its voxel codes,
//! row 0 at the top, `0` for empty. `random_offset` (Catcher) shifts the named objects by integers
//! drawn uniformly from the inclusive ranges at every reset.

use crate::body::Body;
use crate::SimError;

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    task: String,
    robot_position: [i64; 2],
    objects: Vec<ObjectFile>,
    #[serde(default)]
    random_offset: Option<RandomOffset>,
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    name: String,
    position: [i64; 2],
    rows: Vec<String>,
}

/// Integer offsets drawn at every reset, each range inclusive, applied to the named objects.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomOffset {
    pub x: [i64; 2],
    pub y: [i64; 2],
    pub objects: Vec<String>,
}

/// A non-robot object of a world: ground, walls, pegs, the package.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldObject {
    pub name: String,
    /// Voxel coordinates of the bottom-left cell of the object's bounding box, y up.
    pub position: [i64; 2],
    pub body: Body,
}

/// A parsed world description.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub task: String,
    pub robot_position: [i64; 2],
    pub objects: Vec<WorldObject>,
    pub random_offset: Option<RandomOffset>,
}

/// Objects beyond this distance from the origin are rejected: they would only come from a typo.
const MAX_COORD: i64 = 10_000;

impl World {
    pub fn parse(text: &str, origin: &str) -> Result<World, SimError> {
        let bad = |m: String| SimError::InvalidWorld(format!("{origin}: {m}"));
        let file: WorldFile =
            serde_json::from_str(text).map_err(|e| bad(format!("malformed world file: {e}")))?;
        let mut objects = Vec::with_capacity(file.objects.len());
        for object in &file.objects {
            if object.name.is_empty() || object.name == "robot" {
                return Err(bad(format!(
                    "object name {:?} is reserved or empty",
                    object.name
                )));
            }
            if objects.iter().any(|o: &WorldObject| o.name == object.name) {
                return Err(bad(format!("two objects are named {:?}", object.name)));
            }
            check_coords(object.position)
                .map_err(|m| bad(format!("object {:?}: {m}", object.name)))?;
            let rows = object
                .rows
                .iter()
                .enumerate()
                .map(|(r, row)| {
                    row.chars()
                        .map(|ch| {
                            ch.to_digit(10).map(|d| d as i64).ok_or_else(|| {
                                bad(format!(
                                    "object {:?}, row {r}: {ch:?} is not a voxel code digit",
                                    object.name
                                ))
                            })
                        })
                        .collect::<Result<Vec<i64>, SimError>>()
                })
                .collect::<Result<Vec<_>, _>>()?;
            let body = Body::from_rows(&rows)
                .map_err(|e| bad(format!("object {:?}: {e}", object.name)))?;
            objects.push(WorldObject {
                name: object.name.clone(),
                position: object.position,
                body,
            });
        }
        check_coords(file.robot_position).map_err(|m| bad(format!("robot_position: {m}")))?;
        if let Some(offset) = &file.random_offset {
            if offset.x[0] > offset.x[1] || offset.y[0] > offset.y[1] {
                return Err(bad(
                    "random_offset ranges must be [low, high] with low <= high".into(),
                ));
            }
            for name in &offset.objects {
                if !objects.iter().any(|o| &o.name == name) {
                    return Err(bad(format!("random_offset names unknown object {name:?}")));
                }
            }
        }
        Ok(World {
            task: file.task,
            robot_position: file.robot_position,
            objects,
            random_offset: file.random_offset,
        })
    }

    /// The object called `name`, if any.
    pub fn object(&self, name: &str) -> Option<&WorldObject> {
        self.objects.iter().find(|o| o.name == name)
    }
}

fn check_coords(p: [i64; 2]) -> Result<(), String> {
    if p.iter().any(|v| v.abs() > MAX_COORD) {
        Err(format!(
            "position {p:?} is out of range (|coordinate| <= {MAX_COORD})"
        ))
    } else {
        Ok(())
    }
}

/// World files shipped with the simulator, one per task.
pub const SHIPPED_WORLDS: &[(&str, &str)] = &[
    ("Pusher-v0", include_str!("../worlds/Pusher-v0.json")),
    ("Carrier-v0", include_str!("../worlds/Carrier-v0.json")),
    ("Lifter-v0", include_str!("../worlds/Lifter-v0.json")),
    ("Catcher-v0", include_str!("../worlds/Catcher-v0.json")),
    ("Thrower-v0", include_str!("../worlds/Thrower-v0.json")),
];

/// The shipped world of a task.
pub fn shipped_world(task: &str) -> Result<World, SimError> {
    let (_, text) = SHIPPED_WORLDS
        .iter()
        .find(|(name, _)| *name == task)
        .ok_or_else(|| SimError::UnknownTask(task.to_string()))?;
    World::parse(text, task)
}
