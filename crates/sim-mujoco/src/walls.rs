//! The scene's walls: the box geoms of default class `wall` placed directly in the world
//! body. A compiled model forgets each geom's class, so the walls are picked from the parsed
//! MJCF (MuJoCo's spec) and matched to the model by name.

use std::ffi::CStr;

use mujoco_rs::mujoco_c::{mjs_getName, mjs_getString};
use mujoco_rs::prelude::{MjModel, MjSpec, MjtGeomBase, MjtObjBase, SpecElement, SpecItem};

/// The default class that marks a geom as a wall.
pub(crate) const WALL_CLASS: &[u8] = b"wall";

/// A wall of the scene in the task frame: a box geom of default class `wall`.
#[derive(Clone, Debug, PartialEq)]
pub struct WallBox {
    /// The geom's name.
    pub name: String,
    /// Centre, task frame, cm.
    pub centre_cm: [f64; 3],
    /// Half-sizes along the box's own axes, cm.
    pub half_size_cm: [f64; 3],
    /// Task-from-box rotation, row-major: its columns are the box's axes in the task frame.
    /// The identity for a box aligned with the task frame.
    pub rotation: [f64; 9],
}

impl WallBox {
    /// The smallest box aligned with the task frame that holds the wall, `(min, max)` per
    /// axis, cm: the wall itself when it is aligned.
    pub fn bounds_cm(&self) -> ([f64; 3], [f64; 3]) {
        let (mut lo, mut hi) = (self.centre_cm, self.centre_cm);
        for k in 0..3 {
            let r = &self.rotation[3 * k..3 * k + 3];
            let e: f64 = r
                .iter()
                .zip(&self.half_size_cm)
                .map(|(a, h)| a.abs() * h)
                .sum();
            lo[k] -= e;
            hi[k] += e;
        }
        (lo, hi)
    }
}

/// The name of a spec element (class, geom) as bytes; empty when it has none.
fn element_name<E: SpecElement>(element: &E) -> &[u8] {
    // SAFETY: the element is alive for the borrow; mjs_getName takes a mutable pointer but
    // writes nothing, and the string it returns belongs to the element.
    let text = unsafe { mjs_getString(mjs_getName(element.element_pointer() as *mut _)) };
    if text.is_null() {
        return &[];
    }
    // SAFETY: a non-null result points at the element's NUL-terminated name, which lives as
    // long as the element.
    unsafe { CStr::from_ptr(text) }.to_bytes()
}

/// The walls of `spec` as geom ids of `model` (compiled from the same MJCF), with their
/// names, in the MJCF's order: the geoms directly in the world body whose default class is
/// `wall`, that are named (in UTF-8) and that are boxes of the world body in `model`.
pub(crate) fn wall_geoms(spec: &MjSpec, model: &MjModel) -> Vec<(usize, String)> {
    let mut walls = Vec::new();
    for geom in spec.world_body().geom_iter(false) {
        if geom.default().map(element_name) != Some(WALL_CLASS) {
            continue;
        }
        let Ok(name) = std::str::from_utf8(element_name(geom)) else {
            continue;
        };
        let Some(id) = (!name.is_empty())
            .then(|| model.name_to_id(MjtObjBase::mjOBJ_GEOM, name))
            .flatten()
        else {
            continue;
        };
        if model.geom_bodyid()[id] == 0 && model.geom_type()[id] == MjtGeomBase::mjGEOM_BOX {
            walls.push((id, name.to_owned()));
        }
    }
    walls
}
