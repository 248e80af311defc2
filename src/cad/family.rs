//! Parametrised families of peg-in-hole assemblies: a block with a blind hole and the peg that
//! fits it, both in the assembly frame (the peg fully inserted), as an operator's CAD export
//! would give them. `fitbench new-task DIR --family NAME` writes a member's two meshes and
//! drafts its task from them exactly as from any other CAD.
//!
//! Every piece is convex and written as its own OBJ object, so `collision = "convex_pieces"`
//! is exact: the block is a slab below the hole and wall pieces around it (a square or flat
//! hole: 4 cuboid walls; a hexagon: 6 wedges; round: [`SEGMENTS`] wedges, as the built-in
//! hole block), the peg one loft. All dimensions are millimetres.

use std::f64::consts::PI;

use super::generate::{GeneratedPart, SEGMENTS, cuboid, loft, ngon, rect, seg_angle, wedge_ring};

/// Wall thickness around the hole (mm): the block's outer size is the hole's plus twice this.
pub const FAMILY_WALL_MM: f64 = 30.0;
/// Height of the hole bottom above the block's base (mm): the slab below the hole.
pub const FAMILY_FLOOR_MM: f64 = 10.0;

/// The peg's cross-section.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Profile {
    /// A cylinder (a [`SEGMENTS`]-gon with a vertex at angle 0, as the built-in peg).
    Round,
    /// A square prism, sides along x and y.
    Square,
    /// A regular hexagonal prism, a vertex on +x (flats normal to y).
    Hex,
    /// A flat key: a rectangular prism, its long side along x.
    Flat,
}

impl Profile {
    /// Every profile, in the order of [`Profile::name`]'s names.
    pub const ALL: [Profile; 4] = [Profile::Round, Profile::Square, Profile::Hex, Profile::Flat];

    /// The name used on the command line and in member names.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Round => "round",
            Profile::Square => "square",
            Profile::Hex => "hex",
            Profile::Flat => "flat",
        }
    }

    /// The profile called `name` (`round`, `square`, `hex`, `flat`).
    pub fn parse(name: &str) -> Option<Profile> {
        Profile::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// One member of the family (mm and degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FamilySpec {
    /// The peg's cross-section.
    pub profile: Profile,
    /// The peg's width (mm): diameter (round), side (square), across flats (hex), long side
    /// (flat). 5 to 50.
    pub width_mm: f64,
    /// The flat key's short side (mm), 2 to `width_mm`; ignored by the other profiles.
    pub thickness_mm: f64,
    /// Diametral clearance (mm): the hole's width minus the peg's, in every dimension. 0.1 to 2.
    pub clearance_mm: f64,
    /// Depth of the blind hole (mm), 5 to 60.
    pub depth_mm: f64,
    /// A 45-degree chamfer on the peg's bottom edge and on the hole's rim, this size along each
    /// face (mm); 0 leaves both edges sharp. 0 to 2, and under a quarter of the peg's narrowest
    /// side.
    pub chamfer_mm: f64,
    /// The peg's length (mm), from `depth_mm` + 5 (it stands out of the hole to be held) to 150.
    pub peg_length_mm: f64,
    /// Direction of insertion (deg): the whole assembly is turned about y so that the peg goes
    /// in along `(sin t, 0, -cos t)`. 0 = straight down from above, 90 = sideways along +x (the
    /// hole opens towards -x). -90 to 90.
    pub tilt_deg: f64,
}

/// A family parameter out of its range, or an unknown member.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FamilyError {
    /// A parameter is outside its allowed range.
    #[error("family parameter {field} = {value} is out of range: {allowed}")]
    OutOfRange {
        /// The parameter (as on the command line, e.g. `clearance_mm`).
        field: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, with its unit.
        allowed: String,
    },
    /// No sample member has this name.
    #[error("no family member named {name:?}; the sample has: {}", names.join(", "))]
    Unknown {
        /// The name asked for.
        name: String,
        /// The sample's names.
        names: Vec<String>,
    },
}

const fn member(
    profile: Profile,
    width_mm: f64,
    thickness_mm: f64,
    clearance_mm: f64,
    depth_mm: f64,
    chamfer_mm: f64,
    tilt_deg: f64,
) -> FamilySpec {
    FamilySpec {
        profile,
        width_mm,
        thickness_mm,
        clearance_mm,
        depth_mm,
        chamfer_mm,
        peg_length_mm: depth_mm + 10.0,
        tilt_deg,
    }
}

