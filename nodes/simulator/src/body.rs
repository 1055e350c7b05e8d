//! Voxel bodies: the matrix of voxel codes (row 0 = top) and which neighbours are connected.

use std::path::Path;

use crate::SimError;

/// EvoGym's voxel codes (`evogym.VOXEL_TYPES`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[repr(u8)]
pub enum Voxel {
    Empty = 0,
    Rigid = 1,
    Soft = 2,
    /// Horizontal actuator: drives its top and bottom edges (changes its width).
    HAct = 3,
    /// Vertical actuator: drives its left and right edges (changes its height).
    VAct = 4,
    /// Immovable: ground, walls, pegs.
    Fixed = 5,
}

impl Voxel {
    pub fn from_code(code: i64) -> Option<Voxel> {
        Some(match code {
            0 => Voxel::Empty,
            1 => Voxel::Rigid,
            2 => Voxel::Soft,
            3 => Voxel::HAct,
            4 => Voxel::VAct,
            5 => Voxel::Fixed,
            _ => return None,
        })
    }

    pub fn is_actuator(self) -> bool {
        matches!(self, Voxel::HAct | Voxel::VAct)
    }
}

/// A rectangular voxel matrix plus its connectivity. Connectivity is a set of 4-adjacent voxel pairs,
/// by flat row-major index; by default every pair of 4-adjacent non-empty voxels is connected.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    width: usize,
    height: usize,
    cells: Vec<Voxel>,
    /// `right[i]`: voxel i is connected to its right neighbour; `down[i]`: to the one below it.
    right: Vec<bool>,
    down: Vec<bool>,
}

/// Largest body side accepted; keeps index arithmetic and memory bounded for hostile inputs.
const MAX_SIDE: usize = 200;

impl Body {
    /// Builds a body from rows of voxel codes (row 0 = top) with full 4-neighbour connectivity.
    pub fn from_rows(rows: &[Vec<i64>]) -> Result<Body, SimError> {
        Self::with_connections(rows, None)
    }

    /// Builds a body with explicit connections: pairs of flat row-major voxel indices, each pair
    /// 4-adjacent and both non-empty.
    pub fn with_connections(
        rows: &[Vec<i64>],
        connections: Option<&[(usize, usize)]>,
    ) -> Result<Body, SimError> {
        let height = rows.len();
        if height == 0 {
            return Err(SimError::InvalidBody("the body matrix has no rows".into()));
        }
        let width = rows[0].len();
        if width == 0 {
            return Err(SimError::InvalidBody(
                "the body matrix has an empty first row".into(),
            ));
        }
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(SimError::InvalidBody(format!(
                "the body matrix is {width}x{height}; at most {MAX_SIDE} voxels a side"
            )));
        }
        let mut cells = Vec::with_capacity(width * height);
        for (r, row) in rows.iter().enumerate() {
            if row.len() != width {
                return Err(SimError::InvalidBody(format!(
                    "row {r} has {} entries but row 0 has {width}; every row must be as long",
                    row.len()
                )));
            }
            for (c, &code) in row.iter().enumerate() {
                let voxel = Voxel::from_code(code).ok_or_else(|| {
                    SimError::InvalidBody(format!(
                        "unknown voxel code {code} at row {r}, column {c} (codes are 0 empty, 1 rigid, 2 soft, 3 horizontal actuator, 4 vertical actuator, 5 fixed)"
                    ))
                })?;
                cells.push(voxel);
            }
        }
        let n = width * height;
        let mut right = vec![false; n];
        let mut down = vec![false; n];
        match connections {
            None => {
                for i in 0..n {
                    if cells[i] == Voxel::Empty {
                        continue;
                    }
                    let (r, c) = (i / width, i % width);
                    right[i] = c + 1 < width && cells[i + 1] != Voxel::Empty;
                    down[i] = r + 1 < height && cells[i + width] != Voxel::Empty;
                }
            }
            Some(pairs) => {
                for &(a, b) in pairs {
                    let (lo, hi) = (a.min(b), a.max(b));
                    if hi >= n {
                        return Err(SimError::InvalidBody(format!(
                            "connection ({a}, {b}) names voxel {hi}, but the body has {n}"
                        )));
                    }
                    if cells[lo] == Voxel::Empty || cells[hi] == Voxel::Empty {
                        return Err(SimError::InvalidBody(format!(
                            "connection ({a}, {b}) touches an empty voxel"
                        )));
                    }
                    if hi == lo + 1 && lo % width + 1 < width {
                        right[lo] = true;
                    } else if hi == lo + width {
                        down[lo] = true;
                    } else {
                        return Err(SimError::InvalidBody(format!(
                            "connection ({a}, {b}) joins voxels that are not 4-adjacent"
                        )));
                    }
                }
            }
        }
        let body = Body {
            width,
            height,
            cells,
            right,
            down,
        };
        body.check_connected()?;
        Ok(body)
    }

    fn check_connected(&self) -> Result<(), SimError> {
        let filled: Vec<usize> = (0..self.cells.len())
            .filter(|&i| self.cells[i] != Voxel::Empty)
            .collect();
        let Some(&start) = filled.first() else {
            return Err(SimError::InvalidBody("the body has no voxels".into()));
        };
        let mut seen = vec![false; self.cells.len()];
        let mut stack = vec![start];
        seen[start] = true;
        let mut count = 0;
        while let Some(i) = stack.pop() {
            count += 1;
            for j in self.connected_neighbours(i) {
                if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if count != filled.len() {
            let stray = filled.iter().find(|&&i| !seen[i]).copied().unwrap_or(start);
            return Err(SimError::InvalidBody(format!(
                "the body is not one connected piece: voxel at row {}, column {} is not connected to the voxel at row {}, column {}",
                stray / self.width,
                stray % self.width,
                start / self.width,
                start % self.width
            )));
        }
        Ok(())
    }

    fn connected_neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let w = self.width;
        let up = (i >= w && self.down[i - w]).then(|| i - w);
        let left = (!i.is_multiple_of(w) && self.right[i - 1]).then(|| i - 1);
        let right = self.right[i].then_some(i + 1);
        let down = self.down[i].then_some(i + w);
        [up, left, right, down].into_iter().flatten()
    }

    /// Requires at least one actuator and no FIXED voxel, which is what makes a body a robot.
    pub fn validate_robot(&self) -> Result<(), SimError> {
        if self.cells.contains(&Voxel::Fixed) {
            return Err(SimError::InvalidBody(
                "a robot cannot contain FIXED voxels (code 5); they are for ground, walls and pegs"
                    .into(),
            ));
        }
        if self.actuator_indices().is_empty() {
            return Err(SimError::InvalidBody(
                "the body has no actuator (code 3 or 4), so it cannot be a robot".into(),
            ));
        }
        Ok(())
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// Voxel at row `r` (0 = top), column `c`.
    pub fn at(&self, r: usize, c: usize) -> Voxel {
        self.cells[r * self.width + c]
    }
    pub fn cells(&self) -> &[Voxel] {
        &self.cells
    }
    /// Is voxel (r, c) connected to (r, c + 1)?
    pub fn connected_right(&self, r: usize, c: usize) -> bool {
        self.right[r * self.width + c]
    }
    /// Is voxel (r, c) connected to (r + 1, c)?
    pub fn connected_down(&self, r: usize, c: usize) -> bool {
        self.down[r * self.width + c]
    }
    /// Flat row-major indices of the actuator voxels, ascending: action i drives voxel `actuator_indices()[i]`.
    pub fn actuator_indices(&self) -> Vec<usize> {
        (0..self.cells.len())
            .filter(|&i| self.cells[i].is_actuator())
            .collect()
    }
    /// The body as rows of voxel codes (row 0 = top).
    pub fn rows(&self) -> Vec<Vec<u8>> {
        self.cells
            .chunks(self.width)
            .map(|row| row.iter().map(|&v| v as u8).collect())
            .collect()
    }

    /// Parses a body file: JSON `{"body": [[...], ...], "connections": [[a, b], ...]}` or a plain text
    /// grid, one row per line (row 0 = top), digits optionally separated by spaces or commas.
    /// A UTF-8 byte-order mark (which some Windows editors write) is ignored.
    pub fn parse(text: &str, origin: &str) -> Result<Body, SimError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let trimmed = text.trim_start();
        if trimmed.starts_with('{') {
            Self::parse_json(text, origin)
        } else {
            Self::parse_grid(text, origin)
        }
    }

    fn parse_json(text: &str, origin: &str) -> Result<Body, SimError> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct BodyFile {
            body: Vec<Vec<i64>>,
            #[serde(default)]
            #[allow(dead_code)] // documentation for people reading the file
            description: Option<String>,
            #[serde(default)]
            connections: Option<Vec<[usize; 2]>>,
        }
        let file: BodyFile = serde_json::from_str(text)
            .map_err(|e| SimError::InvalidBody(format!("{origin}: malformed body file: {e}")))?;
        let pairs: Option<Vec<(usize, usize)>> = file
            .connections
            .map(|c| c.iter().map(|p| (p[0], p[1])).collect());
        Self::with_connections(&file.body, pairs.as_deref()).map_err(|e| prefix(e, origin))
    }

    fn parse_grid(text: &str, origin: &str) -> Result<Body, SimError> {
        let mut rows = Vec::new();
        for (line_no, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let mut row = Vec::new();
            for ch in line.chars().filter(|c| !matches!(c, ' ' | '\t' | ',')) {
                let code = ch.to_digit(10).ok_or_else(|| {
                    SimError::InvalidBody(format!(
                        "{origin}: line {}: {ch:?} is not a voxel code digit",
                        line_no + 1
                    ))
                })?;
                row.push(code as i64);
            }
            rows.push(row);
        }
        Self::from_rows(&rows).map_err(|e| prefix(e, origin))
    }

    /// A shipped body by name (`carry_bot`, ...) or a body file by path.
    pub fn load(name_or_path: &str) -> Result<Body, SimError> {
        if let Some(text) = shipped_body(name_or_path) {
            return Self::parse(text, name_or_path);
        }
        let path = Path::new(name_or_path);
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| {
                SimError::Io(format!("cannot read body file {}: {e}", path.display()))
            })?;
            return Self::parse(&text, &path.display().to_string());
        }
        Err(SimError::UnknownBody(format!(
            "{name_or_path:?}: neither a shipped body ({}) nor an existing file",
            SHIPPED_BODIES
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        )))
    }
}