/// The fixed sample of the family used for development and reports: every profile sharp and
/// chamfered (0.5 mm chamfers), clearances 0.2 to 1.0 mm, depths 15 to 40 mm, each peg 10 mm
/// longer than its hole is deep, and one member going in sideways. Names from
/// [`FamilySpec::name`], e.g. `square-sharp-c0.5-d30`.
pub const FAMILY_SAMPLE: [FamilySpec; 9] = [
    member(Profile::Round, 20.0, 0.0, 0.2, 30.0, 0.5, 0.0),
    member(Profile::Round, 20.0, 0.0, 0.5, 30.0, 0.0, 0.0),
    member(Profile::Square, 20.0, 0.0, 0.5, 30.0, 0.0, 0.0),
    member(Profile::Square, 20.0, 0.0, 1.0, 30.0, 0.5, 0.0),
    member(Profile::Hex, 20.0, 0.0, 0.4, 30.0, 0.0, 0.0),
    member(Profile::Hex, 20.0, 0.0, 0.6, 30.0, 0.5, 0.0),
    member(Profile::Flat, 20.0, 8.0, 0.3, 15.0, 0.0, 0.0),
    member(Profile::Flat, 20.0, 8.0, 0.8, 40.0, 0.5, 0.0),
    member(Profile::Square, 20.0, 0.0, 0.5, 30.0, 0.5, 90.0),
];

/// The sample member called `name` (see [`FamilySpec::name`]).
pub fn family_member(name: &str) -> Result<FamilySpec, FamilyError> {
    FAMILY_SAMPLE
        .iter()
        .find(|m| m.name() == name)
        .copied()
        .ok_or_else(|| FamilyError::Unknown {
            name: name.to_string(),
            names: FAMILY_SAMPLE.iter().map(FamilySpec::name).collect(),
        })
}

impl FamilySpec {
    /// The member's name: profile, `sharp` or `chamfer`, clearance, depth, and the tilt when
    /// not 0 (`side` at 90), e.g. `hex-chamfer-c0.6-d30`, `square-chamfer-c0.5-d30-side`.
    pub fn name(&self) -> String {
        let edge = if self.chamfer_mm > 0.0 {
            "chamfer"
        } else {
            "sharp"
        };
        let mut s = format!(
            "{}-{edge}-c{:?}-d{}",
            self.profile.name(),
            self.clearance_mm,
            self.depth_mm
        );
        if self.tilt_deg == 90.0 {
            s.push_str("-side");
        } else if self.tilt_deg != 0.0 {
            s.push_str(&format!("-t{}", self.tilt_deg));
        }
        s
    }

    /// The peg's narrowest side (mm): the flat key's thickness, else its width.
    fn narrow_mm(&self) -> f64 {
        match self.profile {
            Profile::Flat => self.thickness_mm.min(self.width_mm),
            _ => self.width_mm,
        }
    }

    /// Check every parameter against its range; the error names the first one outside it.
    pub fn validate(&self) -> Result<(), FamilyError> {
        let check = |field: &'static str, value: f64, lo: f64, hi: f64, unit: &str| {
            if value.is_finite() && value >= lo && value <= hi {
                Ok(())
            } else {
                Err(FamilyError::OutOfRange {
                    field,
                    value,
                    allowed: format!("{lo} to {hi} {unit}"),
                })
            }
        };
        check("width_mm", self.width_mm, 5.0, 50.0, "mm")?;
        if self.profile == Profile::Flat {
            check(
                "thickness_mm",
                self.thickness_mm,
                2.0,
                self.width_mm,
                "mm (at most width_mm)",
            )?;
        }
        check("clearance_mm", self.clearance_mm, 0.1, 2.0, "mm")?;
        check("depth_mm", self.depth_mm, 5.0, 60.0, "mm")?;
        let chamfer_max = (0.25 * self.narrow_mm()).min(2.0);
        check(
            "chamfer_mm",
            self.chamfer_mm,
            0.0,
            chamfer_max,
            "mm (at most 2 and a quarter of the peg's narrowest side)",
        )?;
        check(
            "peg_length_mm",
            self.peg_length_mm,
            self.depth_mm + 5.0,
            150.0,
            "mm (at least depth_mm + 5, so it stands out of the hole)",
        )?;
        check("tilt_deg", self.tilt_deg, -90.0, 90.0, "deg")?;
        Ok(())
    }

    /// The peg's cross-section grown by `delta` (mm) on every flat (a negative `delta`
    /// shrinks it), centred, counter-clockwise.
    fn section(&self, delta: f64) -> Vec<[f64; 2]> {
        let (hw, ht) = (0.5 * self.width_mm + delta, 0.5 * self.thickness_mm + delta);
        match self.profile {
            Profile::Round => ngon(hw),
            Profile::Square => rect(-hw, hw, -hw, hw),
            Profile::Flat => rect(-hw, hw, -ht, ht),
            Profile::Hex => {
                let r = hw / (PI / 6.0).cos();
                (0..6)
                    .map(|k| {
                        let (s, c) = (PI / 3.0 * k as f64).sin_cos();
                        [r * c, r * s]
                    })
                    .collect()
            }
        }
    }

    /// The hole's half sizes along x and y (mm), for a rectangular hole.
    fn hole_half(&self) -> (f64, f64) {
        let c = 0.5 * self.clearance_mm;
        match self.profile {
            Profile::Flat => (0.5 * self.width_mm + c, 0.5 * self.thickness_mm + c),
            _ => (0.5 * self.width_mm + c, 0.5 * self.width_mm + c),
        }
    }

    /// The block's outer size x, y, z (mm): the hole's width plus twice [`FAMILY_WALL_MM`]
    /// (the flat key's hole in each direction), [`FAMILY_FLOOR_MM`] plus the depth tall.
    pub fn block_size_mm(&self) -> [f64; 3] {
        let (hx, hy) = self.hole_half();
        let z = FAMILY_FLOOR_MM + self.depth_mm;
        match self.profile {
            Profile::Flat => [2.0 * (hx + FAMILY_WALL_MM), 2.0 * (hy + FAMILY_WALL_MM), z],
            _ => {
                let s = 2.0 * (hx + FAMILY_WALL_MM);
                [s, s, z]
            }
        }
    }

    /// The direction the peg comes out of the hole in the assembly frame (unit):
    /// `(-sin t, 0, cos t)` for the tilt t.
    pub fn axis(&self) -> [f64; 3] {
        let (s, c) = self.tilt_deg.to_radians().sin_cos();
        [-s, 0.0, c]
    }

    /// The two parts in the assembly frame (mm): the fixed block (origin at the centre of its
    /// base before the tilt) and the peg fully inserted, its bottom face on the hole bottom.
    /// Validates first.
    pub fn generate(&self) -> Result<(GeneratedPart, GeneratedPart), FamilyError> {
        self.validate()?;
        let [bx, by, bz] = self.block_size_mm();
        let (floor, top, ch) = (FAMILY_FLOOR_MM, bz, self.chamfer_mm);
        let half = self.clearance_mm * 0.5;
        let mut block = vec![cuboid(
            "slab",
            [-0.5 * bx, 0.5 * bx],
            [-0.5 * by, 0.5 * by],
            [0.0, floor],
        )];
        match self.profile {
            Profile::Round | Profile::Hex => {
                let angles: Vec<f64> = if self.profile == Profile::Round {
                    (0..SEGMENTS).map(seg_angle).collect()
                } else {
                    (0..6).map(|k| PI / 3.0 * k as f64).collect()
                };
                block.extend(wedge_ring(
                    "wedge_",
                    &angles,
                    &self.section(half),
                    &self.section(half + ch),
                    (bx, by),
                    (floor, top),
                    ch,
                ));
            }
            Profile::Square | Profile::Flat => {
                let (hx, hy) = self.hole_half();
                let (ox, oy) = (0.5 * bx, 0.5 * by);
                // Each wall's inner face moves out by `ch` over the top `ch` mm (the rim
                // chamfer); the y walls widen with it to meet the x walls' chamfer planes.
                let wall = |name: &str, x: [f64; 2], y: [f64; 2], xr: [f64; 2], yr: [f64; 2]| {
                    if ch > 0.0 {
                        let r = rect(x[0], x[1], y[0], y[1]);
                        loft(
                            name.to_string(),
                            &[
                                (floor, r.clone()),
                                (top - ch, r),
                                (top, rect(xr[0], xr[1], yr[0], yr[1])),
                            ],
                        )
                    } else {
                        cuboid(name, x, y, [floor, top])
                    }
                };
                block.push(wall(
                    "wall_neg_x",
                    [-ox, -hx],
                    [-oy, oy],
                    [-ox, -hx - ch],
                    [-oy, oy],
                ));
                block.push(wall(
                    "wall_pos_x",
                    [hx, ox],
                    [-oy, oy],
                    [hx + ch, ox],
                    [-oy, oy],
                ));
                block.push(wall(
                    "wall_neg_y",
                    [-hx, hx],
                    [-oy, -hy],
                    [-hx - ch, hx + ch],
                    [-oy, -hy - ch],
                ));
                block.push(wall(
                    "wall_pos_y",
                    [-hx, hx],
                    [hy, oy],
                    [-hx - ch, hx + ch],
                    [hy + ch, oy],
                ));
            }
        }
        let body = self.section(0.0);
        let peg_top = floor + self.peg_length_mm;
        let layers = if ch > 0.0 {
            vec![
                (floor, self.section(-ch)),
                (floor + ch, body.clone()),
                (peg_top, body),
            ]
        } else {
            vec![(floor, body.clone()), (peg_top, body)]
        };
        let mut fixed = GeneratedPart {
            name: "fixed",
            pieces: block,
        };
        let mut grasped = GeneratedPart {
            name: "grasped",
            pieces: vec![loft("peg".to_string(), &layers)],
        };
        if self.tilt_deg != 0.0 {
            // R_y(-t): z goes to (-sin t, 0, cos t).
            let (s, c) = (-self.tilt_deg.to_radians()).sin_cos();
            for part in [&mut fixed, &mut grasped] {
                for piece in &mut part.pieces {
                    for v in &mut piece.vertices {
                        let [x, y, z] = *v;
                        *v = [c * x + s * z, y, -s * x + c * z];
                    }
                }
            }
        }
        Ok((fixed, grasped))
    }
}