fn prefix(e: SimError, origin: &str) -> SimError {
    match e {
        SimError::InvalidBody(m) if !m.starts_with(origin) => {
            SimError::InvalidBody(format!("{origin}: {m}"))
        }
        other => other,
    }
}

/// Bodies shipped with the project (files under `params/bodies/`), chosen by name.
pub const SHIPPED_BODIES: &[(&str, &str)] = &[
    (
        "carry_bot",
        include_str!("../../../params/bodies/carry_bot.json"),
    ),
    (
        "speed_bot",
        include_str!("../../../params/bodies/speed_bot.json"),
    ),
    (
        "pusher_bot",
        include_str!("../../../params/bodies/pusher_bot.json"),
    ),
    (
        "carrier_bot",
        include_str!("../../../params/bodies/carrier_bot.json"),
    ),
    (
        "lifter_bot",
        include_str!("../../../params/bodies/lifter_bot.json"),
    ),
    (
        "catcher_bot",
        include_str!("../../../params/bodies/catcher_bot.json"),
    ),
    (
        "thrower_bot",
        include_str!("../../../params/bodies/thrower_bot.json"),
    ),
];

fn shipped_body(name: &str) -> Option<&'static str> {
    SHIPPED_BODIES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// The hand-designed robot the paper trains on each task (its Table II), shipped in params/bodies/.
pub fn paper_body(task: &str) -> Option<&'static str> {
    Some(match task {
        "Pusher-v0" => "pusher_bot",
        "Carrier-v0" => "carrier_bot",
        "Lifter-v0" => "lifter_bot",
        "Catcher-v0" => "catcher_bot",
        "Thrower-v0" => "thrower_bot",
        _ => return None,
    })
}
